"""Clamped–mass beam modes against the closed-form tip-mass frequency equation (physics.md §3.5 item 1)."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from flexarm.plant.modes import TipBody, clamped_mass_modes, gauss_legendre


def tip_mass_roots(mu: float, n: int) -> np.ndarray:
    """Roots of 1 + cos l cosh l + mu l (cos l sinh l − sin l cosh l) = 0 (S5), found independently."""

    def f(lam):
        return (1 + math.cos(lam) * math.cosh(lam)
                + mu * lam * (math.cos(lam) * math.sinh(lam) - math.sin(lam) * math.cosh(lam))) / math.cosh(lam)

    grid = np.linspace(0.05, n * math.pi + 1.5, 4000)
    vals = [f(x) for x in grid]
    roots = [brentq(f, a, b, xtol=1e-13) for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:],
                                                                    strict=True) if fa * fb < 0]
    return np.array(roots[:n])


# Table of physics.md §3.5 item 1 (DERIVED), four decimals.
TABLE = {0.0: (1.8751, 4.6941, 7.8548), 0.1: (1.7227, 4.3995, 7.4511), 0.5: (1.4200, 4.1111, 7.1903),
         1.0: (1.2479, 4.0311, 7.1341), 2.0: (1.0762, 3.9826, 7.1027), 5.0: (0.8700, 3.9500, 7.0825)}


@pytest.mark.parametrize("mu", sorted(TABLE))
def test_tip_mass_roots(mu):
    modes = clamped_mass_modes(length_m=1.0, mass_per_length=1.0, flexural_rigidity=1.0,
                               tip=TipBody(mu, 0.0, 0.0), n_modes=3)
    np.testing.assert_allclose(modes.lam, tip_mass_roots(mu, 3), rtol=1e-9)
    np.testing.assert_allclose(modes.lam, TABLE[mu], atol=5e-5)


def test_modes_are_mass_orthonormal_and_diagonalise_stiffness():
    # Exact eigenfunctions of the clamped problem: Mᵀ-orthonormal, and ∫EI psi_i'' psi_j'' = diag(omega²).
    rho_a, ei, L = 1.9237, 375.1, 1.0
    tip = TipBody(2.2, 0.03, 0.02)
    modes = clamped_mass_modes(length_m=L, mass_per_length=rho_a, flexural_rigidity=ei, tip=tip, n_modes=5)
    x, w = gauss_legendre(L)
    psi, d2 = modes.shapes(x), modes.shapes(x, 2)
    pl, dl = modes.tip_values()
    mass = rho_a * (psi * w) @ psi.T + tip.mass_kg * np.outer(pl, pl) + tip.first_moment_kg_m * (
        np.outer(pl, dl) + np.outer(dl, pl)) + tip.inertia_kg_m2 * np.outer(dl, dl)
    stiff = ei * (d2 * w) @ d2.T
    np.testing.assert_allclose(mass, np.eye(5), atol=1e-9)
    np.testing.assert_allclose(stiff, np.diag(modes.omega**2), rtol=1e-8, atol=1e-6 * modes.omega[0] ** 2)
    # Clamped boundary conditions at the hub.
    assert np.allclose(modes.shapes(np.array([0.0]))[:, 0], 0.0, atol=1e-12)
    assert np.allclose(modes.shapes(np.array([0.0]), 1)[:, 0], 0.0, atol=1e-12)
