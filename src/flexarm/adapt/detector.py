"""The detector: ESPRIT's confirmation rule, a pure function of the fits and the critical region.

A pole that rises above the noise (``ModalFit.snr`` >= ``min_snr``; optionally also the identifier's own
stabilisation flag, ``ModalFit.confident``) and lies in the critical region, in ``confirmations``
consecutive fits at a consistent frequency, is a confirmed candidate for the payload mode. Which detector's
fits count, and what a confirmed candidate leads to (a swap once the payload estimate agrees, a revert), is
the supervisor's business (``flexarm.adapt.regulator``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..ident import ModalFit
from .locus import CriticalRegion

__all__ = ["DEFAULT_DETECTORS", "Candidate", "ConfirmationRule", "Detector", "FitRecord", "accepted_poles", "confirm"]


@dataclass(frozen=True)
class ConfirmationRule:
    """The confirmation rule alone (a ``Detector`` carries the same three fields with its window).

    Attributes
    ----------
    min_snr : float
        Smallest SNR of a candidate pole.
    confirmations : int
        Consecutive fits that must show the critical pole before it is believed.
    confirm_tolerance : float
        Relative frequency spread allowed between consecutive confirming fits.
    """

    min_snr: float
    confirmations: int
    confirm_tolerance: float

    def __post_init__(self) -> None:
        if isinstance(self.confirmations, bool) or not isinstance(self.confirmations, int) or self.confirmations < 1:
            raise ParameterError(f"confirmations must be a positive integer, got {self.confirmations!r}")
        if not self.min_snr > 0:
            raise ParameterError(f"min_snr must be > 0, got {self.min_snr!r}")
        if not 0 < self.confirm_tolerance < 1:
            raise ParameterError(f"confirm_tolerance must be in (0, 1), got {self.confirm_tolerance!r}")


@dataclass(frozen=True)
class Detector:
    """One sliding-window identifier and its confirmation rule.

    Attributes
    ----------
    window_s : float
        Length of the identification window (s).
    block_rows : int
        ESPRIT block rows M (at the decimated rate).
    min_snr : float
        Smallest ``ModalFit.snr`` of a candidate pole.
    confirmations : int
        Consecutive fits that must show the critical pole before it is believed.
    confirm_tolerance : float
        Relative frequency spread allowed between consecutive confirming fits.
    first_fit_s : float or None
        After a start (or a swap) the detector fits as soon as it holds this much data, on the growing
        window, instead of waiting for a full window (None: wait). Never less than the block rows need.
    every : int
        A fit every ``every`` decimated samples.
    max_order : int or None
        Upper bound on the identifier's automatic order (``ModalTracker(max_order=…)``; None: the
        identifier's own bound). A fit's cost grows with its order, and noisy long windows select orders
        of 20 and more.
    order_rule : {'gap', 'stable'}
        The identifier's automatic order rule (``flexarm.ident.esprit``; docs/tuning.md: 'gap').
    """

    window_s: float
    block_rows: int
    min_snr: float
    confirmations: int
    confirm_tolerance: float
    first_fit_s: float | None = None
    every: int = 2
    max_order: int | None = None
    order_rule: str = "gap"

    def __post_init__(self) -> None:
        if self.order_rule not in ("gap", "stable"):
            raise ParameterError(f"order_rule must be 'gap' or 'stable', got {self.order_rule!r}")
        if isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 1:
            raise ParameterError(f"every must be a positive integer, got {self.every!r}")
        bad_order = isinstance(self.max_order, bool) or not isinstance(self.max_order, int) or self.max_order < 1
        if self.max_order is not None and bad_order:
            raise ParameterError(f"max_order must be a positive integer or None, got {self.max_order!r}")
        for name in ("block_rows", "confirmations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParameterError(f"{name} must be a positive integer, got {v!r}")
        if not self.window_s > 0:
            raise ParameterError(f"window_s must be > 0, got {self.window_s!r}")
        if not self.min_snr > 0:
            raise ParameterError(f"min_snr must be > 0, got {self.min_snr!r}")
        if not 0 < self.confirm_tolerance < 1:
            raise ParameterError(f"confirm_tolerance must be in (0, 1), got {self.confirm_tolerance!r}")
        if self.first_fit_s is not None and not 0 < self.first_fit_s <= self.window_s:
            raise ParameterError(f"first_fit_s must be in (0, window_s] or None, got {self.first_fit_s!r}")


DEFAULT_DETECTORS = (
    Detector(window_s=4.0, block_rows=8, min_snr=3.0, confirmations=1, confirm_tolerance=0.1, first_fit_s=2.0),
    Detector(window_s=8.0, block_rows=25, min_snr=4.0, confirmations=6, confirm_tolerance=0.05, every=4),
)
"""A fast detector (8 block rows over 4 s, fitting from 2 s after a start, so that a release soon after the
start is not missed while its window fills), whose one fit at SNR >= 3 in the critical region is a candidate
that the payload estimate confirms or not, and a long, patient one (25 block rows over 8 s, a fit every
0.2 s, six consistent fits at SNR >= 4) for the weak swing an impulse leaves at low frequency; both fed by
the same front end. Tuning evidence: docs/tuning.md."""


@dataclass(frozen=True)
class FitRecord:
    """One identification: the time (s), the poles (s, rad/s), their damping, the identifier's ``confident``
    flags, which lie in the critical region, and which the regulator accepts as candidates (in the region,
    above its SNR threshold, and stable if it requires that; none after a latched swap)."""

    time_s: float
    s: np.ndarray
    damping: np.ndarray
    confident: np.ndarray
    in_region: np.ndarray
    order: int
    snr: np.ndarray
    candidate: np.ndarray
    detector: int = 0


@dataclass(frozen=True)
class Candidate:
    """The strongest accepted critical pole of one fit: the window's end (s), the pole (rad/s), its damping
    ratio and SNR."""

    time_s: float
    s: complex
    damping: float
    snr: float


def accepted_poles(fit: ModalFit, region: CriticalRegion, *, min_snr: float,
                   require_stable: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(in the critical region, accepted as candidates) for each pole of ``fit``: boolean arrays (n_poles,).

    A pole is accepted when its SNR is at least ``min_snr`` and it is not at the Nyquist frequency (or, with
    ``require_stable``, the identifier's ``confident`` flag is set).
    """
    inside = np.asarray(region.contains(fit.s), dtype=bool)
    ok = fit.confident if require_stable else ~fit.near_nyquist
    return inside, inside & ok & (fit.snr >= min_snr)


