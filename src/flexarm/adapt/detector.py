"""The detector: ESPRIT's confirmation rule, a pure function of the fits and the critical region.

A pole that rises above the noise (``ModalFit.snr`` >= ``min_snr``; optionally also the identifier's own
stabilisation flag, ``ModalFit.confident``) and lies in the critical region, in ``confirmations``
consecutive fits at a consistent frequency, is a confirmed candidate for the payload mode. Which detector's
fits count, and what a confirmed candidate leads to (a swap once the payload estimate agrees, a revert), is
the supervisor's business (``flexarm.adapt.regulator``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..ident import ModalFit, ModalTracker
from ..poles import damping_ratio
from .locus import CriticalRegion
from .supervisor import EspritEvidence

__all__ = ["DEFAULT_DETECTORS", "Candidate", "ConfirmationRule", "Detector", "Detectors", "FitRecord",
           "accepted_poles", "confirm"]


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

    Notes
    -----
    The identifier chooses its order by the 'gap' rule (``flexarm.ident.esprit(order_rule='gap')``: the last
    large singular-value drop), up to its own bound, and skips the stabilisation models the regulator does not
    read (docs/tuning.md).
    """

    window_s: float
    block_rows: int
    min_snr: float
    confirmations: int
    confirm_tolerance: float
    first_fit_s: float | None = None
    every: int = 2

    def __post_init__(self) -> None:
        if isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 1:
            raise ParameterError(f"every must be a positive integer, got {self.every!r}")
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


