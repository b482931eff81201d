"""The self-tuning regulator of the paper (§3, Figures 3 and 5): detect, identify, swap.

The nominal (rigid-payload) LQG runs. The regulator is the wiring of the loop's rooms, in Figure 3's order,
each built from its own settings object:

1. the front end (``flexarm.adapt.frontend``): the identifier's samples (scaled tracking errors, the slew
   reference as input, a causal low-pass and decimation);
2. the disturbance gate (``flexarm.adapt.gate``): an unmeasured input (an impulse, a release), seen in the
   active estimator's innovations, is withheld from ESPRIT, and its first flagged sample is the origin of
   the payload estimate's record;
3. the detectors (``flexarm.adapt.detector.Detectors``): sliding-window ESPRIT with natural excitation only,
   and the paper's rule: a lightly damped pole in the critical region, confirmed over consecutive fits, is a
   candidate for the payload mode;
4. the payload estimate (``flexarm.adapt.payload_fit``): the maximum-likelihood fit of the floating frequency
   to every sample since the excitation (torque known, saturated transient included), rolling as the record
   grows;
5. the supervisor (``flexarm.adapt.supervisor.decide``), a pure function of its state and the evidence of
   rooms 3 and 4: it swaps when a candidate is confirmed and the estimate is believed and agrees with
   ESPRIT's pole (or on ESPRIT's own frequency, ``ModelFree``), reverts (``Reidentify``) or falls back
   (``SaturationFallback``);
6. the hand-over (``flexarm.adapt.handover``): the bank design for f̂ (``Bank``) swapped in at a sample
   instant, bumpless; with the grid bank, the candidate controller's estimator runs in the background from
   the first candidate on (``CandidateController``), so that at the swap it has already estimated the
   swing.

Every decision is an event with its time and evidence. How much work a control period does is the
``schedule``'s business: alone, the regulator does every fit and every estimate whole in the period it is
due; ``flexarm.adapt.realtime.RealTime`` spreads them over periods within a budget of work units and holds
BLAS threads.
"""

from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..control.bank import ControllerBank
from ..control.controller import LQGController, SwitchingController, TorqueBlend
from ..control.design import LQGDesign, nominal_design
from ..errors import ParameterError
from ..params import Apparatus
from ..plant.actuator import at_torque_limit
from .detector import DEFAULT_DETECTORS, Detector, Detectors, FitRecord
from .events import ControllerEvent, Swap
from .frontend import FrontEnd, FrontEndSettings
from .gate import DisturbanceGate, GateSettings
from .handover import CandidateController, hand_over, lqg_controller
from .locus import PayloadLocus, payload_locus
from .payload_fit import EstimateSettings, RollingPayloadFit
from .supervisor import (
    Bank,
    Candidacy,
    EstimateWorked,
    FallBack,
    FitTaken,
    Mode,
    RevertToNominal,
    Saturation,
    SupervisorSettings,
    SupervisorState,
    SwapIn,
    Tick,
    decide,
    listening,
)

__all__ = ["DEFAULT_DETECTORS", "Detector", "FitRecord", "HandOverSettings", "RegulatorSettings", "Schedule",
           "SelfTuningRegulator"]


@dataclass(frozen=True)
class HandOverSettings:
    """Settings of the hand-over (``flexarm.adapt.handover``).

    Attributes
    ----------
    blend_samples : int
        Samples over which the torque is blended from the old controller to the new one.
    """

    blend_samples: int = 5

    def __post_init__(self) -> None:
        v = self.blend_samples
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ParameterError(f"blend_samples must be a positive integer, got {v!r}")


