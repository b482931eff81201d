"""Metrics computed from logged signals (no simulation state here): envelopes, settling, run metrics."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import find_peaks

from ..control.controller import at_torque_limit
from ..errors import DataError

__all__ = ["CONTROLLED_RMS_RAD", "CONTROL_WINDOW_S", "DETECTION_TOLERANCE_PCT", "OVER_THE_TOP_RAD", "EnvelopeFit",
           "envelope_decay_rate", "envelope_fit", "envelope_peaks", "jsonable", "run_metrics",
           "settling_time"]


def envelope_peaks(t: np.ndarray, x: np.ndarray, *,
                   min_separation_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Times and values of the local maxima of |x| (one per half cycle), each shape (k,).

    ``min_separation_s`` keeps only the highest of peaks closer than that (s): about a third of a period
    suppresses the ripple of faster modes and the noise maxima near the zero crossings.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.shape != x.shape or t.ndim != 1:
        raise DataError(f"t and x must be 1-D of equal length, got shapes {t.shape} and {x.shape}")
    distance = None
    if min_separation_s is not None and t.size > 1:
        distance = max(1, round(float(min_separation_s) / float(t[1] - t[0])))
    idx, _ = find_peaks(np.abs(x), distance=distance)
    return t[idx], np.abs(x[idx])


def envelope_decay_rate(t: np.ndarray, x: np.ndarray, *, t_start: float | None = None,
                        t_end: float | None = None, min_separation_s: float | None = None) -> float:
    """Exponential decay rate sigma (1/s) of the envelope of an oscillation, |x| ~ exp(−sigma t).

    Fitted by least squares to log |x| at the local maxima of |x| between ``t_start`` and ``t_end``.
    Returns NaN if fewer than three peaks are available. A noise floor flattens this fit: see
    ``envelope_fit`` for a fit that models it.

    Parameters
    ----------
    t, x : ndarray, shape (n,)
        Time (s) and the oscillating signal (any unit).
    t_start, t_end : float, optional
        Window of peak times (s).
    min_separation_s : float, optional
        See ``envelope_peaks``.
    """
    tp, ap = envelope_peaks(t, x, min_separation_s=min_separation_s)
    keep = np.ones(tp.size, dtype=bool)
    if t_start is not None:
        keep &= tp >= t_start
    if t_end is not None:
        keep &= tp <= t_end
    keep &= ap > 0
    tp, ap = tp[keep], ap[keep]
    if tp.size < 3:
        return float("nan")
    slope = np.polyfit(tp, np.log(ap), 1)[0]
    return float(-slope)


def settling_time(t: np.ndarray, x: np.ndarray, *, t_start: float, fraction: float = 0.1,
                  peak: float | None = None, interpolate: bool = False,
                  min_separation_s: float | None = None) -> float | None:
    """Time after ``t_start`` from which the envelope of |x| stays below ``fraction`` of its peak (s).

    The envelope is the sequence of local maxima of |x| after ``t_start``. Returns None if it never settles
    within the record.

    Parameters
    ----------
    t, x : ndarray, shape (n,)
        Time (s) and the oscillating signal.
    t_start : float
        Start of the settling interval (s); the result is measured from it.
    fraction : float, default 0.1
    peak : float, optional
        The peak the fraction refers to (default: the largest envelope peak after ``t_start``). When given,
        (t_start, peak) counts as the first point of the envelope (a release from a held angle starts at
        its peak, which is not a local maximum of the record).
    interpolate : bool, default False
        False: the time of the first envelope peak below the threshold after the last one above it.
        True: the time at which the envelope crosses the threshold, interpolating log |x| linearly between
        those two peaks (exact for an exponential envelope).
    min_separation_s : float, optional
        See ``envelope_peaks``.
    """
    tp, ap = envelope_peaks(t, x, min_separation_s=min_separation_s)
    keep = tp >= t_start
    tp, ap = tp[keep], ap[keep]
    if peak is not None:
        tp, ap = np.concatenate([[t_start], tp]), np.concatenate([[float(peak)], ap])
    if tp.size == 0:
        return None
    threshold = fraction * ap.max()
    above = np.nonzero(ap >= threshold)[0]
    last = above[-1]
    if last == tp.size - 1:
        return None
    t_settle = tp[last + 1]
    if interpolate and ap[last + 1] > 0:
        # log |x| linear between the two peaks: crossing where it equals log(threshold)
        la, lb, lt = math.log(ap[last]), math.log(ap[last + 1]), math.log(threshold)
        t_settle = tp[last] + (la - lt) / (la - lb) * (tp[last + 1] - tp[last]) if la > lb else tp[last]
    return float(t_settle - t_start)


# -- run metrics (issue 5 item 3) -----------------------------------------------------------------------------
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


@dataclass(frozen=True)
class EnvelopeFit:
    """Envelope model |x|_peaks ≈ sqrt(A² exp(−2 sigma (t − t0)) + F²) fitted by ``envelope_fit``.

    Attributes
    ----------
    decay_rate_per_s : float     sigma, 1/s (negative for a growing oscillation; NaN if not fitted)
    amplitude : float            A, unit of x
    floor : float                F, the level the envelope settles to (noise floor), unit of x
    t0 : float                   time of the first peak used, s
    n_peaks : int
    method : str                 'floor model', or 'line to the floor' when fewer than three peaks stand
                                 above the floor (see ``envelope_fit``), or '' if not fitted
    """

    decay_rate_per_s: float
    amplitude: float
    floor: float
    t0: float
    n_peaks: int
    method: str = ""


_NO_FIT = EnvelopeFit(math.nan, math.nan, math.nan, math.nan, 0)
_FLOOR_F_STATISTIC = 4.0
"""The floor model is kept when its extra parameter's F statistic against the straight line exceeds this."""


