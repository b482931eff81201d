"""The payload estimator in the loop: the record since the excitation and a rolling maximum-likelihood fit on it.

The regulator keeps every measurement it received and every torque it applied (after the motor's limit) in a
ring of ``max_record_s``. The record that the estimator fits starts at the latest *origin*: the first sample
the disturbance gate flags (an unmeasured input: the impulse, a release), the start, or a change of the loop
the caller declares (``restart``). Any state at the origin is allowed (the estimator eliminates it), so the
only requirement is that no unmeasured input acts inside the record; when the record outgrows the ring its
oldest samples are dropped, which keeps every estimate's cost bounded.

Estimates are rolling: while the fit is *armed* (``arm``), a job (``PayloadEstimator.start``) runs on the
record so far, a few work units in each control period (``work(units)``, one model evaluation each, so
that the schedule, and the run, are deterministic); when it finishes, its result is
``latest`` and a new job starts on the longer record, warm-started at the last interior estimate (no grid
search, ≈ 25–30 model evaluations, ≈ 10 ms of CPU on 1–1.5 s records with one nonlinear refit, against
50–90 evaluations for a cold start), once the record has grown by at least ``refresh_s``.

An estimate whose reduced χ² exceeds ``max_chi2`` does not explain its record: an unmeasured input acts
inside it (an impulse too small for the gate, the release of a held pendulum, which the innovations of the
rigid-payload estimator do not always show). Its σ means nothing, and the origin moves to the middle of
that record (a bisection for the input: a release 2 s into a 2.3 s record is left behind in three
estimates); the next estimate starts cold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .estimator import EstimateJob, PayloadEstimate, PayloadEstimator

__all__ = ["REFITS", "REFRESH_S", "EstimateSettings", "RollingPayloadFit"]

REFITS = 1
"""Refits with the truth's nonlinear pendulum terms per rolling estimate (``PayloadEstimator(picard_iterations=…)``):
one removes the large-swing bias (−2.3 % → −0.8 % at 2.5 Hz after a 0.5 N·s impulse) at half the cost of
the estimator's default of eight (28 against 40–80 evaluations, warm-started)."""

REFRESH_S = 0.1
"""A new rolling estimate starts once the record has grown this much since the previous one started (s):
about the time a warm estimate takes at three evaluations per period (0.05 s changed no swap time)."""


