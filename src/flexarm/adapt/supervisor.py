"""The supervisor: a pure ``decide(state, evidence) -> (state, decision)`` over the loop's evidence.

The fifth room of Figure 3. It holds no data of the loop: what the detectors, the payload estimate and the
actuator show arrives as a frozen evidence record, the supervisor's own memory is a frozen
``SupervisorState``, and the answer is a new state and a decision (or None). The regulator
(``flexarm.adapt.regulator``) gathers the evidence and carries the decisions out (``flexarm.adapt.handover``).

Modes (``Mode``): the nominal controller runs with no candidate (NOMINAL) or while a detector holds one
(CANDIDATE); a bank controller runs (ADAPTED); the nominal controller runs after a fallback, no swap until
its hold ends (HELD). No switch follows another within ``dwell_s`` (Hespanha & Morse's dwell time), except a
fallback.

The evidence, one record per thing that happened in a control period, in the period's order:

- ``Tick``: the period starts (a fallback's hold may end);
- ``FitTaken``: a detector took a fit into its confirmation (a candidate appears, is confirmed, vanishes);
- ``EstimateWorked``: the payload estimate has worked in this period (a swap may follow);
- ``Saturation``: under a bank controller, how much of the fallback's window the motor spent at its limit.

The strategies: the bank (``Bank``: the grid design nearest to f̂, or one designed for f̂), the policy after a
swap (``Latch``, ``Reidentify``), the model-free route (``ModelFree``: a swap on ESPRIT's own frequency when
no estimate is believed in time) and the saturation fallback (``SaturationFallback``, off by default).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..errors import ParameterError
from .estimate import PayloadEstimate
from .events import Detect, Fallback, Revert
from .strategies import (
    Bank,
    Latch,
    Mode,
    ModelFree,
    Reidentify,
    SaturationFallback,
    SupervisorSettings,
    policy_named,
)

__all__ = [
    "Bank",
    "Candidacy",
    "EspritEvidence",
    "EstimateWorked",
    "FallBack",
    "FitTaken",
    "Latch",
    "Mode",
    "ModelFree",
    "Reidentify",
    "RevertToNominal",
    "Saturation",
    "SaturationFallback",
    "SupervisorSettings",
    "SupervisorState",
    "SwapIn",
    "Tick",
    "decide",
    "policy_named",
]




# -- state and evidence ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SupervisorState:
    """The supervisor's memory (read-only; ``decide`` returns a new one).

    Attributes
    ----------
    mode : Mode
    switched_s : float or None
        Time of the last switch of the controller (s; None: none yet).
    confirmed_s : float or None
        When ESPRIT's candidate was first confirmed while waiting for the estimate (s; None: not confirmed).
    hold_until_s : float or None
        No swap before this time (s; a fallback's hold; None: no hold).
    fallbacks : int
        Fallbacks since the doubling of the hold was last forgotten.
    """

    mode: Mode = Mode.NOMINAL
    switched_s: float | None = None
    confirmed_s: float | None = None
    hold_until_s: float | None = None
    fallbacks: int = 0


@dataclass(frozen=True)
class EspritEvidence:
    """A detector's confirmed candidate: the median pole of its last ``confirmations`` fits (rad/s), its
    damped frequency (Hz), damping ratio, the least SNR of those fits, the window (s), the fits' times (s), the
    detector and the pole's floating frequency through the locus (Hz)."""

    pole_re: float
    pole_im: float
    damped_frequency_hz: float
    damping: float
    snr: float
    window_start_s: float
    window_end_s: float
    confirming_fit_times_s: tuple[float, ...]
    detector: int
    esprit_frequency_hz: float

    def fields(self) -> dict:
        """The fields by name (for an event)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class Tick:
    """Control period ``sample`` (of ``dt`` s) begins under the nominal controller; ``candidate_held``: some
    detector holds a candidate."""

    sample: int
    dt: float
    candidate_held: bool


@dataclass(frozen=True)
class FitTaken:
    """Detector ``detector`` took a fit into its confirmation in period ``sample``.

    Attributes
    ----------
    held : bool
        The detector holds a candidate after the fit.
    any_held : bool
        Some detector holds one.
    candidate_frequency_hz : float or None
        The floating frequency of the detector's latest candidate through the locus (Hz).
    confirmed : EspritEvidence or None
        The detector's confirmed candidate (``Detector.confirmations`` consecutive fits), else None.
    order : int
        The fit's model order.
    """

    sample: int
    dt: float
    detector: int
    held: bool
    any_held: bool
    candidate_frequency_hz: float | None
    confirmed: EspritEvidence | None
    order: int


@dataclass(frozen=True)
class EstimateWorked:
    """The payload estimate has worked in period ``sample``.

    Attributes
    ----------
    confirmed : EspritEvidence or None
        The confirmed candidate with the highest SNR among the detectors, else None.
    believed : PayloadEstimate or None
        The latest estimate that the estimate room believes (``RollingPayloadFit.believed``).
    last : PayloadEstimate or None
        The most recent estimate, believed or not.
    """

    sample: int
    dt: float
    confirmed: EspritEvidence | None
    believed: PayloadEstimate | None
    last: PayloadEstimate | None


@dataclass(frozen=True)
class Saturation:
    """Under a bank controller in period ``sample``: the share of the fallback's window at the torque limit
    (None until the window has filled since the swap), and the samples since the swap (this one included)."""

    sample: int
    dt: float
    fraction: float | None
    samples_since_swap: int


Evidence = Tick | FitTaken | EstimateWorked | Saturation


# -- decisions -------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Candidacy:
    """Run the candidate controller for ``frequency_hz`` in the background (None: stop it)."""

    frequency_hz: float | None


@dataclass(frozen=True)
class SwapIn:
    """Swap in the bank controller for ``detect.identified_frequency_hz``; ``detect`` is the event."""

    detect: Detect


@dataclass(frozen=True)
class RevertToNominal:
    """Back to the nominal controller (policy ``Reidentify``); ``revert`` is the event."""

    revert: Revert


@dataclass(frozen=True)
class FallBack:
    """Back to the nominal controller, held (``SaturationFallback``); ``fallback`` is the event (without the
    outgoing controller's name, which the regulator adds)."""

    fallback: Fallback


Decision = Candidacy | SwapIn | RevertToNominal | FallBack


def listening(state: SupervisorState, settings: SupervisorSettings, detector_min_snr: float) -> float | None:
    """The SNR threshold a detector's fits are confirmed at in ``state`` (None: the fits decide nothing, after a
    swap under ``Latch``)."""
    if state.mode is not Mode.ADAPTED:
        return detector_min_snr
    if not settings.policy.watches():
        return None
    return max(detector_min_snr, settings.policy.min_snr)


def _dwelt(state: SupervisorState, settings: SupervisorSettings, t: float) -> bool:
    return state.switched_s is None or t >= state.switched_s + settings.dwell_s


_DEFAULT_SETTINGS = SupervisorSettings()


def decide(state: SupervisorState, evidence: Evidence,
           settings: SupervisorSettings = _DEFAULT_SETTINGS) -> tuple[SupervisorState, Decision | None]:
    """The supervisor's next state and decision (None: nothing to do) on one piece of evidence.

    Parameters
    ----------
    state : SupervisorState
    evidence : Tick, FitTaken, EstimateWorked or Saturation
    settings : SupervisorSettings

    Returns
    -------
    (SupervisorState, decision)
        The decision is a ``Candidacy``, ``SwapIn``, ``RevertToNominal``, ``FallBack`` or None.
    """
    if isinstance(evidence, Tick):
        return _tick(state, evidence), None
    if isinstance(evidence, FitTaken):
        return _fit(state, evidence, settings)
    if isinstance(evidence, EstimateWorked):
        return _swap(state, evidence, settings)
    if isinstance(evidence, Saturation):
        return _saturation(state, evidence, settings)
    raise ParameterError(f"evidence must be a Tick, FitTaken, EstimateWorked or Saturation, got {evidence!r}")


def _tick(state: SupervisorState, ev: Tick) -> SupervisorState:
    if state.mode is Mode.HELD and state.hold_until_s is not None and ev.sample * ev.dt >= state.hold_until_s:
        return dataclasses.replace(state, mode=Mode.CANDIDATE if ev.candidate_held else Mode.NOMINAL)
    return state


def _fit(state: SupervisorState, ev: FitTaken, st: SupervisorSettings):
    adapted = state.mode is Mode.ADAPTED
    if not ev.held:
        if adapted or ev.any_held:
            return state, None
        mode = Mode.NOMINAL if state.mode is Mode.CANDIDATE else state.mode
        return dataclasses.replace(state, mode=mode), Candidacy(None)
    if not adapted:
        mode = Mode.CANDIDATE if state.mode is Mode.NOMINAL else state.mode
        decision = Candidacy(ev.candidate_frequency_hz) if st.bank is Bank.GRID else None
        return dataclasses.replace(state, mode=mode), decision
    t = ev.sample * ev.dt
    if ev.confirmed is None or not _dwelt(state, st, t):
        return state, None
    revert = Revert(time_s=t, controller="nominal", **ev.confirmed.fields(), order=ev.order)
    return dataclasses.replace(state, mode=Mode.NOMINAL, switched_s=t), RevertToNominal(revert)


def _swap(state: SupervisorState, ev: EstimateWorked, st: SupervisorSettings):
    t = ev.sample * ev.dt
    if state.mode is not Mode.CANDIDATE or not _dwelt(state, st, t):
        return state, None
    esprit = ev.confirmed
    if esprit is None:
        return dataclasses.replace(state, confirmed_s=None), None
    if state.confirmed_s is None:
        state = dataclasses.replace(state, confirmed_s=t)
    est, mf = ev.believed, st.model_free
    if est is not None:
        f_hat = est.frequency_hz
        if abs(esprit.esprit_frequency_hz / f_hat - 1.0) > st.agreement:
            return state, None
        sigma_hz, record_s, evaluations = est.sigma_hz, est.duration_s, est.evaluations
    elif (mf is not None and t - state.confirmed_s >= mf.patience_s and esprit.snr >= mf.min_snr
          and _plausible(ev.last, esprit.esprit_frequency_hz, mf, st.agreement)):
        f_hat = esprit.esprit_frequency_hz  # model-free: the known-arm model does not explain the data
        sigma_hz, record_s, evaluations = math.nan, 0.0, 0
    else:
        return state, None
    detect = Detect(time_s=t, identified_frequency_hz=f_hat, sigma_hz=sigma_hz, record_s=record_s,
                    estimate_evaluations=evaluations, **esprit.fields())
    return dataclasses.replace(state, mode=Mode.ADAPTED, switched_s=t, confirmed_s=None), SwapIn(detect)


def _plausible(last: PayloadEstimate | None, f_esprit: float, mf: ModelFree, agreement: float) -> bool:
    """The last payload estimate, believed or not, found a pendulum swinging near ESPRIT's frequency: inside the
    band, not at its edge (where a locked pendulum's record lands), within ``agreement``, and at least
    ``ModelFree.min_swing_rad`` in amplitude."""
    return (last is not None and not last.at_band_edge and last.pendulum_amplitude_rad >= mf.min_swing_rad
            and abs(f_esprit / last.frequency_hz - 1.0) <= agreement)


def _saturation(state: SupervisorState, ev: Saturation, st: SupervisorSettings):
    fb = st.fallback
    if fb is None or state.mode is not Mode.ADAPTED:
        return state, None
    if state.fallbacks and ev.samples_since_swap * ev.dt >= 10.0 * (fb.hold_s * 2.0 ** (state.fallbacks - 1)):
        state = dataclasses.replace(state, fallbacks=0)  # the bank controller has done well for ten holds
    if ev.fraction is None or ev.fraction < fb.fraction:
        return state, None
    t = (ev.sample + 1) * ev.dt
    hold = fb.hold_s * 2.0 ** state.fallbacks
    fallback = Fallback(time_s=t, controller="nominal", saturated_fraction=ev.fraction,
                        window_s=max(1, round(fb.window_s / ev.dt)) * ev.dt, hold_s=hold)
    return (SupervisorState(mode=Mode.HELD, switched_s=ev.sample * ev.dt, confirmed_s=state.confirmed_s,
                            hold_until_s=t + hold, fallbacks=state.fallbacks + 1), FallBack(fallback))
