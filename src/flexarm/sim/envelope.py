"""The pendulum's swing envelope from a logged angle: its peaks, decay rate, settling time and a fit with a noise
floor (no simulation state here; ``flexarm.sim.metrics`` reads them)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from ..errors import DataError

__all__ = ["EnvelopeFit", "envelope_decay_rate", "envelope_fit", "envelope_peaks", "settling_time"]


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
