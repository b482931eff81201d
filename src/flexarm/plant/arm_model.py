"""The known arm with a free pendulum as a fast discrete model of the floating frequency (and, optionally, of
relative errors of beam stiffness, pad mass and hub inertia): the model of the payload estimate
(``flexarm.adapt.estimator``, eq. (1) there), with the truth model's nonlinear pendulum terms as generalised
forces (``ArmModel.remainder``).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from ..errors import DataError, ParameterError
from ..params import GRAVITY, Apparatus, Payload
from .model import assemble, pivot_damper

__all__ = ["ArmModel", "check_record", "sensor_noise"]


class ArmModel:
    """The discrete model (1) of the known arm with a free pendulum, as a fast function of p.

    The clamped–mass beam basis of ``flexarm.plant.assemble`` does not depend on the pendulum length (the
    bob is lumped at the pivot), so the second-order matrices are affine in m ℓ, m ℓ² and m g ℓ; EI,
    pad mass and hub inertia errors enter them linearly in this fixed basis (Rayleigh–Ritz).

    Parameters
    ----------
    apparatus : Apparatus
    n_modes : int, default 4
        Beam modes of the basis (the truth model's default).
    """

    def __init__(self, apparatus: Apparatus, *, n_modes: int = 4) -> None:
        if not isinstance(apparatus, Apparatus):
            raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
        ell = 0.5 * (apparatus.pendulum.min_length_m + apparatus.pendulum.pivot_height_m)
        base = assemble(apparatus, Payload.pendulum(length_m=ell), n_modes)
        nq = base.n_q
        self.apparatus = apparatus
        self.n_q = nq
        self.dt = apparatus.timing.dt
        self.latency = apparatus.sensors.vision_latency_frames
        self.n_states = 2 * nq + 2 * self.latency
        m = apparatus.pendulum.bob_mass_kg
        self._m = m
        self._tau = apparatus.pendulum.time_constant_s
        self._pad_mass = apparatus.pad.mass_kg
        self._hub_inertia = apparatus.hub.inertia_kg_m2
        self._pivot = apparatus.pad.pivot_offset_m
        self._pad_yaw_inertia = apparatus.pad.yaw_inertia_kg_m2
        mass = base.mass_const.copy()
        mass[-1, -1] = 0.0
        self._mass0 = mass
        self._pad_part = np.outer(base.p_pad, base.p_pad)
        e = np.zeros(nq)
        e[-1] = 1.0
        self._coupling = np.outer(base.h_pivot, e) + np.outer(e, base.h_pivot)  # × m ℓ
        self._k_beam = base.stiffness.copy()
        self._c_beam = base.damping.copy()
        self._c_beam[-1, -1] = 0.0
        self._c_beam[0, 0] = 0.0
        self._friction = apparatus.hub.friction_n_m_s
        self._forces = np.zeros((nq, 2))
        self._forces[0, 0] = 1.0
        self._forces[:, 1] = base.p_pad
        self._out = np.zeros((3, nq))
        self._out[0, 0] = 1.0
        self._out[1] = base.p_pad
        self._out[2] = base.g_yaw
        self._out[:, -1] = 0.0
        self._g = base.g_yaw.copy()
        self._h = base.h_pivot.copy()

    def length(self, frequency_hz: float, pad_mass_scale: float = 1.0) -> float:
        """Point-bob length (m) floating at ``frequency_hz`` (physics.md §2 item 3), no geometry check."""
        mp = self._pad_mass * pad_mass_scale
        d = self._pivot
        m_eff = 1.0 / (1.0 / mp + d * d / self._pad_yaw_inertia)
        return GRAVITY / (2.0 * math.pi * frequency_hz) ** 2 * (1.0 + self._m / m_eff)

    def second_order(self, frequency_hz: float, extras: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> dict:
        """The matrices of M q̈ + C q̇ + K q = F at p (physics.md §3.2–§3.3, the truth model's form).

        Returns a dict: ``mass`` M(0) (n_q, n_q), ``mass_const`` M_c, ``stiffness`` (with m g l_c at phi),
        ``stiffness_beam`` (without), ``damping``, ``forces`` (n_q, 2) [torque, pad force], ``g``, ``h``
        (yaw-rate and pivot velocity vectors), ``ml_c``, ``j_o``, ``mgl``.
        """
        d_ei, d_mp, d_jh = extras
        ell = self.length(frequency_hz, 1.0 + d_mp)
        m = self._m
        mass_c = self._mass0 + d_mp * self._pad_mass * self._pad_part
        mass_c[0, 0] += d_jh * self._hub_inertia
        mass_c[-1, -1] = m * ell * ell
        beam = (1.0 + d_ei) * self._k_beam
        stiff = beam.copy()
        stiff[-1, -1] = m * GRAVITY * ell
        damp = (1.0 + d_ei) * self._c_beam
        damp[0, 0] = self._friction
        damp[-1, -1] = pivot_damper(self._tau, j_o=m * ell * ell, ml_c=m * ell, pivot_radius_m=self._h[0],
                                    rigid_inertia_kg_m2=mass_c[0, 0])
        return {"mass": mass_c + m * ell * self._coupling, "mass_const": mass_c, "stiffness": stiff,
                "stiffness_beam": beam, "damping": damp, "forces": self._forces, "g": self._g, "h": self._h,
                "ml_c": m * ell, "j_o": m * ell * ell, "mgl": m * GRAVITY * ell}

    def continuous(self, frequency_hz: float, extras: tuple[float, float, float] = (0.0, 0.0, 0.0)):
        """(A_c, B_c, C_q): dx/dt = A_c x + B_c [torque, pad force, generalised forces], outputs C_q q.

        ``extras`` are the relative errors (EI, pad mass, hub inertia); the state is [q, q̇],
        q = [theta, eta_1..eta_n, phi]; B_c has 2 + n_q columns (the last n_q: a force on each q).
        """
        so = self.second_order(frequency_hz, extras)
        nq = self.n_q
        rhs = np.hstack([so["stiffness"], so["damping"], so["forces"], np.eye(nq)])
        minv_k, minv_c, minv_f = np.split(np.linalg.solve(so["mass"], rhs), [nq, 2 * nq], axis=1)
        a = np.zeros((2 * nq, 2 * nq))
        a[:nq, nq:] = np.eye(nq)
        a[nq:, :nq] = -minv_k
        a[nq:, nq:] = -minv_c
        b = np.zeros((2 * nq, 2 + nq))
        b[nq:] = minv_f
        return a, b, self._out

    def discrete(self, frequency_hz: float, extras: tuple[float, float, float] = (0.0, 0.0, 0.0)):
        """The discrete model (1) at p: ZOH torque, first-order-hold generalised forces, vision delay chain.

        Returns
        -------
        A : ndarray, shape (n, n)
        B : ndarray, shape (n,)
            Torque input (N·m), held over the period.
        C : ndarray, shape (3, n)
            [hub angle (rad), payload tangential position (m, delayed), payload yaw (rad, delayed)].
        G0, G1 : ndarray, shape (n, n_q)
            A generalised force r(t) on q, linear between samples: x_{k+1} = A x_k + B u_k + G0 r_k + G1 r_{k+1}.
        """
        a_c, b_c, out = self.continuous(frequency_hz, extras)
        nq = self.n_q
        n0 = 2 * nq
        # Van Loan: expm([[A, B_u, B_r, 0], [0, 0, 0, 0], [0, 0, 0, I/dt], [0, 0, 0, 0]] dt)
        size = n0 + 1 + 2 * nq
        aug = np.zeros((size, size))
        aug[:n0, :n0] = a_c
        aug[:n0, n0] = b_c[:, 0]
        aug[:n0, n0 + 1: n0 + 1 + nq] = b_c[:, 2:]
        aug[n0 + 1: n0 + 1 + nq, n0 + 1 + nq:] = np.eye(nq) / self.dt
        e = scipy.linalg.expm(aug * self.dt)
        n = self.n_states
        a = np.zeros((n, n))
        a[:n0, :n0] = e[:n0, :n0]
        b = np.zeros(n)
        b[:n0] = e[:n0, n0]
        f1 = e[:n0, n0 + 1: n0 + 1 + nq]          # ∫ e^{A(dt−s)} B_r ds
        f2 = e[:n0, n0 + 1 + nq:]                  # ∫ e^{A(dt−s)} B_r s/dt ds
        g0 = np.zeros((n, nq))
        g1 = np.zeros((n, nq))
        g0[:n0] = f1 - f2
        g1[:n0] = f2
        c = np.zeros((3, n))
        c[0, :nq] = out[0]
        lat = self.latency
        if lat == 0:
            c[1:, :nq] = out[1:]
        else:
            a[n0: n0 + 2, :nq] = out[1:]  # the first stage takes the current vision outputs
            for s in range(1, lat):
                i = n0 + 2 * s
                a[i: i + 2, i - 2: i] = np.eye(2)
            c[1:, n - 2:] = np.eye(2)
        return a, b, c, g0, g1

    def remainder(self, frequency_hz: float, extras: tuple[float, float, float], states: np.ndarray,
                  u: np.ndarray) -> np.ndarray:
        """The truth model's nonlinear terms as generalised forces along a state trajectory.

        With them the linear model is exact: M(0) q̈ + C q̇ + K q = F + r, where (physics.md §3.2, the
        truth model's equations)

            r = f_gyro − m g l_c (sin φ − φ) e_φ − (M(φ) − M(0)) q̈,    q̈ from M(φ) q̈ = F − K_b q − C q̇
                + f_gyro − m g l_c sin φ e_φ.

        Parameters
        ----------
        states : ndarray, shape (n, ≥ 2 n_q)
            [q, q̇] per sample (extra columns, e.g. the delay chain, are ignored).
        u : ndarray, shape (n,)
            Torque at each sample (N·m).

        Returns
        -------
        ndarray, shape (n, n_q)
        """
        so = self.second_order(frequency_hz, extras)
        nq = self.n_q
        q, qd = states[:, :nq], states[:, nq: 2 * nq]
        phi, phid = q[:, -1], qd[:, -1]
        sp, cp = np.sin(phi), np.cos(phi)
        g, h = so["g"], so["h"]
        ml_c, j_o, mgl = so["ml_c"], so["j_o"], so["mgl"]
        omega = qd @ g                                                  # Ω = gᵀ q̇
        gyro = (-2.0 * j_o * sp * cp * phid * omega)[:, None] * g + (ml_c * sp * phid**2)[:, None] * h
        gyro[:, -1] = j_o * sp * cp * omega**2
        force = np.zeros((q.shape[0], nq))
        force[:, 0] = u
        force += gyro - q @ so["stiffness_beam"].T - qd @ so["damping"].T
        force[:, -1] -= mgl * sp
        e = np.zeros(nq)
        e[-1] = 1.0
        coupling = np.outer(h, e) + np.outer(e, h)
        mk = (so["mass_const"][None] + (j_o * sp**2)[:, None, None] * np.outer(g, g)[None]
              + (ml_c * cp)[:, None, None] * coupling[None])
        qdd = np.linalg.solve(mk, force[:, :, None])[:, :, 0]          # M(φ) q̈ = F − K q − C q̇ + f_gyro − …
        r = gyro.copy()
        r[:, -1] -= mgl * (sp - phi)
        r -= (j_o * sp**2)[:, None] * (qdd @ g)[:, None] * g[None, :]
        r -= (ml_c * (cp - 1.0))[:, None] * (qdd @ coupling.T)
        return r


def sensor_noise(apparatus: Apparatus, noise=None) -> tuple[float, float, float]:
    """The standard deviations of the model's outputs [hub angle, payload position, yaw]: ``noise`` if given
    (checked), else the apparatus's (the encoder's quantum/√12 and the vision noise)."""
    s = apparatus.sensors
    default = (2.0 * math.pi / s.encoder_counts_per_rev / math.sqrt(12.0), s.vision_position_noise_m,
               s.vision_yaw_noise_rad)
    sig = np.asarray(default if noise is None else noise, dtype=float)
    if sig.shape != (3,) or not np.all(np.isfinite(sig)) or not np.all(sig > 0):
        raise ParameterError(f"noise must be three positive standard deviations, got {noise!r}")
    return tuple(float(v) for v in sig)


def check_record(y, u) -> tuple[np.ndarray, np.ndarray]:
    """(y, u) as float arrays of the model's shapes, y (n, 3) [hub angle, payload position, yaw] and u (n,), or a
    ``DataError`` naming what is wrong."""
    y = np.asarray(y, dtype=float)
    u = np.asarray(u, dtype=float)
    if y.ndim != 2 or y.shape[1] != 3:
        raise DataError(f"y must have shape (n, 3) [hub angle, payload position, yaw], got {y.shape}")
    if u.shape != (y.shape[0],):
        raise DataError(f"u must have shape ({y.shape[0]},) like y's rows, got {u.shape}")
    return y, u
