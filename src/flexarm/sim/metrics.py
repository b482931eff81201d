"""The run metrics computed from logged signals (no simulation state here), as a frozen ``Metrics`` record built
from small named parts (adaptation, pendulum, payload, slew, actuator); the envelope functions they use are
``flexarm.sim.envelope``."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..plant.actuator import at_torque_limit
from .envelope import EnvelopeFit, envelope_decay_rate, envelope_fit, envelope_peaks, settling_time
from .signals import RunEvent

__all__ = ["CONTROLLED_RMS_RAD", "CONTROL_WINDOW_S", "DETECTION_TOLERANCE_PCT", "OVER_THE_TOP_RAD", "EnvelopeFit",
           "Metrics", "envelope_decay_rate", "envelope_fit", "envelope_peaks", "jsonable", "run_metrics",
           "settling_time"]


OVER_THE_TOP_RAD = math.pi / 2
"""A pendulum whose angle from the vertical passes ±90° (its bob above the pivot's height) has gone over the
top: such a run is never 'settled' or 'controlled'."""

CONTROL_WINDOW_S = 5.0
"""The end of a run over which 'controlled' is judged, s: the last 5 s (6–12 periods at 1.2–2.5 Hz)."""

CONTROLLED_RMS_RAD = 0.05
"""'Controlled': the swing's rms over the last ``CONTROL_WINDOW_S`` is below this, rad (2.9°). The
closed loops leave a noise-driven floor of 2–12 mrad rms with R1's sensors; 0.05 rad is four times the
largest floor, and a tenth of the rms of the drop-and-slew's undamped 45° swing (0.56 rad)."""

DETECTION_TOLERANCE_PCT = 5.0
"""'Detected': a swap at or after the excitation (none before it) whose frequency is within this of the
truth, % (the lower margin of the critical region is 10 %, physics.md §5; the bank grid's 0.1 Hz spacing
is 4–8 % of the frequency)."""

def jsonable(obj: Any) -> Any:
    """A copy of ``obj`` made of JSON types: numpy scalars and arrays to Python, NaN/inf to None,
    complex numbers to [re, im], tuples to lists, dataclasses to dicts, other objects to ``str``."""
    if obj is None or isinstance(obj, bool | str):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, complex | np.complexfloating):
        return [jsonable(obj.real), jsonable(obj.imag)]
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()] if obj.ndim else jsonable(obj.item())
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [jsonable(v) for v in obj]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return jsonable({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)})
    return str(obj)


def _first_after(times: list[float], t0: float) -> float | None:
    later = [t for t in times if t >= t0 - 1e-9]
    return min(later) if later else None


def _time_to_stay_within(t: np.ndarray, err: np.ndarray, bound: float, t_start: float) -> float | None:
    """Time after ``t_start`` from which |err| <= bound until the end of the record (s); None if never."""
    m = t >= t_start - 1e-12
    tt, e = t[m], np.abs(err[m])
    if tt.size == 0 or e[-1] > bound:
        return None
    outside = np.nonzero(e > bound)[0]
    return 0.0 if outside.size == 0 else float(tt[outside[-1] + 1] - t_start)


