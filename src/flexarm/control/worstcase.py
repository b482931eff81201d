"""The synthesis's worst-case search over the continuous uncertainty set, and the structural limits that say
why no design can pass (``flexarm.control.synthesis``)."""

from __future__ import annotations

import math

import numpy as np
import scipy.optimize

from ..params import Apparatus, Payload
from .design import LQGDesign
from .synthsettings import SynthesisSettings
from .uncertainty import UncertaintySet, perturbed_apparatus

__all__ = ["structural_limits", "worst_case_search"]

_CORNER_KEYS = ("beam_stiffness", "pad_mass", "hub_inertia", "bob_mass")


def _slack_at(design: LQGDesign, apparatus: Apparatus, payload: Payload, point: dict, settings: SynthesisSettings,
              n_modes: int) -> float:
    """The least slack of the plant constraints at one point (1/s; < 0: violated): −σ_req − σ_off,
    −branch_sigma − σ_branch (half weight: the check asks only that the branch be stable)."""
    from .robustness import check_plant

    chk = check_plant(design, perturbed_apparatus(apparatus, point), payload, n_modes=n_modes)
    slack = -settings.sigma_min - chk.least_sigma
    if chk.branch is not None:
        slack = min(slack, -chk.branch.real)
    return float(slack)


def worst_case_search(design: LQGDesign, apparatus: Apparatus, payload: Payload,
                      uncertainty: UncertaintySet | None = None, *, settings: SynthesisSettings | None = None,
                      n_starts: int = 4, n_modes: int = 6, max_iter: int = 30) -> tuple[float, dict]:
    """The plant of the continuous set where ``design`` is closest to failing ``robustness``'s pole checks.

    The slack at a plant is min(−sigma_min − σ_off, −σ_branch) (1/s): the least decay margin of every pole but
    the payload branch, and of the branch's stability. For each latency of the set, the search starts from
    the ``n_starts`` corners (friction at both ends) with the least slack, and minimises the slack over the
    box of (EI, pad, hub, bob relative errors, friction) by L-BFGS-B (finite-difference gradients): the
    corners are not always the worst plants (a loop mode can peak inside the box).

    Returns
    -------
    (slack, point) : float, dict
        The least slack found (1/s; negative: a failing plant) and its point (``UncertaintySet.points``
        format).
    """
    st = SynthesisSettings() if settings is None else settings
    unc = UncertaintySet() if uncertainty is None else uncertainty
    fr = unc.friction_range(apparatus)
    lo = np.array([getattr(unc, k)[0] for k in _CORNER_KEYS] + [fr[0]], dtype=float)
    hi = np.array([getattr(unc, k)[1] for k in _CORNER_KEYS] + [fr[1]], dtype=float)
    span = np.where(hi > lo, hi - lo, 1.0)
    all_points = unc.points(apparatus)
    corners = all_points[: len(all_points) - unc.n_random]
    best = (math.inf, {})
    for lat in range(unc.vision_latency_frames[0], unc.vision_latency_frames[1] + 1):
        cands = [p for p in corners if int(p["vision_latency_frames"]) == lat]
        scored = sorted(((_slack_at(design, apparatus, payload, p, st, n_modes), p) for p in cands),
                        key=lambda t: t[0])
        if scored and scored[0][0] < best[0]:
            best = scored[0]

        def to_point(u, lat=lat):
            v = lo + span * np.clip(u, 0.0, 1.0)
            pt = dict(zip(_CORNER_KEYS, map(float, v[:4]), strict=True))
            pt["hub_friction_n_m_s"] = float(v[4])
            pt["vision_latency_frames"] = lat
            return pt

        def fun(u):
            return _slack_at(design, apparatus, payload, to_point(u), st, n_modes)

        for _, p0 in scored[:n_starts]:
            u0 = np.array([(p0[k] - lo[i]) / span[i] for i, k in enumerate(_CORNER_KEYS)]
                          + [(p0["hub_friction_n_m_s"] - lo[4]) / span[4]])
            res = scipy.optimize.minimize(fun, u0, method="L-BFGS-B", bounds=[(0.0, 1.0)] * 5,
                                          options={"maxiter": max_iter, "eps": 1e-4})
            if res.fun < best[0]:
                best = (float(res.fun), to_point(res.x))
    return best


# --------------------------------------------------------------------------------------------------------------
# Structural limits: say why no design can pass
# --------------------------------------------------------------------------------------------------------------
def structural_limits(apparatus: Apparatus, uncertainty: UncertaintySet | None = None) -> list[str]:
    """The reasons, from the apparatus and its set alone, why no controller at this rate can hold the set.

    Checked: the first flexible beam mode of the stiffest, lightest plant of the set against the Nyquist
    frequency (above 0.8 × Nyquist the zero-order hold and one frame of computation leave no phase to damp
    it with: the sampled loop cannot see the mode as separate from its alias).
    """
    from ..plant.linear import linearize

    unc = UncertaintySet() if uncertainty is None else uncertainty
    out = []
    stiff = {"beam_stiffness": unc.beam_stiffness[1], "pad_mass": unc.pad_mass[0], "hub_inertia": unc.hub_inertia[0],
             "bob_mass": unc.bob_mass[0], "hub_friction_n_m_s": 0.0,
             "vision_latency_frames": unc.vision_latency_frames[0]}
    lin = linearize(perturbed_apparatus(apparatus, stiff), Payload.rigid(), n_modes=2)
    freqs = np.sort(np.abs(np.linalg.eigvals(lin.A).imag)) / (2 * np.pi)
    flex = [f for f in freqs if f > 3.0]
    nyq = 0.5 * apparatus.timing.control_rate_hz
    if flex and flex[0] > 0.8 * nyq:
        need = math.ceil(2 * flex[0] / 0.8)
        out.append(f"the first beam mode reaches {flex[0]:.1f} Hz on the set's stiffest plant (beam EI "
                   f"{100 * unc.beam_stiffness[1]:+.0f} %), above 0.8 × the {nyq:g} Hz Nyquist frequency of "
                   f"timing.control_rate_hz = {apparatus.timing.control_rate_hz:g} Hz: a rate of at least "
                   f"{need:g} Hz would see it")
    return out


def _tuning_points(apparatus: Apparatus, unc: UncertaintySet) -> list[dict]:
    """The set's corners without friction (friction only damps the hub; the check has it)."""
    lo_f = unc.friction_range(apparatus)[0]
    n_corner = len(unc.points(apparatus)) - unc.n_random
    return [p for p in unc.points(apparatus)[:n_corner] if p["hub_friction_n_m_s"] == lo_f]