@dataclass(frozen=True)
class RegulatorSettings:
    """Tuning of the self-tuning regulator: one settings object per room (defaults tuned on R1, docs/tuning.md).

    Attributes
    ----------
    detectors : tuple of Detector
        Sliding-window identifiers run side by side on the same data; a candidate of any of them counts.
    front_end : FrontEndSettings
        The identifier's front end (tracking errors, scaling, prefilter, decimation).
    gate : GateSettings
        The disturbance gate.
    estimate : EstimateSettings
        When the payload estimate runs, and when it is believed.
    supervisor : SupervisorSettings
        The bank, the policy after a swap, the dwell time, the model-free route, the fallback.
    handover : HandOverSettings
        The torque blend and the candidate controller's catch-up.
    """

    detectors: tuple[Detector, ...] = DEFAULT_DETECTORS
    front_end: FrontEndSettings = field(default_factory=FrontEndSettings)
    gate: GateSettings = field(default_factory=GateSettings)
    estimate: EstimateSettings = field(default_factory=EstimateSettings)
    supervisor: SupervisorSettings = field(default_factory=SupervisorSettings)
    handover: HandOverSettings = field(default_factory=HandOverSettings)

    def __post_init__(self) -> None:
        for name, cls in (("front_end", FrontEndSettings), ("gate", GateSettings), ("estimate", EstimateSettings),
                          ("supervisor", SupervisorSettings), ("handover", HandOverSettings)):
            if not isinstance(getattr(self, name), cls):
                raise ParameterError(f"{name} must be a {cls.__name__}, got {getattr(self, name)!r}")
        if (not isinstance(self.detectors, tuple) or not self.detectors
                or not all(isinstance(d, Detector) for d in self.detectors)):
            raise ParameterError(f"detectors must be a non-empty tuple of Detector, got {self.detectors!r}")


class Schedule(Protocol):
    """How much work one control period does (``flexarm.adapt.realtime.RealTime``; alone: ``IMMEDIATE``)."""

    split_fits: bool
    """Compute a due fit's second half in the next period."""

    def estimate_units(self, busy: bool) -> int | None:
        """Model evaluations of the payload estimate in a period (None: the running estimate to its end);
        ``busy``: the period feeds the detectors or finishes a fit."""

    def working(self) -> contextlib.AbstractContextManager:
        """The context the period's identification and estimate run in."""


class _Immediate:
    """The algorithm alone: every fit whole in the period it is due, every estimate to its end."""

    split_fits = False

    def estimate_units(self, busy: bool) -> int | None:
        return None

    def working(self) -> contextlib.AbstractContextManager:
        return contextlib.nullcontext()


IMMEDIATE: Schedule = _Immediate()


