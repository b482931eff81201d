"""Plausible arms for the synthesis's family benchmark: seeded draws of beam, pad, hub and bob, each beam's
thickness set to reach a drawn first pinned mode."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.optimize

from ..errors import ParameterError
from ..params import Apparatus, Payload

__all__ = ["PLAUSIBLE_RANGES", "first_pinned_mode_hz", "plausible_arms"]


def first_pinned_mode_hz(apparatus: Apparatus) -> float:
    """The first flexible mode (Hz) of the arm pinned at the hub (free to rotate about its axis, no control),
    with the payload rigid: the lowest non-zero root of det(K − ω² M) of the linear model (R1: 17.4 Hz)."""
    from ..plant.linear import linearize

    lin = linearize(apparatus, Payload.rigid(), n_modes=2)
    nq = lin.n_states // 2
    mass = lin.model.locked_mass_matrix(0.0)
    stiff = -mass @ lin.A[nq:, :nq]
    lam = scipy.linalg.eigh(0.5 * (stiff + stiff.T), 0.5 * (mass + mass.T), eigvals_only=True)
    return float(np.sqrt(np.sort(lam)[1]) / (2 * np.pi))


PLAUSIBLE_RANGES = {"beam_length_m": (0.6, 1.2), "first_pinned_mode_hz": (12.0, 35.0), "pad_mass_kg": (1.0, 4.0),
                    "hub_inertia_kg_m2": (0.03, 0.15), "bob_mass_kg": (0.1, 0.5)}
"""The ranges ``plausible_arms`` draws from (uniform; an aluminium beam of R1's depth, its thickness set to reach
the drawn first pinned mode)."""


def plausible_arms(n: int = 12, *, seed: int = 0) -> list[tuple[Apparatus, dict]]:
    """``n`` plausible apparatus drawn over ``PLAUSIBLE_RANGES`` (seeded): [(apparatus, what was drawn)].

    Each draw sets the beam length, the pad and bob masses and the hub inertia, then the beam's thickness
    (aluminium, 75 mm deep, as R1) by root-finding so that ``first_pinned_mode_hz`` is the drawn frequency. The
    other parameters are R1's.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ParameterError(f"n must be a positive integer, got {n!r}")
    rng = np.random.default_rng(seed)
    out = []
    base = Apparatus.reference()
    for _ in range(n):
        drawn = {k: float(rng.uniform(*r)) for k, r in PLAUSIBLE_RANGES.items()}
        arm = base.replace(beam={"length_m": drawn["beam_length_m"]}, pad={"mass_kg": drawn["pad_mass_kg"]},
                           hub={"inertia_kg_m2": drawn["hub_inertia_kg_m2"]},
                           pendulum={"bob_mass_kg": drawn["bob_mass_kg"]})

        def miss(log_t, arm=arm, target=drawn["first_pinned_mode_hz"]):
            return first_pinned_mode_hz(arm.replace(beam={"thickness_m": math.exp(log_t)})) - target

        log_t = scipy.optimize.brentq(miss, math.log(1e-3), math.log(0.08), xtol=1e-6)
        arm = arm.replace(beam={"thickness_m": math.exp(log_t)})
        drawn["beam_thickness_m"] = math.exp(log_t)
        out.append((arm, drawn))
    return out
