"""The payload estimator in the loop: the record since the excitation and a rolling maximum-likelihood fit on it.

The regulator keeps every measurement it received and every torque it applied (after the motor's limit) in a
ring of ``max_record_s``. The record that the estimator fits starts at the latest *origin*: the first sample
the disturbance gate flags (an unmeasured input: the impulse, a release), the start, or a change of the loop
the caller declares (``restart``). Any state at the origin is allowed (the estimator eliminates it), so the
only requirement is that no unmeasured input acts inside the record; when the record outgrows the ring its
oldest samples are dropped, which keeps every estimate's cost bounded.

Estimates are rolling: while the fit is *armed* (``arm``), a job (``PayloadEstimator.start``) runs on the
record so far (``work(units)``: a number of model evaluations, all of it, or, under a real-time budget, a few
in each control period, so that the schedule, and the run, are deterministic); when it finishes, its result is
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

from ..control.design import LQGDesign
from ..errors import ParameterError
from ..params import Apparatus
from .estimator import EstimateJob, PayloadEstimate, PayloadEstimator

__all__ = ["REFITS", "REFRESH_S", "EstimateSettings", "RollingPayloadFit"]

REFITS = 1
"""Refits with the truth's nonlinear pendulum terms per rolling estimate (``PayloadEstimator(picard_iterations=…)``;
docs/tuning.md)."""

REFRESH_S = 0.1
"""A new rolling estimate starts once the record has grown this much since the previous one started (s;
docs/tuning.md)."""


@dataclass(frozen=True)
class EstimateSettings:
    """When the payload estimate runs, and when it is believed.

    Attributes
    ----------
    rel_3sigma : float
        The estimate is believed when 3σ/f̂ (Cramér–Rao) is at most this.
    max_chi2 : float
        Largest reduced χ² of an estimate that explains its record (above it an input the gate missed acts inside).
    record_max_s : float
        Longest record fitted (s); the estimate runs this long after a disturbance, and while a candidate is held.
    record_min_s : float
        Shortest record believed (s); estimates start on half of it, so that the first one believed is
        warm-started.
    estimator : {'known-arm', 'bank'}
        The model of the estimate: the known arm (``PayloadEstimator``) or the likelihood bank over the payload
        and the arm's EI, pad mass and hub inertia (``flexarm.adapt.likelihood_bank.BankEstimator``; not yet
        measured in campaigns).
    """

    rel_3sigma: float = 0.03
    max_chi2: float = 2.0
    record_max_s: float = 3.0
    record_min_s: float = 0.7
    estimator: str = "known-arm"

    def __post_init__(self) -> None:
        if not (isinstance(self.rel_3sigma, int | float) and 0 < self.rel_3sigma < 1):
            raise ParameterError(f"rel_3sigma must be in (0, 1), got {self.rel_3sigma!r}")
        if not (isinstance(self.max_chi2, int | float) and self.max_chi2 > 1):
            raise ParameterError(f"max_chi2 must be a number > 1, got {self.max_chi2!r}")
        for name in ("record_max_s", "record_min_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ParameterError(f"{name} must be a positive number of seconds, got {v!r}")
        if self.estimator not in ("known-arm", "bank"):
            raise ParameterError(f"estimator must be 'known-arm' or 'bank', got {self.estimator!r}")
        if self.record_min_s > self.record_max_s:
            raise ParameterError(f"record_min_s = {self.record_min_s!r} exceeds record_max_s = {self.record_max_s!r}")


class RollingPayloadFit:
    """The estimate room: the record since the excitation and the rolling estimate on it (see the module notes).

    Parameters
    ----------
    apparatus : Apparatus
        The known arm (its model, sensor noise and control period).
    settings : EstimateSettings
    design : LQGDesign, optional
        The controller that runs the loop while the record is taken (kept for reference by the estimator).

    Notes
    -----
    Built from the settings: the estimator runs ``REFITS`` nonlinear refits and Gauss–Newton to 1 % of the
    σ that belief needs (``rtol`` = ``rel_3sigma`` / 300); estimates start on records of half of
    ``record_min_s``, so that the first one believed is warm-started. The estimate is *armed* (it works) for
    ``record_max_s`` after the record's origin and after the last period in which a candidate was held
    (``run``).
    """

    def __init__(self, apparatus: Apparatus, settings: EstimateSettings, *, design: LQGDesign | None = None) -> None:
        if not isinstance(settings, EstimateSettings):
            raise ParameterError(f"settings must be an EstimateSettings, got {settings!r}")
        self.settings = settings
        if settings.estimator == "bank":
            from .likelihood_bank import BankEstimator

            self.estimator = BankEstimator(apparatus)
        else:
            self.estimator = PayloadEstimator(apparatus, design, picard_iterations=REFITS,
                                              rtol=settings.rel_3sigma / 300)
        self.max_chi2 = float(settings.max_chi2)
        dt = self.estimator.dt
        self._n_max = max(2, round(settings.record_max_s / dt))
        self._n_min = max(2, round(settings.record_min_s / 2 / dt))
        self._n_refresh = max(1, round(REFRESH_S / dt))
        self._horizon = settings.record_max_s / dt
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
        self._origin_k = 0  # the control period of the record's origin (arming)
        self._candidate_k: int | None = None  # the last control period with a candidate held

    def new_loop(self, k: int) -> None:
        """The loop changed at control period ``k``: a new record from the next sample, no candidate held."""
        self.restart(k, keep_last=0)
        self._candidate_k = None

    @property
    def believed(self) -> PayloadEstimate | None:
        """The latest estimate if it is believed: ready at ``rel_3sigma`` (``PayloadEstimate.ready``) on a record
        of at least ``record_min_s``, else None."""
        est, st = self.latest, self.settings
        if est is not None and est.ready(st.rel_3sigma) and est.duration_s >= st.record_min_s:
            return est
        return None

    def run(self, k: int, candidate_held: bool, units: int | None) -> None:
        """The estimate's work in control period ``k``: armed for ``record_max_s`` after the record's origin and
        after the last period with ``candidate_held``; then ``units`` model evaluations (None: until the
        running estimate is done)."""
        if candidate_held:
            self._candidate_k = k
        since = k - (self._origin_k if self._candidate_k is None else max(self._origin_k, self._candidate_k))
        armed = since <= self._horizon
        if armed and not self.armed:
            self.arm()
        elif not armed and self.armed:
            self.disarm()
        if self.armed:
            self.work(units)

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

    def restart(self, k: int, keep_last: int = 1) -> None:
        """A new origin at control period ``k``: the record starts ``keep_last`` samples back (1: at the sample
        appended last)."""
        self._origin_k = k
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

    def work(self, units: int | None) -> PayloadEstimate | None:
        """Advance the rolling estimate by ``units`` model evaluations (and the cheaper steps between them; None:
        until the running estimate is done); a newly finished estimate, else None."""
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
        result = self.job.advance(units)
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