def envelope_fit(t: np.ndarray, x: np.ndarray, *, t_start: float, frequency_hz: float | None = None) -> EnvelopeFit:
    """Decay rate of an oscillation's envelope from ``t_start`` to the end, with a noise floor modelled.

    The closed loop keeps the pendulum swinging at a floor set by the sensor noise (R1: 2–12 mrad rms), so
    a straight line through log |x| flattens as soon as the envelope reaches it. Here the peaks of |x|
    (merged closer than 0.3 / frequency_hz, ``envelope_peaks``) are fitted in log space by

        |x|_peak(t) = sqrt(A² exp(−2 sigma (t − t0)) + F²)

    (a decaying oscillation plus an independent narrow-band one of amplitude F add in power), with a robust
    (soft-L1) loss and several starting points. The fit starts at the largest peak within two periods of
    ``t_start`` (an impulse takes a half cycle to build the swing up). If the envelope never levels off (the
    floor model, against the straight line through log |x| that it contains, does not explain the peaks
    significantly better: F statistic of its extra parameter below 4; or the last third of the peaks
    still falls steadily, slope t statistic below −3, at more than half the overall rate), sigma is the
    slope of a robust straight line through log |x| (method 'line (no floor reached…)'). When fewer than
    three peaks of the decaying part stand above the floor (a swing stopped within about a cycle), sigma
    is not determined by that model; it is then the slope of log |x| from the first peak to the first peak at the floor.

    Parameters
    ----------
    t, x : ndarray, shape (n,)
        Time (s) and the oscillating signal (the true pendulum angle, rad).
    t_start : float
        Start of the interval (s): the swap, or the excitation.
    frequency_hz : float, optional
        Oscillation frequency (Hz), for the peak merging and the search window (default 1.2 Hz).

    Returns
    -------
    EnvelopeFit
        NaN fields if fewer than four peaks follow ``t_start``.
    """
    from scipy.optimize import least_squares

    f = 1.2 if frequency_hz is None else float(frequency_hz)
    if not f > 0:
        raise DataError(f"frequency_hz must be > 0, got {frequency_hz!r}")
    tp, ap = envelope_peaks(t, x, min_separation_s=0.3 / f)
    keep = (tp >= t_start) & (ap > 0)
    tp, ap = tp[keep], ap[keep]
    if tp.size < 4:
        return _NO_FIT
    early = np.nonzero(tp <= t_start + 2.0 / f)[0]
    i0 = int(early[np.argmax(ap[early])]) if early.size else 0
    tp, ap = tp[i0:], ap[i0:]
    if tp.size < 4:
        return _NO_FIT
    tau = tp - tp[0]
    la = np.log(ap)

    def residual(p: np.ndarray) -> np.ndarray:
        log_a, sigma, log_f = p
        return la - 0.5 * np.logaddexp(2.0 * log_a - 2.0 * sigma * tau, 2.0 * log_f)

    def jacobian(p: np.ndarray) -> np.ndarray:
        log_a, sigma, log_f = p
        a, b = 2.0 * log_a - 2.0 * sigma * tau, 2.0 * log_f
        w = 1.0 / (1.0 + np.exp(np.clip(b - a, -700.0, 700.0)))  # share of the decaying part in the power
        return -np.column_stack([w, -tau * w, 1.0 - w])

    lo, hi = [la.min() - 5.0, -20.0, la.min() - 20.0], [la.max() + 5.0, 200.0, la.max() + 1.0]
    best = None
    for sigma0, log_f0 in ((0.05, la.min()), (0.5, la.min()), (5.0, la.min()), (0.5, float(np.median(la))),
                           (5.0, float(np.median(la)))):
        p0 = np.clip([la[0], sigma0, log_f0], np.add(lo, 1e-6), np.subtract(hi, 1e-6))
        r = least_squares(residual, p0, jac=jacobian, loss="soft_l1", f_scale=0.3, bounds=(lo, hi))
        if best is None or r.cost < best.cost:
            best = r
    log_a, sigma, log_f = best.x
    # Has the envelope reached a floor at all? The straight line through log |x| is the floor model without
    # its floor (nested, one parameter fewer): keep the floor only if it explains the peaks significantly
    # better (F statistic of the extra parameter > 4, p < 0.05). Otherwise a floor fitted to
    # the slow decay of a lightly damped swing would take its tail for noise.
    # And a floor is flat: if the last third of the peaks still falls steadily (a slope t statistic below
    # -3: a clean decline, not the scatter of a random floor) at more than half the overall rate, the
    # swing has not reached one.
    slope, intercept = _robust_line(tau, la, intercept=True)
    rss_line = float(np.sum((la - (intercept + slope * tau)) ** 2))
    rss_floor = float(np.sum(residual(best.x) ** 2))
    dof = tau.size - 3
    f_stat = (rss_line - rss_floor) / max(rss_floor / max(dof, 1), 1e-300)
    tail = tau >= tau[-1] * 2.0 / 3.0
    falls = False
    if tail.sum() >= 4:
        t_tail = _slope_t_statistic(tau[tail], la[tail])
        falls = t_tail < -3.0 and _robust_line(tau[tail], la[tail]) < 0.5 * slope
    if dof < 1 or f_stat < _FLOOR_F_STATISTIC or falls:
        why = f"the tail still falls, t = {t_tail:.3g}" if falls else f"F = {f_stat:.3g}"
        return EnvelopeFit(decay_rate_per_s=float(-slope), amplitude=float(ap[0]), floor=0.0, t0=float(tp[0]),
                           n_peaks=int(tp.size), method=f"line (no floor reached; {why})")
    amplitude, floor = math.exp(log_a), math.exp(log_f)
    # The decaying part must stay above the floor for a few peaks for sigma to be determined. A swing
    # stopped within a cycle or so (a well-damped bank controller) is not: then take the straight line through
    # log |x| from the first peak to the first one at the floor (decaying part <= F, envelope <= sqrt(2) F).
    n_above = int(np.sum(log_a - sigma * tau >= log_f))
    method = "floor model"
    if n_above < 3:
        at_floor = np.nonzero(ap <= math.sqrt(2.0) * floor)[0]
        end = int(at_floor[0]) if at_floor.size else tp.size - 1
        end = max(end, 1)
        sigma = float(-np.polyfit(tau[: end + 1], la[: end + 1], 1)[0])
        method = "line to the floor"
    return EnvelopeFit(decay_rate_per_s=float(sigma), amplitude=float(amplitude), floor=float(floor),
                       t0=float(tp[0]), n_peaks=int(tp.size), method=method)


