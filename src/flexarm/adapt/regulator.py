"""The self-tuning regulator of the paper (§3, Figures 3 and 5): detect, identify, swap.

The nominal (rigid-payload) LQG runs. Each control period goes through the loop's rooms:

1. the disturbance gate (``flexarm.adapt.gate``) looks at the active estimator's innovations: an
   unmeasured input (an impulse, a release) is withheld from ESPRIT, and its first flagged sample is the
   origin of the payload estimate's record;
2. the front end (``flexarm.adapt.frontend``) makes the identifier's samples: scaled tracking errors,
   the slew reference as input, a causal low-pass and decimation;
3. the detectors (``flexarm.adapt.detector``): sliding-window ESPRIT (``ModalTracker``) with natural
   excitation only, and the paper's rule: a lightly damped pole in the critical region, confirmed over
   consecutive fits, is a candidate for the payload mode;
4. the payload estimate (``flexarm.adapt.payload_fit``): the maximum-likelihood fit of the floating
   frequency to every sample since the excitation (torque known, saturated transient included), rolling
   as the record grows;
5. the supervisor (this module), in one of the ``Mode``\\ s: it swaps when a candidate is confirmed and the
   estimate is ready (3σ ≤ ``EstimateSettings.rel_3sigma`` of f̂, its model explains the record) and
   agrees with ESPRIT's pole, or, when no estimate is believed within ``EstimateSettings.patience_s`` of the
   confirmation (the arm differs from its model too much for the known-arm likelihood), on ESPRIT's own
   frequency through the locus, as the paper does, if the last estimate still finds a pendulum near it;
   the bank design nearest to f̂ (``bank='grid'``, the paper's scheduling) or
   a design for f̂ itself (``bank='on-demand'``, the paper's gain calculation) is swapped in at a sample
   instant. With the grid, the candidate controller's estimator starts when the first candidate pole
   appears: from the nominal estimate of ``shadow_history_s`` earlier, mapped through the physical
   coordinates, it is run over the loop's recorded measurements and applied torques since then, and from
   then on in the background, so that at the swap it has already estimated the pendulum's swing. The torque
   is blended from the old controller's to the new one's over ``blend_samples`` samples. Every decision is
   an event with its time and evidence.

After the swap the ``policy`` decides: ``Latch`` keeps the identified controller (the detectors go on
fitting, for Figure 5, and decide nothing); ``Reidentify`` keeps watching and, if a confirmed lightly
damped pole appears in the critical region again with an SNR of at least its ``min_snr`` (a hysteresis:
higher than the detectors' own thresholds, because the bank loop's own well-damped poles, driven by sensor
noise, are fitted in the critical region at SNRs up to about 25, while a pendulum escaping a wrong
controller reaches hundreds), reverts to the nominal controller and identifies afresh. No switch follows
another within ``dwell_s`` (Hespanha & Morse's dwell time), except a fallback.

Optionally (``fallback_window_s``; off by default), under either policy a bank controller that drives the
motor into its torque limit for most of ``fallback_window_s`` hands the loop back to the nominal controller
(a 'fallback' event; ``Mode.HELD``), and no swap follows for ``fallback_hold_s`` (doubled at each further
fallback): a safety net for bank designs whose regulator is not stable under saturation
(``flexarm.control.saturation_radius`` >= 1, such as the 'rate-weighted' recipe, which pumps the swing at
the limit). The default 'robust' bank is (0 of 84 limit cycles in ``benchmarks/large_disturbance.py``), and
with the net on it only ever fired on the torque peaks of a 45° drop during a slew, handing a well-damped
loop back to a nominal controller that damps the swing less.

Real-time constraints: each ESPRIT fit is spread over two control periods (``split_fits``), BLAS is held to
``blas_threads`` while a step identifies, and the payload estimate works ``EstimateSettings.units``
model evaluations per period (none in a period that feeds the detectors or completes a fit), a count rather
than a time so that a run is deterministic. Tuning evidence: docs/tuning.md.
"""