class SelfTuningRegulator(SwitchingController):
    """The adaptive controller: nominal LQG, ESPRIT detectors, payload estimate, supervisor, bank.

    Follows the controller protocol (``dt``, ``reset()``, ``step(y, r) -> torque``), so it runs inside
    ``flexarm.sim`` or in a user's own loop. For a real-time loop, wrap it: ``RealTime(regulator)``.

    Parameters
    ----------
    apparatus : Apparatus
        The arm the controllers are designed for (its control rate, sensors and torque limit).
    settings : RegulatorSettings, optional
    locus : PayloadLocus, optional
        Figure 4 for this apparatus (computed if not given; about 1 s).
    bank : ControllerBank, optional
        The bank of pendulum controllers (default grid 1.2–2.5 Hz by 0.1 Hz, designed on first use).
    nominal : LQGDesign, optional
        The rigid-payload design (default ``nominal_design(apparatus)``).
    slew_duration_s : float, default 3.0
    name : str, default 'adaptive'

    Attributes
    ----------
    mode : Mode
    state : SupervisorState
    events : list of ControllerEvent
        Decisions so far (``flexarm.adapt.events``: Disturbance, Detect, Swap, Revert, Fallback), each with
        ``time_s`` and its evidence; ``drain_events()`` returns and clears the new ones.
    history : list of FitRecord
        Every identification (for Figure 5).
    active_name : str
        The controller in use.
    """

    def __init__(self, apparatus: Apparatus, *, settings: RegulatorSettings | None = None,
                 locus: PayloadLocus | None = None, bank: ControllerBank | None = None,
                 nominal: LQGDesign | None = None, slew_duration_s: float = 3.0, name: str = "adaptive") -> None:
        if not isinstance(apparatus, Apparatus):
            raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
        self.apparatus = apparatus
        self.settings = st = RegulatorSettings() if settings is None else settings
        if not isinstance(st, RegulatorSettings):
            raise ParameterError(f"settings must be a RegulatorSettings, got {type(st).__name__}")
        self.nominal_design = nominal_design(apparatus) if nominal is None else nominal
        self.locus = payload_locus(apparatus, design=self.nominal_design) if locus is None else locus
        self.bank = ControllerBank(apparatus) if bank is None else bank
        self.name = name
        self.dt = apparatus.timing.dt
        self.torque_limit = apparatus.hub.torque_limit_n_m
        self.slew_duration_s = float(slew_duration_s)
        # the rooms, in Figure 3's order
        self._front = FrontEnd(apparatus, st.front_end)
        self._gate = DisturbanceGate(apparatus, st.gate)
        self._decimation = st.front_end.decimation
        self._detectors = Detectors(st.detectors, dt=self.dt * self._decimation, n_inputs=st.front_end.n_inputs,
                                    locus=self.locus)
        self._payload = RollingPayloadFit(apparatus, st.estimate, design=self.nominal_design)
        self._candidate = CandidateController(torque_limit=self.torque_limit, slew_duration_s=self.slew_duration_s)
        fb = st.supervisor.fallback
        self._n_fallback = 0 if fb is None else max(1, round(fb.window_s / self.dt))
        self._at_limit = np.zeros(max(1, self._n_fallback), dtype=bool)  # of the last samples, since the swap
        self.reset()

    # -- protocol ------------------------------------------------------------------------------------------
    def reset(self) -> None:
        self._active = self._controller(self.nominal_design, "nominal")
        self._blend = TorqueBlend()
        self._payload.reset()
        self._front.reset()
        self._gate.reset()
        self._candidate.drop()
        self._detectors.clear_history()
        self._k = 0
        self.state = SupervisorState()
        self._new_loop()
        self.events: list[ControllerEvent] = []
        self._undrained = 0
        self.swapped_frequency_hz: float | None = None
        self.t = 0.0

    @property
    def mode(self) -> Mode:
        """The supervisor's mode."""
        return self.state.mode

    @property
    def history(self) -> list[FitRecord]:
        """Every identification so far (for Figure 5)."""
        return self._detectors.history

    def step(self, y: np.ndarray, r: float = 0.0, *, schedule: Schedule = IMMEDIATE) -> float:
        """Torque (N·m) for this sample from measurements y = [hub angle, payload position, yaw] and set point r.

        ``schedule`` says how much of the identification and estimate work this period does (alone: all of it;
        ``RealTime`` passes itself).
        """
        k = self._k
        nominal = self.state.mode is not Mode.ADAPTED
        y, u = self._active_torque(y, r)
        self._candidate.step(y, r, u)
        if nominal:
            self._payload.append(y, u)
            self._decide(Tick(sample=k, dt=self.dt, candidate_held=self._detectors.any_held))
        fell_back = self._n_fallback > 0 and not nominal and self._watch_saturation(u)
        if not fell_back:  # (after a fallback this sample belongs to the old loop; the detectors were reset)
            self._work(y, schedule)
        self._k += 1
        self.t = self._k * self.dt
        return float(u)

    def _work(self, y: np.ndarray, schedule: Schedule) -> None:
        """Rooms 1-5 for this sample: identification, then (under the nominal controller) the estimate and the
        supervisor's swap decision, in a period that feeds the detectors, finishes a fit or estimates."""
        k = self._k
        busy = k % self._decimation == 0 or self._detectors.pending
        if not (busy or self._payload.armed):
            self._identify(y, self._active.reference, schedule)  # the gate learns; no sample, no estimate
            return
        with schedule.working():
            switched = self._identify(y, self._active.reference, schedule)
            if switched or self.state.mode is Mode.ADAPTED:
                return
            self._payload.run(k, self.state.mode is Mode.CANDIDATE, schedule.estimate_units(busy))
            self._decide(EstimateWorked(sample=k, dt=self.dt, confirmed=self._detectors.strongest(),
                                        believed=self._payload.believed, last=self._payload.last))

    # -- rooms 1-3: front end, gate, detectors ------------------------------------------------------------------
    def _identify(self, y: np.ndarray, reference: float, schedule: Schedule) -> bool:
        """Gate, front end and detectors for this sample; True if the controller was switched (the rest of the
        period belongs to the old loop)."""
        k, det = self._k, self._detectors
        for i in range(len(det.trackers)):  # the fits whose first half the last period computed
            if det.prepared[i] is not None:
                fit, t = det.finish(i)
                if fit is not None and self._take(i, fit, t):
                    return True
        gated, event = self._gate(self._active.last_innovation, k * self.dt)
        if event is not None:
            self.events.append(event)
            if self.state.mode is not Mode.ADAPTED:
                self._payload.restart(k)  # the record starts at the disturbance's first flagged sample
        sample = self._front(k, y, reference, gated)
        if sample is None:
            return False
        t = k * self.dt
        for i in range(len(det.trackers)):
            fit = det.push(i, sample[0], sample[1], t, split=schedule.split_fits)
            if fit is not None and self._take(i, fit, t):
                return True  # a switch: the other detectors' fits of this sample are of the old loop's data
        return False

    def _take(self, i: int, fit, t: float) -> bool:
        """Detector ``i``'s fit of the window ending at ``t`` to the supervisor; True if it led to a switch."""
        det = self._detectors
        threshold = listening(self.state, self.settings.supervisor, det.detectors[i].min_snr)
        if not det.take(i, fit, t, threshold):
            return False
        held = bool(det.candidates[i])
        evidence = FitTaken(sample=self._k, dt=self.dt, detector=i, held=held, any_held=det.any_held,
                            candidate_frequency_hz=det.candidate_frequency_hz(i) if held else None,
                            confirmed=det.confirmed(i, t) if held else None, order=fit.order)
        return isinstance(self._decide(evidence), RevertToNominal)

    def _watch_saturation(self, u: float) -> bool:
        """The fallback's evidence: the share of its window at the torque limit since the swap; True if it fell
        back."""
        self._at_limit[self._since_swap % self._n_fallback] = at_torque_limit(u, self.torque_limit)
        self._since_swap += 1
        fraction = float(np.mean(self._at_limit)) if self._since_swap >= self._n_fallback else None
        evidence = Saturation(sample=self._k, dt=self.dt, fraction=fraction, samples_since_swap=self._since_swap)
        return isinstance(self._decide(evidence), FallBack)

    # -- rooms 5-6: supervisor, hand-over --------------------------------------------------------------------
    def _decide(self, evidence):
        """The supervisor's decision on ``evidence``, carried out; returns it."""
        self.state, decision = decide(self.state, evidence, self.settings.supervisor)
        if decision is None:
            return None
        if isinstance(decision, Candidacy):
            if decision.frequency_hz is None:
                self._candidate.drop()
            else:
                f_grid, design = self.bank.nearest(decision.frequency_hz)
                self._candidate.watch(design, f_grid, f"bank {f_grid:.1f} Hz", self._active)
        elif isinstance(decision, SwapIn):
            detect = decision.detect
            self.events.append(detect)
            f_hat = detect.identified_frequency_hz
            if self.settings.supervisor.bank is Bank.GRID:
                f_design, design = self.bank.nearest(f_hat)
                name = f"bank {f_design:.1f} Hz"
            else:
                f_design, design = f_hat, self.bank.design(f_hat)
                name = f"bank {f_design:.3f} Hz"
            self._switch(self._candidate.take(f_design, design, name, self._active), warm=True)
            self._payload.disarm()
            self.swapped_frequency_hz = f_hat
            self.events.append(Swap(time_s=detect.time_s, identified_frequency_hz=f_hat, grid_frequency_hz=f_design,
                                    controller=self._active.name))
        elif isinstance(decision, RevertToNominal):
            self.events.append(decision.revert)
            self._switch(self._controller(self.nominal_design, "nominal"), warm=False)
            self.swapped_frequency_hz = None
        else:  # FallBack
            self.events.append(dataclasses.replace(decision.fallback, from_controller=self._active.name))
            self._switch(self._controller(self.nominal_design, "nominal"), warm=False)
            self.swapped_frequency_hz = None
        return decision

    def _controller(self, design: LQGDesign, name: str) -> LQGController:
        return lqg_controller(design, name, torque_limit=self.torque_limit, slew_duration_s=self.slew_duration_s)

    def _switch(self, new: LQGController, *, warm: bool) -> None:
        """Hand the loop to ``new`` and start the loop's rooms afresh."""
        self._candidate.drop()
        self._active = hand_over(self._active, new, self._blend,
                                 blend_samples=self.settings.handover.blend_samples, warm=warm)
        self._new_loop()

    def _new_loop(self) -> None:
        """Start the identification and the loop's bookkeeping afresh (at a reset, and at a switch: the windows,
        the prefilter, the candidates and the recorded estimates hold data of the old loop)."""
        self._detectors.reset()
        self._front.reset(filter_only=True)
        self._at_limit[:] = False  # the fallback's window of torques at the limit, since the swap
        self._since_swap = 0
        self._payload.new_loop(self._k)  # a new record from the next sample
