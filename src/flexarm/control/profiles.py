"""Smooth slew profiles: quintic polynomials with given boundary position, rate and acceleration."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["QuinticProfile"]


@dataclass(frozen=True)
class QuinticProfile:
    """p(t) from (p0, v0, a0) at ``t0`` to (p1, 0, 0) at ``t0 + duration``; constant before and after.

    Used for slews of the payload angle about the hub (rad). With v0 = a0 = 0 this is the classic
    minimum-jerk profile p0 + (p1 − p0)(10 τ³ − 15 τ⁴ + 6 τ⁵), whose peak acceleration is
    5.7735 (p1 − p0) / T².
    """

    t0: float
    duration: float
    p0: float
    p1: float
    v0: float = 0.0
    a0: float = 0.0

    def __post_init__(self) -> None:
        if not self.duration > 0 or not np.isfinite(self.duration):
            raise ParameterError(f"duration must be a positive finite number, got {self.duration!r}")
        for name in ("t0", "p0", "p1", "v0", "a0"):
            if not np.isfinite(getattr(self, name)):
                raise ParameterError(f"{name} must be finite, got {getattr(self, name)!r}")

    def _coefficients(self) -> np.ndarray:
        # p(τ T) = c0 + c1 τ + … + c5 τ⁵ with the boundary conditions in scaled time τ = (t − t0)/T.
        T = self.duration
        c0, c1, c2 = self.p0, self.v0 * T, 0.5 * self.a0 * T * T
        d = self.p1 - c0 - c1 - c2
        # Solve for c3, c4, c5 from p(1) = p1, p'(1) = 0, p''(1) = 0.
        m = np.array([[1.0, 1.0, 1.0], [3.0, 4.0, 5.0], [6.0, 12.0, 20.0]])
        rhs = np.array([d, -c1 - 2 * c2, -2 * c2])
        c3, c4, c5 = np.linalg.solve(m, rhs)
        return np.array([c0, c1, c2, c3, c4, c5])

    def evaluate(self, t: float) -> tuple[float, float, float]:
        """(position, rate, acceleration) at time t (s)."""
        T = self.duration
        tau = (t - self.t0) / T
        if tau <= 0.0:
            return self.p0, self.v0, self.a0
        if tau >= 1.0:
            return self.p1, 0.0, 0.0
        c = self._coefficients()
        p = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
        v = (c[1] + tau * (2 * c[2] + tau * (3 * c[3] + tau * (4 * c[4] + tau * 5 * c[5])))) / T
        a = (2 * c[2] + tau * (6 * c[3] + tau * (12 * c[4] + tau * 20 * c[5]))) / (T * T)
        return float(p), float(v), float(a)