from __future__ import annotations

import contextlib
import enum
import math
from dataclasses import dataclass, field

import numpy as np

from .._threads import one_blas_thread
from ..control.bank import ControllerBank
from ..control.controller import LQGController, SwitchingController, TorqueBlend, at_torque_limit
from ..control.design import LQGDesign, nominal_design
from ..errors import ParameterError
from ..ident import ModalFit, ModalTracker
from ..params import Apparatus
from ..poles import damping_ratio
from .detector import DEFAULT_DETECTORS, Candidate, Detector, FitRecord, accepted_poles, confirm
from .estimator import PayloadEstimator
from .events import ControllerEvent, Detect, Fallback, Revert, Swap
from .frontend import FrontEnd, FrontEndSettings
from .gate import DisturbanceGate, GateSettings, InnovationGate
from .handover import map_estimate, transfer_estimate
from .locus import PayloadLocus, payload_locus
from .payload_fit import REFITS, REFRESH_S, EstimateSettings, RollingPayloadFit

__all__ = [
    "BANK_MODES",
    "DEFAULT_DETECTORS",
    "Detector",
    "FitRecord",
    "InnovationGate",
    "Latch",
    "Mode",
    "RegulatorSettings",
    "Reidentify",
    "SelfTuningRegulator",
]

BANK_MODES = ("grid", "on-demand")


class Mode(enum.Enum):
    """What the supervisor is doing."""

    NOMINAL = "nominal"
    """The nominal controller runs; no detector holds a candidate."""
    CANDIDATE = "candidate"
    """The nominal controller runs; a detector holds a candidate (the payload estimate and the candidate
    controller's estimator run)."""
    ADAPTED = "adapted"
    """A bank controller runs."""
    HELD = "held"
    """The nominal controller runs after a fallback; no swap until the hold ends."""


@dataclass(frozen=True)
class Latch:
    """After a swap keep the identified controller; the fits are recorded and decide nothing."""

    name = "latch"

    def watches(self) -> bool:
        """Whether fits after a swap can lead to a revert."""
        return False


@dataclass(frozen=True)
class Reidentify:
    """After a swap keep watching: a critical pole confirmed at SNR >= ``min_snr`` reverts to the nominal.

    Attributes
    ----------
    min_snr : float
        Smallest ``ModalFit.snr`` of a critical pole that, after a swap, counts as the pendulum reappearing.
    """

    min_snr: float = 50.0
    name = "reidentify"

    def __post_init__(self) -> None:
        if not (isinstance(self.min_snr, int | float) and math.isfinite(self.min_snr) and self.min_snr > 0):
            raise ParameterError(f"Reidentify.min_snr must be > 0, got {self.min_snr!r}")

    def watches(self) -> bool:
        """Whether fits after a swap can lead to a revert."""
        return True


_POLICIES = {"latch": Latch, "reidentify": Reidentify}


def _positive_int(name: str, v) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise ParameterError(f"{name} must be a positive integer, got {v!r}")