def _slope_t_statistic(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y on x divided by its standard error (-inf for an exact decline)."""
    xc = x - x.mean()
    sxx = float(xc @ xc)
    if sxx <= 0.0:
        return 0.0
    b = float(xc @ (y - y.mean())) / sxx
    resid = y - y.mean() - b * xc
    se = math.sqrt(float(resid @ resid) / max(x.size - 2, 1) / sxx)
    return b / se if se > 0.0 else math.copysign(math.inf, b) if b != 0.0 else 0.0


def _robust_line(x: np.ndarray, y: np.ndarray, *, intercept: bool = False):
    """Slope (and, with ``intercept``, the intercept) of a straight line fitted to (x, y) with a soft-L1
    loss (outlying peaks count less)."""
    from scipy.optimize import least_squares

    b0 = np.polyfit(x, y, 1)
    r = least_squares(lambda p: y - (p[0] * x + p[1]), b0, loss="soft_l1", f_scale=0.3)
    return (float(r.x[0]), float(r.x[1])) if intercept else float(r.x[0])


def run_metrics(signals: Any, events: list[dict[str, Any]], *, scenario: str, controller: str,
                pendulum_frequency_hz: float | None, pendulum_free: bool, excitation_time_s: float | None,
                slew_duration_s: float | None = None, wall_time_s: float | None = None,
                torque_limit_n_m: float | None = None) -> dict[str, Any]:
    """The metrics of one closed-loop run (issue 5 item 3), as a JSON-serialisable dict.

    Parameters
    ----------
    signals : Signals
        The engine's log (``flexarm.sim.engine.Signals``: columns by name).
    events : list of dict
        The run's events; controller events of kind ``"swap"`` (with ``identified_frequency_hz``) and
        ``"detect"`` (or ``"detection"``) are read, and the scenario's ``"slew_start"``.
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
    dict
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
    t_end = float(t[-1])
    controller_events = [e for e in events if e.get("source") == "controller"]
    swap_events = [e for e in controller_events if e.get("kind") == "swap"]
    swaps = [{"time_s": float(e["time_s"]),
              "identified_frequency_hz": e.get("identified_frequency_hz", e.get("frequency_hz"))}
             for e in swap_events]
    swap_times = [s["time_s"] for s in swaps]
    detect_times = [float(e["time_s"]) for e in controller_events if e.get("kind") in ("detect", "detection")]
    t_ex = excitation_time_s
    m: dict[str, Any] = {
        "scenario": scenario,
        "controller": controller,
        "pendulum_frequency_hz": pendulum_frequency_hz,
        "duration_s": t_end - float(t[0]),
        "wall_time_s": wall_time_s,
        "excitation_time_s": t_ex,
        "swaps": swaps,
        "n_swaps": len(swaps),
        "swaps_before_excitation": None if t_ex is None else sum(1 for s in swap_times if s < t_ex - 1e-9),
    }
    first_swap = None if t_ex is None else _first_after(swap_times, t_ex)
    first_detect = None if t_ex is None else _first_after(detect_times, t_ex)
    detected = first_detect if first_detect is not None else first_swap
    m["detection_delay_s"] = None if detected is None or t_ex is None else detected - t_ex
    m["swap_delay_s"] = None if first_swap is None or t_ex is None else first_swap - t_ex
    f_id = swaps[-1]["identified_frequency_hz"] if swaps else None
    m["identified_frequency_hz"] = f_id
    m["frequency_error_pct"] = (100.0 * (f_id - pendulum_frequency_hz) / pendulum_frequency_hz
                                if f_id is not None and pendulum_frequency_hz else None)

    # Pendulum (true angle, logging only).
    phi = np.asarray(signals["pendulum_angle_rad"], dtype=float)
    pend = {"pendulum_peak_rad": None, "pendulum_settling_time_s": None, "pendulum_decay_rate_per_s": None,
            "pendulum_decay_from_s": None, "pendulum_envelope_floor_rad": None, "pendulum_final_rms_rad": None,
            "pendulum_over_the_top": None, "pendulum_rotating_at_end": None, "pendulum_late_rms_rad": None,
            "pendulum_settled": None, "controlled": None, "detected": None}
    if pendulum_free and t_ex is not None and t_ex <= t_end:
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
        sep = 0.3 / (pendulum_frequency_hz or 1.2)
        # A pendulum that went over the top has no envelope to settle: its |phi| may grow without a local
        # maximum (rotating) and the 10 % test would pass at once.
        pend["pendulum_settling_time_s"] = None if over else settling_time(
            t, phi, t_start=t_ex, fraction=0.1, peak=peak, interpolate=True, min_separation_s=sep)
        pend["pendulum_settled"] = pend["pendulum_settling_time_s"] is not None
        pend["detected"] = bool(not m["swaps_before_excitation"] and first_swap is not None
                                and m["frequency_error_pct"] is not None
                                and abs(m["frequency_error_pct"]) <= DETECTION_TOLERANCE_PCT)
        t_fit = first_swap if first_swap is not None else t_ex
        pend["pendulum_decay_from_s"] = t_fit
        fit = envelope_fit(t, phi, t_start=t_fit, frequency_hz=pendulum_frequency_hz)
        pend["pendulum_decay_rate_per_s"] = fit.decay_rate_per_s
        pend["pendulum_envelope_floor_rad"] = fit.floor
        tail = t >= t_end - 0.2 * (t_end - t_ex)
        pend["pendulum_final_rms_rad"] = float(np.sqrt(np.mean(phi[tail] ** 2)))
    m.update(pend)

    # Payload tracking.
    pos = np.asarray(signals["payload_position_m"], dtype=float)
    err = np.asarray(signals["payload_error_m"], dtype=float)
    target = np.asarray(signals["payload_setpoint_m"], dtype=float)
    m["payload_rms_error_m"] = float(np.sqrt(np.mean(err**2)))
    m["payload_max_error_m"] = float(np.max(np.abs(err)))
    m["payload_final_error_m"] = float(pos[-1] - target[-1])
    slews = [e for e in events if e.get("kind") == "slew_start"]
    slew = {"slew_final_error_m": None, "slew_time_to_1cm_s": None, "slew_overshoot_m": None}
    if slews:
        ev = slews[-1]
        t_s = float(ev["time_s"])
        goal = float(ev["setpoint_m"]) if "setpoint_m" in ev else float(target[-1])
        t_done = t_s + (slew_duration_s or 0.0)
        if t_done <= t_end:
            k = int(np.searchsorted(t, t_done - 1e-9))
            slew["slew_final_error_m"] = float(pos[k] - goal)
        slew["slew_time_to_1cm_s"] = _time_to_stay_within(t, pos - goal, 0.01, t_s)
        start = float(ev.get("previous_setpoint_m", pos[min(t.size - 1, int(np.searchsorted(t, t_s - 1e-9)))]))
        direction = math.copysign(1.0, goal - start) if goal != start else 1.0
        after = t >= t_s - 1e-9
        slew["slew_overshoot_m"] = max(0.0, float(np.max(direction * (pos[after] - goal))))
    m.update(slew)

    # Actuator, arm, sensors.
    u_cmd = np.asarray(signals["torque_command_n_m"], dtype=float)
    u = np.asarray(signals["torque_applied_n_m"], dtype=float)
    m["peak_torque_n_m"] = float(np.max(np.abs(u)))
    m["torque_rms_n_m"] = float(np.sqrt(np.mean(u**2)))
    saturated = (at_torque_limit(u, torque_limit_n_m) if torque_limit_n_m is not None
                 else np.abs(u_cmd - u) > 1e-12)
    m["saturated_fraction"] = float(np.mean(saturated))
    m["saturated_at_end"] = bool(np.any(saturated[t > t_end - CONTROL_WINDOW_S]))
    m["max_deflection_m"] = float(np.max(np.abs(np.asarray(signals["deflection_m"], dtype=float))))
    m["vision_lost_samples"] = int(np.sum(np.asarray(signals["vision_valid"]) < 0.5))
    names = list(getattr(signals, "controller_names", ()))
    m["controllers_used"] = names
    codes = np.asarray(signals["active_controller"])
    m["final_controller"] = names[int(codes[-1])] if names else None
    return jsonable(m)
