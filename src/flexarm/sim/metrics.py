"""Metrics computed from logged signals (no simulation state here)."""

from __future__ import annotations

import numpy as np
from scipy.signal import find_peaks

from ..errors import DataError

__all__ = ["envelope_decay_rate", "envelope_peaks", "settling_time"]


def envelope_peaks(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Times and values of the local maxima of |x| (one per half cycle), each shape (k,)."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.shape != x.shape or t.ndim != 1:
        raise DataError(f"t and x must be 1-D of equal length, got shapes {t.shape} and {x.shape}")
    idx, _ = find_peaks(np.abs(x))
    return t[idx], np.abs(x[idx])


def envelope_decay_rate(t: np.ndarray, x: np.ndarray, *, t_start: float | None = None,
                        t_end: float | None = None) -> float:
    """Exponential decay rate sigma (1/s) of the envelope of an oscillation, |x| ~ exp(−sigma t).

    Fitted by least squares to log |x| at the local maxima of |x| between ``t_start`` and ``t_end``.
    Returns NaN if fewer than three peaks are available.
    """
    tp, ap = envelope_peaks(t, x)
    keep = np.ones(tp.size, dtype=bool)
    if t_start is not None:
        keep &= tp >= t_start
    if t_end is not None:
        keep &= tp <= t_end
    keep &= ap > 0
    if keep.sum() < 3:
        return float("nan")
    slope = np.polyfit(tp[keep], np.log(ap[keep]), 1)[0]
    return float(-slope)


def settling_time(t: np.ndarray, x: np.ndarray, *, t_start: float, fraction: float = 0.1) -> float | None:
    """Time after ``t_start`` from which the envelope of |x| stays below ``fraction`` of its peak (s).

    The envelope is the sequence of local maxima of |x| after ``t_start``. Returns None if it never settles
    within the record.
    """
    tp, ap = envelope_peaks(t, x)
    keep = tp >= t_start
    tp, ap = tp[keep], ap[keep]
    if tp.size == 0:
        return None
    threshold = fraction * ap.max()
    above = np.nonzero(ap >= threshold)[0]
    last = above[-1]
    if last == tp.size - 1:
        return None
    return float(tp[last + 1] - t_start)