def run_metrics(signals: Any, events: Sequence[RunEvent], *, scenario: str, controller: str,
                pendulum_frequency_hz: float | None, pendulum_free: bool, excitation_time_s: float | None,
                slew_duration_s: float | None = None, wall_time_s: float | None = None,
                torque_limit_n_m: float | None = None) -> Metrics:
    """The metrics of one closed-loop run (issue 5 item 3), as a frozen ``Metrics`` record (``to_dict()``: JSON).

    Parameters
    ----------
    signals : Signals
        The engine's log (``flexarm.sim.engine.Signals``: columns by name).
    events : sequence of RunEvent
        The run's events (``flexarm.sim.signals.RunEvent``); controller events of kind ``"swap"`` (with
        ``identified_frequency_hz``) and ``"detect"`` (or ``"detection"``) are read, and the scenario's
        ``"slew_start"``.
    scenario, controller : str
    pendulum_frequency_hz : float or None
        The TRUE floating frequency (None for a rigid payload).
    pendulum_free : bool
        Whether the pendulum is free at some time of the run (pendulum metrics are None otherwise).
    excitation_time_s : float or None
        The event that excites the pendulum (the second impulse; the release in drop-and-slew).
    slew_duration_s : float, optional
        Duration of the slew profile, for the slew metrics (s).
    wall_time_s : float, optional
    torque_limit_n_m : float, optional
        The motor's limit (N·m): ``saturated_fraction`` counts the samples at it. Without it, the samples
        whose command the motor clipped.

    Returns
    -------
    Metrics
        ``scenario``, ``controller``, ``pendulum_frequency_hz``, ``duration_s``, ``wall_time_s``,
        ``excitation_time_s``; adaptation: ``swaps`` (list of {``time_s``, ``identified_frequency_hz``}),
        ``n_swaps``, ``swaps_before_excitation``, ``detection_delay_s`` (first detection, or else first
        swap, at or after the excitation, minus the excitation time), ``swap_delay_s``,
        ``identified_frequency_hz`` (of the last swap), ``frequency_error_pct`` (signed, of the truth);
        pendulum (TRUE angle): ``pendulum_peak_rad`` (largest |phi| from the excitation on),
        ``pendulum_settling_time_s`` (from the excitation until the envelope stays below 10 % of that
        peak, interpolated; None if never), ``pendulum_decay_rate_per_s`` (``envelope_fit`` from the first
        swap after the excitation, or else from the excitation, to the end), ``pendulum_decay_from_s``,
        ``pendulum_envelope_floor_rad`` (the fitted floor), ``pendulum_final_rms_rad`` (rms over the last
        20 % of the interval from the excitation), ``pendulum_over_the_top`` (the peak passed ±90°,
        ``OVER_THE_TOP_RAD``; the settling time is then None), ``pendulum_rotating_at_end`` (the angle from
        the hanging position, wrapped to [−π, π), passes ±90° in the last ``CONTROL_WINDOW_S``),
        ``pendulum_late_rms_rad`` (rms of that wrapped angle over the last ``CONTROL_WINDOW_S``),
        ``pendulum_settled`` (a settling time exists: never over the top); detection apart from control:
        ``detected`` (a correct swap: none before the excitation, one at or after it, and the last swap's
        frequency within ``DETECTION_TOLERANCE_PCT`` of the truth), ``controlled`` (never over the top,
        and the late rms below ``CONTROLLED_RMS_RAD``; None if the run ends less than
        ``CONTROL_WINDOW_S`` after the excitation); payload:
        ``payload_rms_error_m`` (tangential position against the shaped reference, whole run),
        ``payload_max_error_m``, ``payload_final_error_m`` (position minus set point at the last sample),
        ``slew_final_error_m`` (position minus target when the slew profile ends), ``slew_time_to_1cm_s``
        (from the slew start until the position stays within 1 cm of the target), ``slew_overshoot_m``;
        actuator and arm: ``peak_torque_n_m`` (applied), ``torque_rms_n_m``, ``saturated_fraction`` (of the samples),
        ``saturated_at_end`` (a sample at the limit in the last ``CONTROL_WINDOW_S``: a loop that ends at
        its limit), ``max_deflection_m``; ``vision_lost_samples``; ``controllers_used``, ``final_controller``.
        Quantities that do not apply are None.
    """
    t = np.asarray(signals["time_s"], dtype=float)
    t_ex = excitation_time_s
    adaptation = _adaptation(events, t_ex, pendulum_frequency_hz)
    first_swap = None if t_ex is None else _first_after([s["time_s"] for s in adaptation["swaps"]], t_ex)
    parts = {
        "scenario": scenario,
        "controller": controller,
        "pendulum_frequency_hz": pendulum_frequency_hz,
        "duration_s": float(t[-1]) - float(t[0]),
        "wall_time_s": wall_time_s,
        "excitation_time_s": t_ex,
        **adaptation,
        **_pendulum(t, np.asarray(signals["pendulum_angle_rad"], dtype=float), t_ex=t_ex, first_swap=first_swap,
                    free=pendulum_free, frequency_hz=pendulum_frequency_hz, adaptation=adaptation),
        **_payload(signals),
        **_slew(t, signals, events, slew_duration_s),
        **_actuator(t, signals, torque_limit_n_m),
    }
    return Metrics(**jsonable(parts))


def _adaptation(events: Sequence[RunEvent], t_ex: float | None, f_true: float | None) -> dict[str, Any]:
    """The controller's swaps and detections against the excitation (see ``run_metrics``)."""
    controller_events = [e for e in events if e.source == "controller"]
    swaps = [{"time_s": e.time_s,
              "identified_frequency_hz": e.details.get("identified_frequency_hz", e.details.get("frequency_hz"))}
             for e in controller_events if e.kind == "swap"]
    swap_times = [s["time_s"] for s in swaps]
    detect_times = [e.time_s for e in controller_events if e.kind in ("detect", "detection")]
    first_swap = None if t_ex is None else _first_after(swap_times, t_ex)
    first_detect = None if t_ex is None else _first_after(detect_times, t_ex)
    detected = first_detect if first_detect is not None else first_swap
    f_id = swaps[-1]["identified_frequency_hz"] if swaps else None
    return {
        "swaps": swaps,
        "n_swaps": len(swaps),
        "swaps_before_excitation": None if t_ex is None else sum(1 for s in swap_times if s < t_ex - 1e-9),
        "detection_delay_s": None if detected is None or t_ex is None else detected - t_ex,
        "swap_delay_s": None if first_swap is None or t_ex is None else first_swap - t_ex,
        "identified_frequency_hz": f_id,
        "frequency_error_pct": (100.0 * (f_id - f_true) / f_true if f_id is not None and f_true else None),
    }