def confirm(candidates: tuple[Candidate, ...], fit: ModalFit, t: float, region: CriticalRegion,
            detector: Detector | ConfirmationRule, *, min_snr: float | None = None,
            require_stable: bool = False) -> tuple[Candidate, ...]:
    """The detector's candidates after one more fit (of the window ending at ``t``, s).

    Parameters
    ----------
    candidates : tuple of Candidate
        The consecutive candidates so far, oldest first.
    fit : ModalFit
    t : float
    region : CriticalRegion
    detector : Detector or ConfirmationRule
        Its ``min_snr``, ``confirmations`` and ``confirm_tolerance``.
    min_snr : float, optional
        The SNR threshold (default ``detector.min_snr``).
    require_stable : bool

    Returns
    -------
    tuple of Candidate
        Empty if the fit shows no accepted critical pole; the fit's strongest one appended to
        ``candidates`` if it lies within ``detector.confirm_tolerance`` of the last one's frequency, else
        alone. The candidate is confirmed when the tuple holds ``detector.confirmations`` of them.
    """
    _, hits = accepted_poles(fit, region, min_snr=detector.min_snr if min_snr is None else min_snr,
                             require_stable=require_stable)
    idx = np.nonzero(hits)[0]
    if idx.size == 0:
        return ()
    j = idx[int(np.argmax(fit.snr[idx]))]
    cand = Candidate(time_s=float(t), s=complex(fit.s[j]), damping=float(fit.damping[j]), snr=float(fit.snr[j]))
    if candidates and abs(cand.s.imag - candidates[-1].s.imag) > detector.confirm_tolerance * candidates[-1].s.imag:
        return (cand,)
    return (*candidates, cand)