class Detectors:
    """The detectors room: one ``ModalTracker`` per ``Detector`` on the front end's samples, their confirmations,
    and every fit recorded (for Figure 5).

    The trackers' first fits are staggered so that no two detectors fit in the same period: a detector whose
    first fit would coincide with another's (modulo the fits' common period) fits its first window a few
    samples short of full instead (the window itself stays as asked). A fit of the same data as the
    detector's previous one (no valid column has entered its window since: every sample in between was gated
    or dropped) is no new evidence and is skipped.

    Parameters
    ----------
    detectors : tuple of Detector
    dt : float
        The identification sample period (s): the control period times the front end's decimation.
    n_inputs : int
        Input channels of the front end's samples (0 or 1).
    locus : PayloadLocus
        The critical region, and the lookup from a critical pole to a floating frequency.
    """

    def __init__(self, detectors: tuple[Detector, ...], *, dt: float, n_inputs: int, locus) -> None:
        if not detectors or not all(isinstance(d, Detector) for d in detectors):
            raise ParameterError(f"detectors must be a non-empty tuple of Detector, got {detectors!r}")
        self.detectors = tuple(detectors)
        self.dt = dt
        self.n_inputs = n_inputs
        self.locus = locus
        self.trackers = self._make_trackers()
        self.history: list[FitRecord] = []
        self.reset()

    def _make_trackers(self) -> list[ModalTracker]:
        dets = self.detectors
        period = math.lcm(*(det.every for det in dets))
        used: set[int] = set()  # residues (mod period) of the identification samples at which some detector fits
        trackers = []
        self._first: list[int] = []
        for det in dets:
            window, minimum = self._window_samples(det.window_s, det.block_rows)
            first = (window if det.first_fit_s is None
                     else min(window, max(minimum, round(det.first_fit_s / self.dt))))

            def residues(f: int, every: int = det.every) -> set[int]:
                return {(f - 1 + j * every) % period for j in range(period // every)}

            for shift in range(period):
                if not residues(first - shift) & used and first - shift >= minimum:
                    first -= shift
                    break
            used |= residues(first)
            trackers.append(ModalTracker(dt=self.dt, window=window, block_rows=det.block_rows, n_outputs=3,
                                         n_inputs=self.n_inputs, every=det.every, first_fit=first,
                                         stabilise=False, order_rule="gap"))
        return trackers

    def _window_samples(self, window_s: float, block_rows: int) -> tuple[int, int]:
        """(identification samples in ``window_s``, the fewest that ``block_rows`` block rows need)."""
        window = round(window_s / self.dt)
        minimum = (self.n_inputs + 3) * block_rows + block_rows - 1
        if window < minimum:
            raise ParameterError(f"window_s = {window_s} s gives {window} identification samples, fewer than the "
                                 f"{minimum} that {block_rows} block rows need (identification at "
                                 f"{1.0 / self.dt:g} Hz: the control rate / the front end's decimation); "
                                 "lengthen the window, lower the decimation or use fewer block rows")
        return window, minimum

    def reset(self) -> None:
        """Start afresh (at a start, and at a switch: the windows and candidates hold data of the old loop)."""
        for tracker in self.trackers:
            tracker.reset()
        self.candidates: list[tuple[Candidate, ...]] = [() for _ in self.trackers]
        self._columns_seen = [-1] * len(self.trackers)  # columns_added of each detector's last fit
        self._windows = [0.0] * len(self.trackers)  # the window end of each detector's latest candidate (s)
        self.prepared: list[tuple[tuple, float] | None] = [None] * len(self.trackers)

    def clear_history(self) -> None:
        self.history = []

    @property
    def any_held(self) -> bool:
        """Some detector holds a candidate."""
        return any(self.candidates)

    @property
    def pending(self) -> bool:
        """A fit's first half waits for ``finish`` (``push(..., split=True)``)."""
        return any(p is not None for p in self.prepared)

    def push(self, i: int, yk: np.ndarray, uk: np.ndarray, t: float, *, split: bool = False) -> ModalFit | None:
        """Detector ``i`` takes the sample of the window ending at ``t`` (s); its fit if one is due (with ``split``,
        only its first half is computed now, and ``finish(i)`` returns it)."""
        tracker = self.trackers[i]
        if not tracker.push(yk, uk if self.n_inputs else None):
            return None
        if split:
            prepared = tracker.prepare()
            self.prepared[i] = None if prepared is None else (prepared, t)
            return None
        prepared = tracker.prepare()
        return None if prepared is None else tracker.finish(prepared)

    def finish(self, i: int) -> tuple[ModalFit | None, float]:
        """(detector ``i``'s fit whose first half ``push`` prepared, the end of its window (s))."""
        prepared, t = self.prepared[i]
        self.prepared[i] = None
        return self.trackers[i].finish(prepared), t

    def take(self, i: int, fit: ModalFit, t: float, min_snr: float | None) -> bool:
        """Record detector ``i``'s fit of the window ending at ``t`` (s) and, unless ``min_snr`` is None (the
        fits decide nothing), take it into the detector's confirmation at that SNR threshold; True if it was
        taken (it is new evidence)."""
        added = self.trackers[i].columns_added
        if added == self._columns_seen[i]:
            return False
        self._columns_seen[i] = added
        det = self.detectors[i]
        threshold = det.min_snr if min_snr is None else min_snr
        inside, accepted = accepted_poles(fit, self.locus.region, min_snr=threshold)
        accepted &= min_snr is not None
        self.history.append(FitRecord(time_s=t, s=fit.s.copy(), damping=fit.damping.copy(),
                                      confident=fit.confident.copy(), in_region=inside.copy(), order=fit.order,
                                      snr=fit.snr.copy(), candidate=accepted.copy(), detector=i))
        if min_snr is None:
            return False
        self.candidates[i] = confirm(self.candidates[i], fit, t, self.locus.region, det, min_snr=min_snr)
        if self.candidates[i]:
            self._windows[i] = t
        return True

    def candidate_frequency_hz(self, i: int) -> float | None:
        """The floating frequency of detector ``i``'s latest candidate through the locus (Hz), or None."""
        return float(self.locus.lookup(self.candidates[i][-1].s)) if self.candidates[i] else None

    def confirmed(self, i: int, t_window: float | None = None) -> EspritEvidence | None:
        """Detector ``i``'s confirmed candidate (its last ``confirmations`` fits), with the window ending at
        ``t_window`` (default: the window of its latest candidate), or None if it is not confirmed."""
        det, cands = self.detectors[i], self.candidates[i]
        if len(cands) < det.confirmations:
            return None
        cands = cands[-det.confirmations:]
        s_hat = complex(np.median([c.s.real for c in cands]), np.median([c.s.imag for c in cands]))
        t_end = self._windows[i] if t_window is None else t_window
        window_s = self.trackers[i].window * self.dt
        return EspritEvidence(pole_re=s_hat.real, pole_im=s_hat.imag, damped_frequency_hz=s_hat.imag / (2 * math.pi),
                              damping=float(damping_ratio(s_hat)), snr=min(c.snr for c in cands),
                              window_start_s=t_end - window_s, window_end_s=t_end,
                              confirming_fit_times_s=tuple(c.time_s for c in cands), detector=i,
                              esprit_frequency_hz=float(self.locus.lookup(s_hat)))

    def strongest(self) -> EspritEvidence | None:
        """The confirmed candidate with the highest SNR among the detectors (its latest fit's), or None."""
        best, snr = None, -math.inf
        for i, (det, cands) in enumerate(zip(self.detectors, self.candidates, strict=True)):
            if len(cands) >= det.confirmations and cands[-1].snr > snr:
                best, snr = i, cands[-1].snr
        return None if best is None else self.confirmed(best)