@dataclass(frozen=True)
class RegulatorSettings:
    """Tuning of the self-tuning regulator (all optional; defaults tuned on R1, docs/tuning.md).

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
    bank : {'grid', 'on-demand'}
        At a swap, the bank design nearest to f̂ (``ControllerBank.nearest``) or one for f̂ itself
        (``ControllerBank.design``: about 10 ms in the swap's step unless cached).
    policy : 'latch', 'reidentify', Latch or Reidentify
        What follows a swap (the names give the policy objects with their defaults).
    dwell_s : float
        Least time between two switches of the controller, except a fallback (s).
    blend_samples : int
        Samples over which the torque is blended from the old controller to the new one.
    shadow_history_s : float
        Loop history the candidate controller's estimator is run over when it starts (s; 0: none).
    fallback_window_s : float or None
        After a swap, a bank controller at the torque limit in at least ``fallback_fraction`` of the last
        ``fallback_window_s`` (s) hands the loop back to the nominal controller (None, the default: never;
        for bank designs that are not stable under saturation).
    fallback_fraction : float
        See ``fallback_window_s``.
    fallback_hold_s : float
        No swap for this long after a fallback (s), doubled at each further one, forgotten after ten holds.
    split_fits : bool
        Spread each ESPRIT fit over two control periods (real time: the worst step holds half a fit).
    blas_threads : int or None
        BLAS threads while a step identifies (real time: small matrices; None: the process's setting).
    """

    detectors: tuple[Detector, ...] = DEFAULT_DETECTORS
    front_end: FrontEndSettings = field(default_factory=FrontEndSettings)
    gate: GateSettings = field(default_factory=GateSettings)
    estimate: EstimateSettings = field(default_factory=EstimateSettings)
    bank: str = "grid"
    policy: str | Latch | Reidentify = "latch"
    dwell_s: float = 1.0
    blend_samples: int = 5
    shadow_history_s: float = 2.0
    fallback_window_s: float | None = None
    fallback_fraction: float = 0.5
    fallback_hold_s: float = 2.0
    split_fits: bool = True
    blas_threads: int | None = 1

    def __post_init__(self) -> None:
        if isinstance(self.policy, str):
            if self.policy not in _POLICIES:
                raise ParameterError(f"policy must be one of {tuple(_POLICIES)} or a policy object, "
                                     f"got {self.policy!r}")
        elif not isinstance(self.policy, Latch | Reidentify):
            raise ParameterError(f"policy must be one of {tuple(_POLICIES)} or a policy object, got {self.policy!r}")
        if self.bank not in BANK_MODES:
            raise ParameterError(f"bank must be one of {BANK_MODES}, got {self.bank!r}")
        for name, cls in (("front_end", FrontEndSettings), ("gate", GateSettings), ("estimate", EstimateSettings)):
            if not isinstance(getattr(self, name), cls):
                raise ParameterError(f"{name} must be a {cls.__name__}, got {getattr(self, name)!r}")
        if self.blas_threads is not None:
            _positive_int("blas_threads", self.blas_threads)
        _positive_int("blend_samples", self.blend_samples)
        if self.fallback_window_s is not None and not (math.isfinite(self.fallback_window_s)
                                                       and self.fallback_window_s > 0):
            raise ParameterError(f"fallback_window_s must be > 0 or None, got {self.fallback_window_s!r}")
        for name in ("fallback_hold_s", "shadow_history_s", "dwell_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ParameterError(f"{name} must be >= 0, got {v!r}")
        if not 0 < self.fallback_fraction <= 1:
            raise ParameterError(f"fallback_fraction must be in (0, 1], got {self.fallback_fraction!r}")
        if not self.detectors or not all(isinstance(d, Detector) for d in self.detectors):
            raise ParameterError(f"detectors must be a non-empty tuple of Detector, got {self.detectors!r}")

    @property
    def policy_object(self) -> Latch | Reidentify:
        """The policy as a strategy object."""
        return _POLICIES[self.policy]() if isinstance(self.policy, str) else self.policy


class SelfTuningRegulator(SwitchingController):
    """The adaptive controller: nominal LQG, ESPRIT detectors, payload estimate, critical region, bank.

    Follows the controller protocol (``dt``, ``reset()``, ``step(y, r) -> torque``), so it runs inside
    ``flexarm.sim`` or in a user's own loop.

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
        self.settings = RegulatorSettings() if settings is None else settings
        if not isinstance(self.settings, RegulatorSettings):
            raise ParameterError(f"settings must be a RegulatorSettings, got {type(self.settings).__name__}")
        self.nominal_design = nominal_design(apparatus) if nominal is None else nominal
        self.locus = payload_locus(apparatus, design=self.nominal_design) if locus is None else locus
        self.bank = ControllerBank(apparatus) if bank is None else bank
        self.name = name
        self.dt = apparatus.timing.dt
        self.torque_limit = apparatus.hub.torque_limit_n_m
        self.slew_duration_s = float(slew_duration_s)
        st = self.settings
        self.policy = st.policy_object
        self._front = FrontEnd(apparatus, st.front_end)
        self._decimation = st.front_end.decimation
        self._id_dt = self.dt * self._decimation
        self._n_inputs = st.front_end.n_inputs
        self._trackers = self._make_trackers()
        self._n_history = round(st.shadow_history_s / self.dt)
        self._n_fallback = (0 if st.fallback_window_s is None
                            else max(1, round(st.fallback_window_s / self.dt)))
        self._at_limit = np.zeros(max(1, self._n_fallback), dtype=bool)  # of the last samples, since the swap
        n_x = self.nominal_design.model.n_states
        self._hist_x = np.zeros((self._n_history, n_x))  # the nominal's estimate before each step
        self._hist_y = np.zeros((self._n_history, 3))
        self._hist_u = np.zeros(self._n_history)
        es = st.estimate
        self._payload = RollingPayloadFit(
            # estimates start on half the shortest record believed, so that the first one believed is warm
            PayloadEstimator(apparatus, self.nominal_design, picard_iterations=REFITS,
                             rtol=es.rel_3sigma / 300),  # Gauss–Newton to 1 % of the σ a swap needs
            max_record_s=es.record_max_s, min_record_s=es.record_min_s / 2, refresh_s=REFRESH_S,
            max_chi2=es.max_chi2)
        self._disturbance_gate = DisturbanceGate.from_settings(self.dt, st.gate)
        self.reset()

    def _make_trackers(self) -> list[ModalTracker]:
        """One ``ModalTracker`` per detector, the first fits staggered so that no two fall on the same period.

        A detector whose first fit would coincide with another's (modulo the fits' common period) fits its
        first window a few samples short of full instead (the window itself stays as asked).
        """
        dets = self.settings.detectors
        period = math.lcm(*(det.every for det in dets))
        used: set[int] = set()  # residues (mod period) of the decimated samples at which some detector fits
        trackers = []
        for det in dets:
            window, minimum = self._window_samples(det.window_s, det.block_rows)
            first = (window if det.first_fit_s is None
                     else min(window, max(minimum, round(det.first_fit_s / self._id_dt))))

            def residues(f: int, every: int = det.every) -> set[int]:
                return {(f - 1 + j * every) % period for j in range(period // every)}

            for shift in range(period):
                if not residues(first - shift) & used and first - shift >= minimum:
                    first -= shift
                    break
            used |= residues(first)
            trackers.append(ModalTracker(dt=self._id_dt, window=window, block_rows=det.block_rows, n_outputs=3,
                                         n_inputs=self._n_inputs, every=det.every, first_fit=first,
                                         max_order=det.max_order, stabilise=False, order_rule=det.order_rule,
                                         split=self.settings.split_fits))
        return trackers

    def _window_samples(self, window_s: float, block_rows: int) -> tuple[int, int]:
        """(identification samples in ``window_s``, the fewest that ``block_rows`` block rows need)."""
        window = round(window_s / self._id_dt)
        minimum = (self._n_inputs + 3) * block_rows + block_rows - 1
        if window < minimum:
            raise ParameterError(f"window_s = {window_s} s gives {window} identification samples, fewer than the "
                                 f"{minimum} that {block_rows} block rows need (identification at "
                                 f"{1.0 / self._id_dt:g} Hz: the control rate / decimation "
                                 f"{self._decimation}); lengthen the window, lower the decimation or "
                                 "use fewer block rows")
        return window, minimum

    # -- protocol ------------------------------------------------------------------------------------------
    def reset(self) -> None:
        self._active = LQGController(self.nominal_design, torque_limit=self.torque_limit,
                                     slew_duration_s=self.slew_duration_s, name="nominal")
        self._blend = TorqueBlend()
        self._payload.reset()
        self._front.reset()
        self._k = 0
        self.mode = Mode.NOMINAL
        self._shadow: LQGController | None = None  # the candidate bank controller, run without acting
        self._shadow_f: float | None = None
        self._candidates: list[tuple[Candidate, ...]] = [() for _ in self._trackers]
        self._forget_loop()
        self.events: list[ControllerEvent] = []
        self._undrained = 0
        self._disturbance_gate.reset()
        self._fed_t = 0.0  # time of the last sample given to the trackers
        self._hold_until = -math.inf  # no swap before this time (a fallback's hold)
        self._switched_t = -math.inf  # time of the last switch (the dwell time counts from it)
        self._confirmed_at: float | None = None  # when ESPRIT's candidate was first confirmed (patience)
        self._n_fallbacks = 0  # fallbacks since the doubling of the hold was last forgotten
        self.history: list[FitRecord] = []
        self.swapped_frequency_hz: float | None = None
        self.t = 0.0

    @property
    def _nominal_running(self) -> bool:
        return self.mode is not Mode.ADAPTED

    def step(self, y: np.ndarray, r: float = 0.0) -> float:
        """Torque (N·m) for this sample from measurements y = [hub angle, payload position, yaw] and set point r."""
        nominal = self._nominal_running
        record = self._n_history > 0 and nominal
        x_before = self._active.estimate if record else None
        y, u = self._active_torque(y, r)
        if record:
            i = self._n_recorded % self._n_history
            self._hist_x[i], self._hist_y[i], self._hist_u[i] = x_before, y, u
            self._n_recorded += 1
        if self._shadow is not None:
            self._shadow.step(y, r)
            self._shadow.correct_last_input(u)  # its estimator sees the torque really applied
        if self.settings.gate.saturation:
            self._disturbance_gate.saturated(u, self.torque_limit, (self._k + 1) * self.dt)
        if nominal:
            self._payload.append(y, u)
            if self.mode is Mode.HELD and self._k * self.dt >= self._hold_until:
                self.mode = Mode.CANDIDATE if any(self._candidates) else Mode.NOMINAL
        if self._n_fallback and not nominal and self._watch_saturation(u):
            pass  # fell back: this sample belongs to the old loop, and the trackers have just been reset
        elif (busy := self._k % self._decimation == 0 or any(tr.pending for tr in self._trackers)) \
                or self._payload.armed:
            with self._blas_limit():  # a sample for the trackers, the second half of a fit, the estimate
                if not self._identify(y, self._active.reference) and self._nominal_running:
                    self._estimate(1 if busy else self.settings.estimate.units)
        else:
            self._identify(y, self._active.reference)
        self._k += 1
        self.t = self._k * self.dt
        return float(u)

    def _watch_saturation(self, u: float) -> bool:
        """Hand the loop back to the nominal controller if a bank controller keeps the motor at its limit
        (see ``RegulatorSettings.fallback_window_s``); True if it did."""
        st = self.settings
        self._at_limit[self._since_swap % self._n_fallback] = at_torque_limit(u, self.torque_limit)
        self._since_swap += 1
        last_hold = st.fallback_hold_s * 2.0 ** (self._n_fallbacks - 1)
        if self._n_fallbacks and self._since_swap * self.dt >= 10.0 * last_hold:
            self._n_fallbacks = 0  # this bank controller has done well for ten holds: forget the doubling
        if self._since_swap < self._n_fallback:
            return False
        fraction = float(np.mean(self._at_limit))
        if fraction < st.fallback_fraction:
            return False
        t = (self._k + 1) * self.dt
        hold = st.fallback_hold_s * 2.0 ** self._n_fallbacks
        self._n_fallbacks += 1
        self.events.append(Fallback(time_s=t, controller="nominal", from_controller=self._active.name,
                                    saturated_fraction=fraction, window_s=self._n_fallback * self.dt, hold_s=hold))
        self._swap(self.nominal_design, "nominal", Mode.HELD)
        self.swapped_frequency_hz = None
        self._hold_until = t + hold
        return True

    def _estimate(self, units: int) -> None:
        """Advance the payload estimate by ``units`` work units, then try the swap.

        The estimate is armed for ``EstimateSettings.record_max_s`` after a disturbance (its first flagged
        sample is the record's origin) and after the last fit that showed a candidate.
        """
        if self.mode is Mode.CANDIDATE:
            self._candidate_k = self._k
        horizon = self.settings.estimate.record_max_s / self.dt
        armed = self._k - max(self._origin_k, self._candidate_k) <= horizon
        if armed and not self._payload.armed:
            self._payload.arm()
        elif not armed and self._payload.armed:
            self._payload.disarm()
        if self._payload.armed and units:
            self._payload.work(units)
        self._try_swap()

    # -- identification ------------------------------------------------------------------------------------
    def _blas_limit(self) -> contextlib.AbstractContextManager:
        return one_blas_thread(self.settings.blas_threads)

    def _identify(self, y: np.ndarray, reference: float) -> bool:
        """Gate, front end and detectors for this sample; True if the controller was switched."""
        if self._complete_fits():
            return True  # a switch: this sample belongs to the old loop
        gated, event = self._disturbance_gate(self._active.last_innovation, self._k * self.dt)
        if event is not None:
            self.events.append(event)
            if self._nominal_running:
                self._payload.restart()  # the record starts at the disturbance's first flagged sample
                self._origin_k = self._k
        sample = self._front(self._k, y, reference, gated)
        return sample is not None and self._feed(*sample)

    def _feed(self, yk: np.ndarray, uk: np.ndarray) -> bool:
        self._fed_t = self._k * self.dt
        for i, tracker in enumerate(self._trackers):
            fit = tracker.update(yk, uk if self._n_inputs else None)
            if fit is not None and self._consider(i, fit, self._fed_t):
                return True  # a switch: the other detectors' fits of this sample are of the old loop's data
        return False

    def _complete_fits(self) -> bool:
        """Finish the split fits prepared at the last identification sample; True if one led to a switch."""
        for i, tracker in enumerate(self._trackers):
            fit = tracker.complete() if tracker.pending else None
            if fit is not None and self._consider(i, fit, self._fed_t):
                return True
        return False

    def _consider(self, i: int, fit: ModalFit, t: float) -> bool:
        """Take one fit, of the window ending at time ``t``, into detector ``i``'s confirmation; True if it led
        to a switch (a revert).

        A fit of the same data as the detector's previous one (no valid column has entered its window since:
        every sample in between was gated or dropped) is no new evidence and is skipped.
        """
        added = self._trackers[i].columns_added
        if added == self._columns_seen[i]:
            return False
        self._columns_seen[i] = added
        det = self.settings.detectors[i]
        adapted = self.mode is Mode.ADAPTED
        watching = not adapted or self.policy.watches()
        min_snr = max(det.min_snr, self.policy.min_snr) if adapted and watching else det.min_snr
        inside, accepted = accepted_poles(fit, self.locus.region, min_snr=min_snr)
        accepted &= watching
        self.history.append(FitRecord(time_s=t, s=fit.s.copy(), damping=fit.damping.copy(),
                                      confident=fit.confident.copy(), in_region=inside.copy(), order=fit.order,
                                      snr=fit.snr.copy(), candidate=accepted.copy(), detector=i))
        if not watching:
            return False  # the fit is kept for Figure 5, and nothing is decided from it
        self._candidates[i] = confirm(self._candidates[i], fit, t, self.locus.region, det, min_snr=min_snr)
        if not self._candidates[i]:
            if not adapted and not any(self._candidates):
                self._shadow, self._shadow_f = None, None
                if self.mode is Mode.CANDIDATE:
                    self.mode = Mode.NOMINAL
            return False
        if not adapted:
            if self.mode is Mode.NOMINAL:
                self.mode = Mode.CANDIDATE
            self._candidate_windows[i] = t  # the end of the window of this detector's latest candidate
            if self.settings.bank == "grid":
                self._start_shadow(float(self.locus.lookup(self._candidates[i][-1].s)))
            return False
        if len(self._candidates[i]) >= det.confirmations and self._dwelt():
            self._revert(i, fit, t)
            return True
        return False

    # -- supervisor ----------------------------------------------------------------------------------------
    def _dwelt(self) -> bool:
        return self._k * self.dt >= self._switched_t + self.settings.dwell_s

    def _evidence(self, i: int, t_window: float) -> dict:
        """The ESPRIT evidence of detector ``i``'s confirmed candidate (its last ``confirmations`` fits)."""
        cands = self._candidates[i][-self.settings.detectors[i].confirmations:]
        s_hat = complex(np.median([c.s.real for c in cands]), np.median([c.s.imag for c in cands]))
        window_s = self._trackers[i].window * self._id_dt
        return {"pole_re": s_hat.real, "pole_im": s_hat.imag, "damped_frequency_hz": s_hat.imag / (2 * math.pi),
                "damping": float(damping_ratio(s_hat)), "snr": min(c.snr for c in cands),
                "window_start_s": t_window - window_s, "window_end_s": t_window,
                "confirming_fit_times_s": tuple(c.time_s for c in cands), "detector": i,
                "esprit_frequency_hz": float(self.locus.lookup(s_hat))}

    def _confirmed(self) -> int | None:
        """The detector whose candidate is confirmed (``Detector.confirmations`` fits) with the highest SNR."""
        best, snr = None, -math.inf
        for i, (det, cands) in enumerate(zip(self.settings.detectors, self._candidates, strict=True)):
            if len(cands) >= det.confirmations and cands[-1].snr > snr:
                best, snr = i, cands[-1].snr
        return best

    def _try_swap(self) -> None:
        """Swap when ESPRIT's candidate is confirmed and the payload estimate is ready and agrees with it, or,
        after ``EstimateSettings.patience_s`` without a believed estimate, on ESPRIT's own frequency if the last
        estimate still finds a pendulum there (``_plausible``)."""
        if self.mode is not Mode.CANDIDATE or not self._dwelt():
            return
        i = self._confirmed()
        if i is None:
            self._confirmed_at = None
            return
        t = self._k * self.dt
        if self._confirmed_at is None:
            self._confirmed_at = t
        es = self.settings.estimate
        evidence = self._evidence(i, self._candidate_windows[i])
        est = self._payload.latest
        if est is not None and est.ready(es.rel_3sigma) and est.duration_s >= es.record_min_s:
            f_hat = est.frequency_hz
            if abs(evidence["esprit_frequency_hz"] / f_hat - 1.0) > es.agreement:
                return
            sigma_hz, record_s, evaluations = est.sigma_hz, est.duration_s, est.evaluations
        elif (t - self._confirmed_at >= es.patience_s and evidence["snr"] >= es.model_free_min_snr
              and self._plausible(evidence["esprit_frequency_hz"])):
            f_hat = evidence["esprit_frequency_hz"]  # model-free: the known-arm model does not explain the data
            sigma_hz, record_s, evaluations = math.nan, 0.0, 0
        else:
            return
        self.events.append(Detect(time_s=t, identified_frequency_hz=f_hat, sigma_hz=sigma_hz,
                                  record_s=record_s, estimate_evaluations=evaluations, **evidence))
        if self.settings.bank == "grid":
            f_design, design = self.bank.nearest(f_hat)
            name = f"bank {f_design:.1f} Hz"
        else:
            f_design, design = f_hat, self.bank.design(f_hat)
            name = f"bank {f_design:.3f} Hz"
        warm = self._shadow if self._shadow is not None and self._shadow_f == f_design else None
        if warm is None:
            warm = self._replayed(design, name)
        self._swap(design, name, Mode.ADAPTED, warm=warm)
        self._payload.disarm()
        self._confirmed_at = None
        self.swapped_frequency_hz = f_hat
        self.events.append(Swap(time_s=t, identified_frequency_hz=f_hat, grid_frequency_hz=f_design,
                                controller=self._active.name))

    def _plausible(self, f_esprit: float) -> bool:
        """The last payload estimate, believed or not, found a pendulum swinging near ESPRIT's frequency: inside
        the band, not at its edge (where a locked pendulum's record lands), within
        ``EstimateSettings.agreement``, and at least ``EstimateSettings.min_swing_rad`` in amplitude."""
        last, es = self._payload.last, self.settings.estimate
        return (last is not None and not last.at_band_edge and last.pendulum_amplitude_rad >= es.min_swing_rad
                and abs(f_esprit / last.frequency_hz - 1.0) <= es.agreement)

    def _revert(self, i: int, fit: ModalFit, t_window: float) -> None:
        """Policy 'reidentify': a confirmed critical pole after a swap hands the loop back to the nominal."""
        self.events.append(Revert(time_s=self._k * self.dt, controller="nominal", **self._evidence(i, t_window),
                                  order=fit.order))
        self._swap(self.nominal_design, "nominal", Mode.NOMINAL)
        self.swapped_frequency_hz = None

    def _start_shadow(self, f_hat: float) -> None:
        """Run the bank controller nearest to ``f_hat`` in the background (estimator only) from now on.

        While a candidate is held, the candidate controller's estimator runs on the same measurements and
        applied torques, so that at the swap it already knows the pendulum's swing (``_replayed``).
        """
        f_grid, design = self.bank.nearest(f_hat)
        if self._shadow is not None and self._shadow_f == f_grid:
            return
        self._shadow, self._shadow_f = self._replayed(design, f"bank {f_grid:.1f} Hz"), f_grid

    def _replayed(self, design: LQGDesign, name: str) -> LQGController:
        """A controller of ``design`` whose estimator starts from the nominal estimate of ``shadow_history_s``
        ago, mapped through the physical coordinates, and has caught up over the recorded samples since
        (``LQGController.estimate_from``)."""
        shadow = LQGController(design, torque_limit=self.torque_limit, slew_duration_s=self.slew_duration_s,
                               name=name)
        shadow.set_tracking_state(self._active.tracking_state())
        n = min(self._n_recorded, self._n_history)
        if n:
            idx = (self._n_recorded - n + np.arange(n)) % self._n_history  # oldest first
            x0 = map_estimate(self._active.design.model, self._hist_x[idx[0]], design.model)
            shadow.estimate_from(x0, self._hist_y[idx], self._hist_u[idx])
        else:
            shadow.set_estimate(transfer_estimate(self._active, shadow))
        return shadow

    def _swap(self, design: LQGDesign, name: str, mode: Mode, warm: LQGController | None = None) -> None:
        old = self._active
        if warm is not None:
            new = warm  # its estimator has been running on the loop's data since the first candidate
        else:
            new = LQGController(design, torque_limit=self.torque_limit, slew_duration_s=self.slew_duration_s,
                                name=name)
            new.set_tracking_state(old.tracking_state())
            new.set_estimate(transfer_estimate(old, new))
        self._shadow, self._shadow_f = None, None
        self._blend.start(old, self.settings.blend_samples)
        self._active = new
        self.mode = mode
        self._switched_t = self._k * self.dt
        self._forget_loop()

    def _forget_loop(self) -> None:
        """Start the identification and the loop's bookkeeping afresh (at a reset, and at a switch: the windows,
        the prefilter, the candidates and the recorded estimates hold data of the old loop)."""
        for tracker in self._trackers:
            tracker.reset()
        self._front.reset(filter_only=True)
        self._candidates = [() for _ in self._trackers]
        self._columns_seen = [-1] * len(self._trackers)  # columns_added of each detector's last fit
        self._n_recorded = 0  # samples recorded in the _hist_* rings since the start or the last swap
        self._at_limit[:] = False  # the fallback's window of torques at the limit, since the swap
        self._since_swap = 0
        self._payload.restart(keep_last=0)  # the loop has changed: a new record from the next sample
        self._origin_k = self._k
        self._candidate_k = -(10**9)  # the last control period with a candidate held
        self._candidate_windows = [0.0] * len(self._trackers)
