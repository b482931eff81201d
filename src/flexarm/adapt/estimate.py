"""The payload estimate's result record and the estimate in progress (a job counted in model evaluations)."""

from __future__ import annotations

import math
from collections.abc import Generator
from dataclasses import dataclass

from ..errors import ParameterError

__all__ = ["EstimateJob", "PayloadEstimate"]


@dataclass(frozen=True)
class PayloadEstimate:
    """A maximum-likelihood payload estimate and its Cramér–Rao bound (read-only).

    Attributes
    ----------
    frequency_hz : float
        Estimated floating frequency f̂ (Hz).
    sigma_hz : float
        Cramér–Rao σ of f̂ (Hz) from the Fisher information at f̂ (x_0 and the extras marginalised).
    log_likelihood : float
        ℓ(p̂) of eq. (3).
    chi2 : float
        Σ |W residual|² at the estimate (expected ≈ n_residuals − n_parameters if the model holds).
    n_residuals : int
        Valid scalar measurements used (3 per sample, 1 per sample with a dropped vision frame).
    n_parameters : int
        Nonlinear parameters + nuisance initial state dimension.
    n_samples : int
    duration_s : float
        Length of the record (s).
    band_hz : tuple of float
        Search band (Hz).
    at_band_edge : bool
        The estimate lies on the band's edge (no interior maximum: not an identification).
    converged : bool
        Gauss–Newton met its tolerance within the iteration limit.
    evaluations : int
        Model evaluations spent.
    names : tuple of str
        Parameters estimated: 'frequency_hz' then any of ``EXTRA_PARAMETERS``.
    values, sigmas : tuple of float
        Their estimates and Cramér–Rao σ (the extras as relative errors).
    pendulum_amplitude_rad : float
        Swing amplitude √(φ_0² + (φ̇_0/ω)²) implied by the estimated state at the record's start (rad).
    """

    frequency_hz: float
    sigma_hz: float
    log_likelihood: float
    chi2: float
    n_residuals: int
    n_parameters: int
    n_samples: int
    duration_s: float
    band_hz: tuple[float, float]
    at_band_edge: bool
    converged: bool
    evaluations: int
    names: tuple[str, ...]
    values: tuple[float, ...]
    sigmas: tuple[float, ...]
    pendulum_amplitude_rad: float

    @property
    def relative_sigma(self) -> float:
        """σ / f̂."""
        return self.sigma_hz / self.frequency_hz

    @property
    def reduced_chi2(self) -> float:
        """chi2 per degree of freedom (≈ 1 when the model and the noise levels hold)."""
        dof = self.n_residuals - self.n_parameters
        return self.chi2 / dof if dof > 0 else math.nan

    def ready(self, rel_3sigma: float = 0.03) -> bool:
        """True when the estimate is an interior, converged maximum with 3σ/f̂ <= ``rel_3sigma``."""
        return bool(self.converged and not self.at_band_edge and math.isfinite(self.sigma_hz)
                    and 3.0 * self.relative_sigma <= rel_3sigma)

    def to_dict(self) -> dict:
        return {"frequency_hz": self.frequency_hz, "sigma_hz": self.sigma_hz,
                "log_likelihood": self.log_likelihood, "chi2": self.chi2, "n_residuals": self.n_residuals,
                "n_parameters": self.n_parameters, "n_samples": self.n_samples, "duration_s": self.duration_s,
                "band_hz": list(self.band_hz), "at_band_edge": self.at_band_edge, "converged": self.converged,
                "evaluations": self.evaluations, "names": list(self.names), "values": list(self.values),
                "sigmas": list(self.sigmas), "pendulum_amplitude_rad": self.pendulum_amplitude_rad}


class EstimateJob:
    """A payload estimate in progress: ``advance(n)`` until it returns the result (``done`` is then True).

    Made by ``PayloadEstimator.start``. The work is counted in model evaluations (the unit of
    ``advance``), not in time, so that a loop that spreads an estimate over its control periods stays
    deterministic (``flexarm.adapt.realtime``).
    """

    def __init__(self, work: Generator[int, None, PayloadEstimate]) -> None:
        self._work = work
        self.result: PayloadEstimate | None = None
        self.evaluations = 0

    @property
    def done(self) -> bool:
        return self.result is not None

    def advance(self, evaluations: int | None = 1) -> PayloadEstimate | None:
        """Advance by ``evaluations`` model evaluations (and the cheaper steps between them; None: to the end);
        the result once finished, else None."""
        if self.result is not None:
            return self.result
        if evaluations is not None and (isinstance(evaluations, bool) or not isinstance(evaluations, int)
                                        or evaluations < 1):
            raise ParameterError(f"evaluations must be a positive integer or None, got {evaluations!r}")
        target = math.inf if evaluations is None else self.evaluations + evaluations
        while self.evaluations < target:
            try:
                self.evaluations += next(self._work)
            except StopIteration as stop:
                self.result = stop.value
                return self.result
        return None

    def run(self) -> PayloadEstimate:
        """Finish the job at once."""
        result = self.advance(None)
        if result is None:  # pragma: no cover - advance(None) runs the generator to its end
            raise RuntimeError("the estimate did not finish")
        return result