def _pendulum(t: np.ndarray, phi: np.ndarray, *, t_ex: float | None, first_swap: float | None, free: bool,
              frequency_hz: float | None, adaptation: dict[str, Any]) -> dict[str, Any]:
    """The true pendulum angle from the excitation on (logging only), and 'detected' and 'controlled'."""
    pend: dict[str, Any] = {
        "pendulum_peak_rad": None, "pendulum_settling_time_s": None, "pendulum_decay_rate_per_s": None,
        "pendulum_decay_from_s": None, "pendulum_envelope_floor_rad": None, "pendulum_final_rms_rad": None,
        "pendulum_over_the_top": None, "pendulum_rotating_at_end": None, "pendulum_late_rms_rad": None,
        "pendulum_settled": None, "controlled": None, "detected": None}
    t_end = float(t[-1])
    if not (free and t_ex is not None and t_ex <= t_end):
        return pend
    after = t >= t_ex - 1e-9
    peak = float(np.max(np.abs(phi[after])))
    pend["pendulum_peak_rad"] = peak
    over = peak > OVER_THE_TOP_RAD
    pend["pendulum_over_the_top"] = over
    # The angle from the hanging position, wrapped to [-pi, pi): a pendulum that went round and hangs
    # again at 2 pi k is hanging, not swinging.
    swing = np.mod(phi + math.pi, 2.0 * math.pi) - math.pi
    window = t >= t_end - CONTROL_WINDOW_S - 1e-9
    pend["pendulum_rotating_at_end"] = bool(np.max(np.abs(swing[window])) > OVER_THE_TOP_RAD)
    late_rms = float(np.sqrt(np.mean(swing[window] ** 2)))
    pend["pendulum_late_rms_rad"] = late_rms
    if t_end - t_ex >= CONTROL_WINDOW_S - 1e-9:
        pend["controlled"] = bool(not over and late_rms < CONTROLLED_RMS_RAD)
    sep = 0.3 / (frequency_hz or 1.2)
    # A pendulum that went over the top has no envelope to settle: its |phi| may grow without a local
    # maximum (rotating) and the 10 % test would pass at once.
    pend["pendulum_settling_time_s"] = None if over else settling_time(
        t, phi, t_start=t_ex, fraction=0.1, peak=peak, interpolate=True, min_separation_s=sep)
    pend["pendulum_settled"] = pend["pendulum_settling_time_s"] is not None
    err = adaptation["frequency_error_pct"]
    pend["detected"] = bool(not adaptation["swaps_before_excitation"] and first_swap is not None
                            and err is not None and abs(err) <= DETECTION_TOLERANCE_PCT)
    t_fit = first_swap if first_swap is not None else t_ex
    pend["pendulum_decay_from_s"] = t_fit
    fit = envelope_fit(t, phi, t_start=t_fit, frequency_hz=frequency_hz)
    pend["pendulum_decay_rate_per_s"] = fit.decay_rate_per_s
    pend["pendulum_envelope_floor_rad"] = fit.floor
    tail = t >= t_end - 0.2 * (t_end - t_ex)
    pend["pendulum_final_rms_rad"] = float(np.sqrt(np.mean(phi[tail] ** 2)))
    return pend


def _payload(signals: Any) -> dict[str, Any]:
    """Payload tracking over the whole run."""
    pos = np.asarray(signals["payload_position_m"], dtype=float)
    err = np.asarray(signals["payload_error_m"], dtype=float)
    target = np.asarray(signals["payload_setpoint_m"], dtype=float)
    return {"payload_rms_error_m": float(np.sqrt(np.mean(err**2))), "payload_max_error_m": float(np.max(np.abs(err))),
            "payload_final_error_m": float(pos[-1] - target[-1])}


