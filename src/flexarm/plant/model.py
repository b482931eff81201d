"""Assembly of the arm–payload equations of motion (physics.md §3.1–§3.3).

Generalised coordinates q = [theta, eta_1 … eta_n, phi]: hub angle (inertial), clamped–mass modal
coordinates of the beam (hub frame), pendulum angle from the vertical (positive toward the pad's
+tangential axis). Elastic deflections are small; the hub angle and the pendulum angle are not.

Kinetic energy. With the transverse inertial velocities, linear in q̇ with constant coefficients,

    u(x) = (r_h + x) θ̇ + Σ psi_i(x) η̇_i        (beam point)
    V_P  = pᵀ q̇,  p = [R_c, psi_iL + c psi'_iL, 0]   (pad CG, tangential)
    Ω    = gᵀ q̇,  g = [1,   psi'_iL,            0]   (pad yaw rate)
    V_v  = hᵀ q̇,  h = [R_a, psi_iL + a psi'_iL, 0]   (pendulum pivot, tangential)

the Lagrangian of physics.md §3.2 becomes

    T = ½ J_h θ̇² + ½ ∫ rho A u² dx + ½ M_p V_P² + ½ I_p Ω² + ½ m V_v² + m l_c φ̇ cos φ V_v
        + ½ J_o (φ̇² + Ω² sin² φ)
      = ½ q̇ᵀ M(φ) q̇,   M(φ) = M_c + J_o sin²φ g gᵀ + m l_c cos φ (h e_φᵀ + e_φ hᵀ)

with M_c constant. The centrifugal softening terms ½ θ̇² ∫ rho A w² (and their pad and pivot counterparts)
are dropped together with the matching geometric stiffening (physics.md §3.2 stiffening note: < 0.2 % in
frequency at 1 rad/s); the pivot's radial velocity, which is zero for a rigid arm and second order in the
deflection otherwise, is dropped with them. The model is then exact for a rigid arm at any hub and
pendulum angle, it is invariant under rotation about the hub axis (theta is cyclic), and it conserves
its energy and its angular momentum about the hub axis H_z = ∂T/∂θ̇.

Potential: V = ½ ηᵀ K_η η + m g l_c (1 − cos φ). Dissipation: C = blkdiag(b_h, beta K_η, c_phi),
c_phi = 2 J_eff / tau with J_eff the pendulum's inertia as the recoiling arm leaves it (``pivot_damper``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..params import GRAVITY, Apparatus, Payload
from .modes import ModeSet, TipBody, clamped_mass_modes, gauss_legendre

__all__ = ["PlantModel", "assemble", "pivot_damper"]


@dataclass(frozen=True, eq=False)
class PlantModel:
    """All constant matrices and vectors of the arm–payload equations, for ``n_modes`` beam modes.

    The arrays always include the pendulum coordinate (last). For a rigid payload its row and column
    are unused (the pendulum is locked at 0 with the bob at the pivot).

    Attributes
    ----------
    n_modes : int
    mass_const : ndarray, shape (n_q, n_q)
        M_c, the constant part of the mass matrix, n_q = n_modes + 2.
    stiffness : ndarray, shape (n_q, n_q)
        Elastic stiffness blkdiag(0, K_eta, 0) (the pendulum's gravity stiffness is nonlinear; see
        ``gravity_moment``).
    damping : ndarray, shape (n_q, n_q)
        blkdiag(b_h, beta K_eta, c_phi), c_phi from ``pivot_damper``.
    g_yaw, h_pivot, p_pad : ndarray, shape (n_q,)
        Velocity coefficient vectors of the pad yaw rate, the pivot and the pad CG (tangential).
    ml_c, j_o, gravity_moment : float
        m l_c (kg·m), J_o (kg·m²) and m g l_c (N·m) of the pendulum.
    pad_radius_m : float
        R_c, distance from the hub axis to the pad CG (along the undeformed beam), m.
    torque_limit : float
    modes : ModeSet
    apparatus : Apparatus
    payload : Payload
    length_m : float
        Pendulum length (0 for a rigid payload).
    """

    n_modes: int
    mass_const: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    g_yaw: np.ndarray
    h_pivot: np.ndarray
    p_pad: np.ndarray
    ml_c: float
    j_o: float
    gravity_moment: float
    pad_radius_m: float
    torque_limit: float
    modes: ModeSet
    apparatus: Apparatus
    payload: Payload
    length_m: float

    @property
    def n_q(self) -> int:
        return self.n_modes + 2

    def mass_matrix(self, phi: float) -> np.ndarray:
        """M(phi), shape (n_q, n_q)."""
        e = np.zeros(self.n_q)
        e[-1] = 1.0
        s, c = np.sin(phi), np.cos(phi)
        return (self.mass_const + self.j_o * s * s * np.outer(self.g_yaw, self.g_yaw)
                + self.ml_c * c * (np.outer(self.h_pivot, e) + np.outer(e, self.h_pivot)))

    def locked_mass_matrix(self, phi_lock: float) -> np.ndarray:
        """Mass matrix of the locked system (pendulum row and column removed), shape (n_q−1, n_q−1)."""
        s = np.sin(phi_lock)
        g = self.g_yaw[:-1]
        return self.mass_const[:-1, :-1] + self.j_o * s * s * np.outer(g, g)


def pivot_damper(time_constant_s: float, *, j_o: float, ml_c: float, pivot_radius_m: float,
                 rigid_inertia_kg_m2: float) -> float:
    """The pivot damper c_phi (N·m·s/rad) that gives the assembled payload the decay time constant tau.

    ``Pendulum.time_constant_s`` is what a user measures (the paper's Figure 2): the free decay of the
    pendulum on the arm, motor off and hub free, whose envelope is e^(−t/tau). There the arm recoils. For a
    rigid arm (the beam's first pinned-hub mode, 17.4 Hz in R1, lies far above the 1.2–2.5 Hz pendulum) the
    linearised equations about rest (physics.md §3.3, with b_h = 0 and no torque) are

        J_θθ θ̈ + m l_c R_a φ̈ = 0                                    (angular momentum about the hub)
        m l_c R_a θ̈ + J_o φ̈ + c_phi φ̇ + m g l_c φ = 0               (pendulum, physics.md §3.2)

    and eliminating θ̈ leaves one oscillator with the recoil-reduced inertia

        J_eff φ̈ + c_phi φ̇ + m g l_c φ = 0,   J_eff = J_o − (m l_c R_a)² / J_θθ,

    whose envelope decays at c_phi / (2 J_eff). Hence

        c_phi = 2 J_eff / tau.                                                               (1)

    For a point bob (J_o = m ℓ², l_c = ℓ) J_eff = J_o M / (M + m), M = (J_θθ − m R_a²) / R_a² the arm's
    effective mass at the pivot: the recoil ratio of the floating pendulum (physics.md §2 item 3) with the
    whole arm in place of the detached pad. R1: M = 2.706 kg, M / (M + m) = 0.931, so a damper sized for a
    fixed pivot (c_phi = 2 J_o / tau) decays in 27.9 s, not 30 s, at every length. On a pivot that does not
    recoil (J_θθ → ∞) (1) reduces to 2 J_o / tau. (1) neglects the beam's compliance and hub friction
    (their size in R1: docs/pendulum-damping.md).

    Parameters
    ----------
    time_constant_s : float
        tau, the envelope time constant of the assembled payload's free decay, s.
    j_o : float
        J_o, the pendulum's inertia about its pivot, kg·m².
    ml_c : float
        m l_c, its first moment about the pivot, kg·m.
    pivot_radius_m : float
        R_a, distance from the hub axis to the pivot along the undeformed beam, m.
    rigid_inertia_kg_m2 : float
        J_θθ, the rigid-body inertia about the hub axis of the arm with the bob lumped at the pivot
        (hub, beam, pad and m R_a²: the (θ, θ) entry of the constant mass matrix M_c), kg·m².

    Returns
    -------
    float
        c_phi, N·m·s/rad.
    """
    j_eff = j_o - (ml_c * pivot_radius_m) ** 2 / rigid_inertia_kg_m2  # J_eff = J_o − (m l_c R_a)² / J_θθ
    return 2.0 * j_eff / time_constant_s  # (1)


@functools.lru_cache(maxsize=512)
def _beam_terms(length_m: float, rho_a: float, ei: float, tip: TipBody, n_modes: int, r_h: float):
    """What the beam contributes, independent of the pendulum's length (memoised: a sweep over payload
    frequencies, or the plants of an uncertainty set, reuses it): (modes, ∫ rho A b bᵀ dx of shape
    (n_q, n_q), K_eta, psi(L), psi'(L)); the arrays are read-only."""
    modes = clamped_mass_modes(length_m=length_m, mass_per_length=rho_a, flexural_rigidity=ei, tip=tip,
                               n_modes=n_modes)
    x, w = gauss_legendre(length_m)
    psi = modes.shapes(x)  # (n, k)
    d2psi = modes.shapes(x, 2)
    psi_l, dpsi_l = modes.tip_values()
    # Beam velocity coefficients b(x) = [(r_h + x), psi_i(x), 0]  ->  ∫ rho A b bᵀ dx
    bvec = np.zeros((n_modes + 2, x.size))
    bvec[0] = r_h + x
    bvec[1:-1] = psi
    mass = rho_a * (bvec * w) @ bvec.T
    k_eta = ei * (d2psi * w) @ d2psi.T
    k_eta = 0.5 * (k_eta + k_eta.T)
    for arr in (mass, k_eta, psi_l, dpsi_l):
        arr.setflags(write=False)
    return modes, mass, k_eta, psi_l, dpsi_l


def assemble(apparatus: Apparatus, payload: Payload, n_modes: int = 4) -> PlantModel:
    """Assemble the equations of motion of ``apparatus`` carrying ``payload`` with ``n_modes`` beam modes.

    Raises
    ------
    ParameterError
        Wrong argument types, ``n_modes`` < 1, or a pendulum that the geometry does not allow.
    """
    if not isinstance(apparatus, Apparatus):
        raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
    if not isinstance(payload, Payload):
        raise ParameterError(f"payload must be a Payload, got {type(payload).__name__}")
    if isinstance(n_modes, bool) or not isinstance(n_modes, int | np.integer) or n_modes < 1:
        raise ParameterError(f"n_modes must be a positive integer, got {n_modes!r}")
    n_modes = int(n_modes)
    beam, hub, pad, pend = apparatus.beam, apparatus.hub, apparatus.pad, apparatus.pendulum
    L, rho_a, ei = beam.length_m, beam.mass_per_length, beam.flexural_rigidity
    c, a = pad.cg_offset_m, pad.pivot_offset_m
    m = pend.bob_mass_kg
    length = payload.length(apparatus)
    l_c, j_o = length, m * length**2  # point bob on a light rod
    # Clamped-mass basis: the bob lumped at the pivot (physics.md §3.1).
    tip = TipBody(mass_kg=pad.mass_kg + m, first_moment_kg_m=pad.mass_kg * c + m * a,
                  inertia_kg_m2=pad.yaw_inertia_kg_m2 + pad.mass_kg * c**2 + m * a**2)
    r_h = hub.radius_m
    modes, beam_mass, k_eta, psi_l, dpsi_l = _beam_terms(L, rho_a, ei, tip, n_modes, r_h)
    n_q = n_modes + 2
    r_c, r_a = r_h + L + c, r_h + L + a
    mass = beam_mass.copy()
    mass[0, 0] += hub.inertia_kg_m2
    p_pad = np.concatenate([[r_c], psi_l + c * dpsi_l, [0.0]])
    g_yaw = np.concatenate([[1.0], dpsi_l, [0.0]])
    h_piv = np.concatenate([[r_a], psi_l + a * dpsi_l, [0.0]])
    mass += pad.mass_kg * np.outer(p_pad, p_pad) + pad.yaw_inertia_kg_m2 * np.outer(g_yaw, g_yaw)
    mass += m * np.outer(h_piv, h_piv)
    mass[-1, -1] = j_o

    stiffness = np.zeros((n_q, n_q))
    stiffness[1:-1, 1:-1] = k_eta
    damping = np.zeros((n_q, n_q))
    damping[0, 0] = hub.friction_n_m_s
    damping[1:-1, 1:-1] = beam.damping_beta_s * k_eta
    damping[-1, -1] = pivot_damper(pend.time_constant_s, j_o=j_o, ml_c=m * l_c, pivot_radius_m=r_a,
                                   rigid_inertia_kg_m2=mass[0, 0])
    return PlantModel(
        n_modes=n_modes, mass_const=0.5 * (mass + mass.T), stiffness=stiffness, damping=damping,
        g_yaw=g_yaw, h_pivot=h_piv, p_pad=p_pad, ml_c=m * l_c, j_o=j_o, gravity_moment=m * GRAVITY * l_c,
        pad_radius_m=r_c, torque_limit=hub.torque_limit_n_m, modes=modes, apparatus=apparatus,
        payload=payload, length_m=length,
    )
