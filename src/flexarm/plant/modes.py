"""Clamped–mass beam modes: the assumed-mode basis of the arm (physics.md §3.1, §3.4).

The basis functions psi_i(x) are the exact modes of a uniform Euler–Bernoulli cantilever clamped at the hub
(psi(0) = psi'(0) = 0) that carries at x = L a rigid body of mass M_T, first moment S (about the tip, along
the beam axis) and yaw inertia J_T (about the tip). With Y(x) = A (cosh bx − cos bx) + B (sinh bx − sin bx)
and b⁴ = rho A omega² / EI the tip boundary conditions are (physics.md §3.5 item 2, with S = M c and
J_T = J_P + M c²)

    EI Y''(L)  − omega² (J_T Y'(L) + S Y(L)) = 0        (bending moment = tip body's angular inertia)
    EI Y'''(L) + omega² (M_T Y(L) + S Y'(L)) = 0        (shear force = tip body's translational inertia)

The modes are mass-normalised with respect to the clamped system (beam plus tip body), so that in these
coordinates the clamped mass matrix is the identity and the stiffness is diag(omega_i²).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ..errors import ParameterError

__all__ = ["ModeSet", "TipBody", "clamped_mass_modes", "tip_body_determinant"]


@dataclass(frozen=True)
class TipBody:
    """Rigid body at the beam tip: mass (kg), first moment about the tip (kg·m), yaw inertia about the tip."""

    mass_kg: float
    first_moment_kg_m: float
    inertia_kg_m2: float


def _shape_terms(bx: np.ndarray) -> tuple[np.ndarray, ...]:
    """The two clamped basis functions and their first three x-derivatives divided by b^k."""
    ch, sh, c, s = np.cosh(bx), np.sinh(bx), np.cos(bx), np.sin(bx)
    f = (ch - c, sh - s)  # Y
    d1 = (sh + s, ch - c)  # Y' / b
    d2 = (ch + c, sh + s)  # Y'' / b²
    d3 = (sh - s, ch + c)  # Y''' / b³
    return f, d1, d2, d3


def tip_body_determinant(lam, *, length_m: float, mass_per_length: float, tip: TipBody):
    """Frequency determinant of the clamped beam with a tip body at lam = b L (scaled by cosh² lam · b⁵).

    ``lam`` may be a scalar or an array. Its roots lam_i give omega_i = lam_i² sqrt(EI / (rho A L⁴)).
    """
    lam_arr = np.asarray(lam, dtype=float)
    b = lam_arr / length_m
    f, d1, d2, d3 = _shape_terms(lam_arr)
    k = b**4 / mass_per_length  # omega² / EI
    row1 = [b**2 * d2[j] - k * (tip.inertia_kg_m2 * b * d1[j] + tip.first_moment_kg_m * f[j]) for j in range(2)]
    row2 = [b**3 * d3[j] + k * (tip.mass_kg * f[j] + tip.first_moment_kg_m * b * d1[j]) for j in range(2)]
    det = (row1[0] * row2[1] - row1[1] * row2[0]) / (np.cosh(lam_arr) ** 2 * b**5)
    return float(det) if det.ndim == 0 else det


@dataclass(frozen=True)
class ModeSet:
    """The first ``n`` clamped–mass modes of a beam with a tip body.

    Attributes
    ----------
    lam : ndarray, shape (n,)
        Dimensionless roots b_i L.
    omega : ndarray, shape (n,)
        Clamped natural frequencies, rad/s.
    coef : ndarray, shape (n, 2)
        Coefficients (A_i, B_i) of the mass-normalised shapes.
    length_m, mass_per_length, flexural_rigidity : float
    tip : TipBody
    """

    lam: np.ndarray
    omega: np.ndarray
    coef: np.ndarray
    length_m: float
    mass_per_length: float
    flexural_rigidity: float
    tip: TipBody

    @property
    def n(self) -> int:
        return int(self.lam.size)

    def shapes(self, x: np.ndarray, derivative: int = 0) -> np.ndarray:
        """psi_i^(derivative)(x) for all modes; x in m, shape (k,) -> (n, k)."""
        if derivative not in (0, 1, 2, 3):
            raise ParameterError(f"derivative must be 0, 1, 2 or 3, got {derivative!r}")
        x = np.atleast_1d(np.asarray(x, dtype=float))
        b = self.lam / self.length_m
        out = np.empty((self.n, x.size))
        for i in range(self.n):
            terms = _shape_terms(b[i] * x)[derivative]
            out[i] = b[i] ** derivative * (self.coef[i, 0] * terms[0] + self.coef[i, 1] * terms[1])
        return out

    def tip_values(self) -> tuple[np.ndarray, np.ndarray]:
        """(psi_i(L), psi_i'(L)), each shape (n,)."""
        L = np.array([self.length_m])
        return self.shapes(L, 0)[:, 0], self.shapes(L, 1)[:, 0]


def clamped_mass_modes(*, length_m: float, mass_per_length: float, flexural_rigidity: float, tip: TipBody,
                       n_modes: int) -> ModeSet:
    """Solve for the first ``n_modes`` clamped–mass modes (roots bracketed on a fine grid, then Brent).

    Raises
    ------
    ParameterError
        If ``n_modes`` < 1 or a parameter is not positive.
    """
    if not isinstance(n_modes, int | np.integer) or isinstance(n_modes, bool) or n_modes < 1:
        raise ParameterError(f"n_modes must be a positive integer, got {n_modes!r}")
    for name, v in (("length_m", length_m), ("mass_per_length", mass_per_length),
                    ("flexural_rigidity", flexural_rigidity)):
        if not v > 0:
            raise ParameterError(f"{name} must be > 0, got {v!r}")

    def det(lam: float) -> float:
        return tip_body_determinant(lam, length_m=length_m, mass_per_length=mass_per_length, tip=tip)

    roots: list[float] = []
    # Consecutive roots are spaced by about pi; a step of 0.02 cannot skip one.
    grid = np.arange(0.02, (n_modes + 1) * math.pi + 2.0, 0.02)
    values = det(grid)
    for k in range(grid.size - 1):
        if values[k] == 0.0:
            roots.append(float(grid[k]))
        elif values[k] * values[k + 1] < 0.0:
            roots.append(brentq(det, grid[k], grid[k + 1], xtol=1e-14, rtol=1e-15))
        if len(roots) == n_modes:
            break
    lam = np.array(roots)
    omega = lam**2 * math.sqrt(flexural_rigidity / (mass_per_length * length_m**4))

    # Null vector (A, B) of the 2×2 boundary matrix, then mass normalisation.
    coef = np.empty((n_modes, 2))
    b_all = lam / length_m
    for i, b in enumerate(b_all):
        f, d1, d2, _ = _shape_terms(np.array(lam[i]))
        k = b**4 / mass_per_length
        r = np.array([b**2 * d2[j] - k * (tip.inertia_kg_m2 * b * d1[j] + tip.first_moment_kg_m * f[j])
                      for j in range(2)])
        ab = np.array([r[1], -r[0]])
        coef[i] = ab / np.linalg.norm(ab)
    modes = ModeSet(lam=lam, omega=omega, coef=coef, length_m=length_m, mass_per_length=mass_per_length,
                    flexural_rigidity=flexural_rigidity, tip=tip)
    x, w = gauss_legendre(length_m)
    psi = modes.shapes(x)
    psi_l, dpsi_l = modes.tip_values()
    m_diag = (mass_per_length * (psi**2) @ w + tip.mass_kg * psi_l**2 + 2 * tip.first_moment_kg_m * psi_l * dpsi_l
              + tip.inertia_kg_m2 * dpsi_l**2)
    # Sign convention: psi_i(L) > 0.
    sign = np.where(psi_l < 0, -1.0, 1.0)
    coef = coef * (sign / np.sqrt(m_diag))[:, None]
    return ModeSet(lam=lam, omega=omega, coef=coef, length_m=length_m, mass_per_length=mass_per_length,
                   flexural_rigidity=flexural_rigidity, tip=tip)


@functools.lru_cache(maxsize=8)
def _legendre_unit(n_points: int) -> tuple[np.ndarray, np.ndarray]:
    t, w = np.polynomial.legendre.leggauss(n_points)
    t.flags.writeable = False
    w.flags.writeable = False
    return t, w


def gauss_legendre(length_m: float, n_points: int = 160) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights on [0, length_m] (exact for polynomials of degree < 2 n_points)."""
    t, w = _legendre_unit(n_points)
    return 0.5 * length_m * (t + 1.0), 0.5 * length_m * w