def _slew(t: np.ndarray, signals: Any, events: Sequence[RunEvent], slew_duration_s: float | None) -> dict[str, Any]:
    """The last slew: the error when its profile ends, the time to stay within 1 cm, the overshoot."""
    slew = {"slew_final_error_m": None, "slew_time_to_1cm_s": None, "slew_overshoot_m": None}
    slews = [e for e in events if e.kind == "slew_start"]
    if not slews:
        return slew
    pos = np.asarray(signals["payload_position_m"], dtype=float)
    target = np.asarray(signals["payload_setpoint_m"], dtype=float)
    ev = slews[-1]
    t_s = ev.time_s
    goal = float(ev.details["setpoint_m"]) if "setpoint_m" in ev.details else float(target[-1])
    t_done = t_s + (slew_duration_s or 0.0)
    if t_done <= float(t[-1]):
        k = int(np.searchsorted(t, t_done - 1e-9))
        slew["slew_final_error_m"] = float(pos[k] - goal)
    slew["slew_time_to_1cm_s"] = _time_to_stay_within(t, pos - goal, 0.01, t_s)
    start = float(ev.details.get("previous_setpoint_m", pos[min(t.size - 1, int(np.searchsorted(t, t_s - 1e-9)))]))
    direction = math.copysign(1.0, goal - start) if goal != start else 1.0
    after = t >= t_s - 1e-9
    slew["slew_overshoot_m"] = max(0.0, float(np.max(direction * (pos[after] - goal))))
    return slew


def _actuator(t: np.ndarray, signals: Any, torque_limit_n_m: float | None) -> dict[str, Any]:
    """Actuator, arm and sensors, and the controllers used."""
    u_cmd = np.asarray(signals["torque_command_n_m"], dtype=float)
    u = np.asarray(signals["torque_applied_n_m"], dtype=float)
    saturated = (at_torque_limit(u, torque_limit_n_m) if torque_limit_n_m is not None
                 else np.abs(u_cmd - u) > 1e-12)
    names = list(getattr(signals, "controller_names", ()))
    codes = np.asarray(signals["active_controller"])
    return {"peak_torque_n_m": float(np.max(np.abs(u))), "torque_rms_n_m": float(np.sqrt(np.mean(u**2))),
            "saturated_fraction": float(np.mean(saturated)),
            "saturated_at_end": bool(np.any(saturated[t > float(t[-1]) - CONTROL_WINDOW_S])),
            "max_deflection_m": float(np.max(np.abs(np.asarray(signals["deflection_m"], dtype=float)))),
            "vision_lost_samples": int(np.sum(np.asarray(signals["vision_valid"]) < 0.5)),
            "controllers_used": names, "final_controller": names[int(codes[-1])] if names else None}


@dataclass(frozen=True)
class Metrics:
    """The metrics of one closed-loop run (read-only; ``run_metrics`` documents each field; ``to_dict()`` gives
    the JSON-ready dict that ``metrics.json`` holds). Quantities that do not apply are None; ``swaps`` is a
    tuple of {``time_s``, ``identified_frequency_hz``}. The run-level fields (``seed`` … ``real_time_factor``)
    are filled by ``flexarm.sim.run``."""

    scenario: str
    controller: str
    pendulum_frequency_hz: float | None
    duration_s: float
    wall_time_s: float | None
    excitation_time_s: float | None
    swaps: tuple[dict[str, Any], ...]
    n_swaps: int
    swaps_before_excitation: int | None
    detection_delay_s: float | None
    swap_delay_s: float | None
    identified_frequency_hz: float | None
    frequency_error_pct: float | None
    pendulum_peak_rad: float | None
    pendulum_settling_time_s: float | None
    pendulum_decay_rate_per_s: float | None
    pendulum_decay_from_s: float | None
    pendulum_envelope_floor_rad: float | None
    pendulum_final_rms_rad: float | None
    pendulum_over_the_top: bool | None
    pendulum_rotating_at_end: bool | None
    pendulum_late_rms_rad: float | None
    pendulum_settled: bool | None
    controlled: bool | None
    detected: bool | None
    payload_rms_error_m: float
    payload_max_error_m: float
    payload_final_error_m: float
    slew_final_error_m: float | None
    slew_time_to_1cm_s: float | None
    slew_overshoot_m: float | None
    peak_torque_n_m: float
    torque_rms_n_m: float
    saturated_fraction: float
    saturated_at_end: bool
    max_deflection_m: float
    vision_lost_samples: int
    controllers_used: tuple[str, ...]
    final_controller: str | None
    seed: int | list[int] | None = None
    payload: str | None = None
    payload_locked: bool | None = None
    pendulum_length_m: float | None = None
    setup_time_s: float | None = None
    real_time_factor: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "swaps", tuple(self.swaps))
        object.__setattr__(self, "controllers_used", tuple(self.controllers_used))

    def to_dict(self) -> dict[str, Any]:
        """``{name: value}`` in field order, JSON types only (tuples as lists)."""
        return jsonable({f.name: getattr(self, f.name) for f in dataclasses.fields(self)})