@dataclass(frozen=True)
class EstimateSettings:
    """When the payload estimate runs, and when it is believed.

    Attributes
    ----------
    rel_3sigma : float
        The estimate is ready when 3σ/f̂ (Cramér–Rao) is at most this.
    agreement : float
        Largest relative difference between ESPRIT's candidate (through the locus) and f̂ at a swap.
    max_chi2 : float
        Largest reduced χ² of an estimate that explains its record (above it an input the gate missed acts inside).
    record_max_s : float
        Longest record fitted (s); the estimate runs this long after a disturbance, and while a candidate is held.
    record_min_s : float
        Shortest record believed (s): below it the encoder quantum is not white noise at 2.2–2.5 Hz (estimates
        start on half of it, so that the first one believed is warm-started).
    patience_s : float
        How long a confirmed ESPRIT candidate waits for a believed estimate (s); after that the swap goes on
        ESPRIT's own frequency through the locus (the paper's model-free route), because the known-arm model
        does not explain the record: the arm differs from its model by more than the estimate allows.
    min_swing_rad : float
        The smallest swing amplitude of that estimate for such a model-free swap (rad; 2°: a smaller swing
        needs no control, and a locked pendulum's record fits a swing near zero).
    model_free_min_snr : float
        The least SNR of the confirming ESPRIT fits for such a swap: ESPRIT alone decides only on a pole well
        above the noise (the detectors' own thresholds, 4–6, are set for decisions the estimate confirms).
    units : int
        Model evaluations of the estimate per control period (none in a period that feeds the detectors).
    """

    rel_3sigma: float = 0.03
    agreement: float = 0.15
    max_chi2: float = 2.0
    record_max_s: float = 3.0
    record_min_s: float = 0.7
    patience_s: float = 1.0
    min_swing_rad: float = math.radians(2.0)
    model_free_min_snr: float = 10.0
    units: int = 3

    def __post_init__(self) -> None:
        for name in ("rel_3sigma", "agreement"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0 < v < 1):
                raise ParameterError(f"{name} must be in (0, 1), got {v!r}")
        if not (isinstance(self.max_chi2, int | float) and self.max_chi2 > 1):
            raise ParameterError(f"max_chi2 must be a number > 1, got {self.max_chi2!r}")
        for name in ("record_max_s", "record_min_s", "patience_s", "min_swing_rad", "model_free_min_snr"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ParameterError(f"{name} must be a positive number of seconds, got {v!r}")
        if self.record_min_s > self.record_max_s:
            raise ParameterError(f"record_min_s = {self.record_min_s!r} exceeds record_max_s = {self.record_max_s!r}")
        n = self.units
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParameterError(f"units must be a positive integer, got {n!r}")


class RollingPayloadFit:
    """The record since the excitation and the rolling estimate on it (see the module notes).

    Parameters
    ----------
    estimator : PayloadEstimator
    max_record_s : float
        Longest record fitted (s); older samples are dropped.
    min_record_s : float
        No estimate on a shorter record (s).
    refresh_s : float
        A new estimate starts once this much has been appended since the previous one started (s).
    max_chi2 : float
        Largest reduced χ² of an estimate that explains its record.
    """

    def __init__(self, estimator: PayloadEstimator, *, max_record_s: float, min_record_s: float,
                 refresh_s: float, max_chi2: float) -> None:
        for name, v in (("max_record_s", max_record_s), ("min_record_s", min_record_s), ("refresh_s", refresh_s),
                        ("max_chi2", max_chi2)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ParameterError(f"{name} must be a positive number of seconds, got {v!r}")
        if min_record_s > max_record_s:
            raise ParameterError(f"min_record_s = {min_record_s!r} exceeds max_record_s = {max_record_s!r}")
        self.estimator = estimator
        self.max_chi2 = float(max_chi2)
        dt = estimator.dt
        self._n_max = max(2, round(max_record_s / dt))
        self._n_min = max(2, round(min_record_s / dt))
        self._n_refresh = max(1, round(refresh_s / dt))
        self._y = np.zeros((self._n_max, 3))
        self._u = np.zeros(self._n_max)
        self.reset()

    def reset(self) -> None:
        """Empty the record, disarm, forget the estimates."""
        self._n = 0  # samples appended since the reset
        self._origin = 0  # index (in appended samples) of the record's first sample
        self.job: EstimateJob | None = None
        self._job_n = 0  # record length of the running job
        self._job_end = 0  # samples appended when it started
        self.latest: PayloadEstimate | None = None
        self.last: PayloadEstimate | None = None  # the most recent estimate, believed or not
        self.armed = False

    @property
    def record_length(self) -> int:
        """Samples in the record now."""
        return min(self._n - self._origin, self._n_max)

    def append(self, y: np.ndarray, u: float) -> None:
        """One sample: the measurements as received (NaN for a lost frame) and the torque applied over it."""
        i = self._n % self._n_max
        self._y[i] = y
        self._u[i] = u
        self._n += 1

    def restart(self, keep_last: int = 1) -> None:
        """A new origin: the record starts ``keep_last`` samples back (1: at the sample appended last)."""
        self._origin = max(0, self._n - keep_last)
        self.job = None
        self.latest = None
        self.last = None

    def arm(self) -> None:
        """Estimate from now on (until ``disarm``)."""
        self.armed = True

    def disarm(self) -> None:
        """Stop estimating (the running job is dropped; ``latest`` stays)."""
        self.armed = False
        self.job = None

    def _record(self) -> tuple[np.ndarray, np.ndarray]:
        n = self.record_length
        idx = (self._n - n + np.arange(n)) % self._n_max
        return self._y[idx], self._u[idx]

    def work(self, units: int) -> PayloadEstimate | None:
        """Advance the rolling estimate by ``units`` model evaluations (and the cheaper steps between them);
        a newly finished estimate, else None."""
        if not self.armed:
            return None
        if self.job is None:
            n = self.record_length
            if n < self._n_min or (self.latest is not None and self._n < self._job_end + self._n_refresh):
                return None
            y, u = self._record()
            start = self.latest.frequency_hz if self.latest is not None and not self.latest.at_band_edge else None
            self.job = self.estimator.start(y, u, start_hz=start)
            self._job_n, self._job_end = n, self._n
            return None  # the copy of the record was this period's work
        result = None
        target = self.job.evaluations + units
        while result is None and self.job.evaluations < target:
            result = self.job.step(0.0)  # a zero budget: exactly one unit
        if result is None:
            return None
        self.job = None
        self.last = result
        if not result.reduced_chi2 <= self.max_chi2:
            self._origin = self._job_end - self._job_n // 2  # an unmeasured input inside: bisect for it
            self.latest = None
            return result
        self.latest = result
        return result

    def explains(self, estimate: PayloadEstimate) -> bool:
        """The estimate's model explains its record (reduced χ² at most ``max_chi2``)."""
        return bool(estimate.reduced_chi2 <= self.max_chi2)
