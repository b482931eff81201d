"""The synthesis's exact penalty F(θ) = f(θ) + μ max(0, max_j g_j(θ)) over a set of plants, with its analytic
gradients: pole decay, controller and saturation radii, the disk margin and the noise torque
(``flexarm.control.synthesis``)."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from ..params import Apparatus, Payload
from ..poles import s_from_z
from .gainfamily import PENDULAR_SHARE, _eig_lr, _Family, _log_abs_grad, _pendulum_shares
from .plantcheck import discrete_truth
from .robustness import SECTOR_GAINS
from .synthsettings import SynthesisSettings
from .uncertainty import perturbed_apparatus

__all__ = ["BOUND_MARGIN"]

BOUND_MARGIN = 2e-3
"""The relative margin inside the disk-margin and noise-torque bounds at which the tuning holds them."""


class _Problem:
    """F(θ) = f(θ) + μ max(0, max_j g_j(θ)) for one design family, payload and list of plants."""

    def __init__(self, family: _Family, apparatus: Apparatus, payload: Payload, points: list[dict],
                 settings: SynthesisSettings, dm_min: float, rms_max: float, n_modes: int,
                 extra_payloads: tuple[Payload, ...] = ()) -> None:
        self.family = family
        self.payload = payload
        self.settings = settings
        self.dyn = payload.is_dynamic
        self.dt = family.dt
        self.n_modes = n_modes
        self.apparatus = apparatus
        self.plants = []
        for pt in points:  # the design payload, and the others the acceptance checks (the nominal's pendulums)
            for p in (payload, *extra_payloads):
                a_p, b_p, c_p, energy = discrete_truth(perturbed_apparatus(apparatus, pt), p, self.dt,
                                                       n_modes=n_modes)
                self.plants.append(((a_p, b_p, c_p), energy, pt))
        a_p, b_p, c_p, energy = discrete_truth(apparatus, payload, self.dt, n_modes=n_modes)
        self.nominal = ((a_p, b_p, c_p), energy)
        # tuned to bounds 0.2 % inside the stated ones, so that the acceptance (robustness's own frequency grid
        # and Lyapunov solution) meets the stated bounds exactly
        self.phi_max = 1.0 / (dm_min * (1 + BOUND_MARGIN))  # max_ω |S − ½| ≤ 1 / disk margin
        self.rms_max = rms_max * (1 - BOUND_MARGIN)
        sen = apparatus.sensors
        self.noise_sig = np.array([2 * np.pi / sen.encoder_counts_per_rev / math.sqrt(12.0),
                                   sen.vision_position_noise_m, sen.vision_yaw_noise_rad])
        self.omega = np.linspace(1e-3, np.pi / self.dt, 2000) * (1 - 1e-9)  # robustness's grid

    # pieces ----------------------------------------------------------------------------------------------
    def _loop_pieces(self, plant, energy, c_c, gain_l, want_objective: bool):
        """(worst off-branch σ piece, branch σ piece, objective piece or None) as (value, grad_fn) pairs."""
        fam = self.family
        a, u, m_row = fam.closed(plant, c_c, gain_l)
        n_p = plant[0].shape[0]
        lam, wl, vr = _eig_lr(a)
        s = s_from_z(lam, self.dt)
        sig = s.real
        keep = np.ones(lam.size, dtype=bool)
        ib = None
        pendular = np.zeros(0, dtype=int)
        if energy is not None:
            cand, share = _pendulum_shares(vr, s, energy)
            ib = int(cand[np.argmax(share)])  # robustness's branch: the largest share (_branch_index)
            keep[ib] = False
            keep[np.argmin(np.abs(lam - np.conj(lam[ib])))] = False
            pendular = cand[share >= PENDULAR_SHARE * np.max(share)]

        def grad(i):
            def g():
                g_c, g_l = fam.eig_grad(wl[:, i], vr[:, i], lam[i], n_p, u, m_row)
                return (_log_abs_grad(lam[i], g_c) / self.dt, _log_abs_grad(lam[i], g_l) / self.dt)
            return g

        j = int(np.argmax(np.where(keep, sig, -np.inf)))
        off = (float(sig[j]), grad(j))
        branch = (float(sig[ib]), grad(ib)) if ib is not None else None
        obj = None
        if want_objective:
            # the slowest pole that carries the swing (the nominal: the slowest pole)
            i = int(pendular[np.argmax(sig[pendular])]) if pendular.size else int(np.argmax(sig))
            obj = (float(sig[i]), grad(i))
        return off, branch, obj

    def _radius_piece(self, a, grad_of_eig):
        lam, wl, vr = _eig_lr(a)
        i = int(np.argmax(np.abs(lam)))

        def g():
            dlam_c, dlam_l = grad_of_eig(wl[:, i], vr[:, i])
            return (_log_abs_grad(lam[i], dlam_c), _log_abs_grad(lam[i], dlam_l))
        return float(np.log(abs(lam[i]))), g

    def _controller_piece(self, c_c, gain_l):
        fam = self.family
        a = fam.controller_matrix(c_c, gain_l)

        def ge(w, v):
            den = np.vdot(w, v)
            g_c = np.vdot(w, fam.bu) * v / den
            g_l = np.outer(np.conj(w[: fam.n]), -(fam.c_model @ v[: fam.n])) / den
            return g_c, g_l
        val, g = self._radius_piece(a, ge)
        return val - math.log(self.settings.controller_radius), g

    def _saturation_piece(self, c_c):
        fam = self.family
        worst = None
        for kappa in SECTOR_GAINS:
            a = fam.a_int + kappa * np.outer(fam.bu, c_c)

            def ge(w, v, kappa=kappa):
                den = np.vdot(w, v)
                return kappa * np.vdot(w, fam.bu) * v / den, np.zeros((fam.n, 3), dtype=complex)
            val, g = self._radius_piece(a, ge)
            if worst is None or val > worst[0]:
                worst = (val, g)
        return worst[0] - math.log(self.settings.saturation_limit), worst[1]

    def _nominal_loop(self, c_c, gain_l):
        plant, _ = self.nominal
        a, u, m_row = self.family.closed(plant, c_c, gain_l)
        return plant, a, u, m_row

    def _disk_piece(self, c_c, gain_l):
        """log(max_ω |S(e^{jωT}) − ½| / φ_max): S at the plant input, S − ½ = ½ + c_u (zI − A)⁻¹ b_d."""
        plant, a, u, m_row = self._nominal_loop(c_c, gain_l)
        n_p = plant[0].shape[0]
        n_tot = a.shape[0]
        b_d = np.zeros(n_tot)
        b_d[:n_p] = plant[1]
        c_u = np.zeros(n_tot)
        c_u[n_p:] = c_c
        lam, vec = np.linalg.eig(a)
        if np.max(np.abs(lam)) >= 1.0:
            return math.inf, None
        left = c_u @ vec
        right = np.linalg.solve(vec, b_d)
        zs = np.exp(1j * self.omega * self.dt)
        h = 0.5 + (left * right) @ (1.0 / (zs[None, :] - lam[:, None]))
        k = int(np.argmax(np.abs(h)))
        hk, z = h[k], zs[k]

        def g():
            res = np.linalg.solve(z * np.eye(n_tot) - a, np.column_stack([b_d, np.zeros(n_tot)]))[:, 0]
            q = res                                               # (zI − A)⁻¹ b_d
            p = np.linalg.solve((z * np.eye(n_tot) - a).T, c_u)   # c_u (zI − A)⁻¹, as a column
            dh_c = (p @ u) * q[n_p:] + q[n_p:]
            dh_l = np.outer(p[n_p: n_p + self.family.n], m_row @ q)
            scale = np.conj(hk) / abs(hk) ** 2  # d log|h| = Re(conj(h) dh) / |h|²
            return scale * dh_c, scale * dh_l
        return float(np.log(abs(hk) / self.phi_max)), g

    def _noise_piece(self, c_c, gain_l):
        """log(rms torque / rms_max); J² = c_u X c_uᵀ, X = A X Aᵀ + B_v B_vᵀ, adjoint Y = Aᵀ Y A + c_uᵀ c_u."""
        plant, a, u, m_row = self._nominal_loop(c_c, gain_l)
        n_p, n = plant[0].shape[0], self.family.n
        if np.max(np.abs(np.linalg.eigvals(a))) >= 1.0:
            return math.inf, None
        n_tot = a.shape[0]
        b_v = np.zeros((n_tot, 3))
        b_v[n_p: n_p + n] = gain_l * self.noise_sig
        c_u = np.zeros(n_tot)
        c_u[n_p:] = c_c
        x = scipy.linalg.solve_discrete_lyapunov(a, b_v @ b_v.T)
        j2 = float(c_u @ x @ c_u)
        if j2 <= 0:
            return -math.inf, None

        def g():
            y = scipy.linalg.solve_discrete_lyapunov(a.T, np.outer(c_u, c_u))
            g_a = 2.0 * y @ a @ x          # dJ² = tr(G_Aᵀ dA) + tr(G_Bᵀ dB_v) + 2 (c_u X) dc_uᵀ
            g_b = 2.0 * y @ b_v
            g_c = u @ g_a[:, n_p:] + 2.0 * (x @ c_u)[n_p:]
            g_l = g_a[n_p: n_p + n] @ m_row.T + g_b[n_p: n_p + n] * self.noise_sig
            return g_c / (2 * j2), g_l / (2 * j2)  # d log J = dJ² / (2 J²)
        return 0.5 * math.log(j2) - math.log(self.rms_max), g

    # F ---------------------------------------------------------------------------------------------------
    def evaluate(self, theta: np.ndarray, *, detail: bool = False):
        fam, st = self.family, self.settings
        c_c, gain_l = fam.unpack(theta)
        sig_req = -(st.sigma_min + st.sigma_margin)
        cons = []  # (violation, grad_fn, name)
        # objective on the design point
        off, branch, obj = self._loop_pieces(self.nominal[0], self.nominal[1], c_c, gain_l, True)
        cons.append((off[0] - sig_req, off[1], "design point: a pole off the branch"))
        if branch is not None:
            cons.append((branch[0] + st.branch_sigma, branch[1], "design point: the branch"))
        for plant, energy, pt in self.plants:
            off_i, br_i, _ = self._loop_pieces(plant, energy, c_c, gain_l, False)
            cons.append((off_i[0] - sig_req, off_i[1], f"off-branch pole at {pt}"))
            if br_i is not None:
                cons.append((br_i[0] + st.branch_sigma, br_i[1], f"branch at {pt}"))
        # the rest as log-ratios to their bounds: a relative excess of 1 % counts as 0.01/s
        rel = 1.0
        v, g = self._controller_piece(c_c, gain_l)
        cons.append((rel * v, _scaled(g, rel), "controller poles"))
        v, g = self._saturation_piece(c_c)
        cons.append((rel * v, _scaled(g, rel), "saturation radius"))
        v, g = self._disk_piece(c_c, gain_l)
        cons.append((rel * v, _scaled(g, rel) if g else None, "disk margin"))
        v, g = self._noise_piece(c_c, gain_l)
        cons.append((rel * v, _scaled(g, rel) if g else None, "noise torque"))
        worst = max(cons, key=lambda c: c[0])
        value = obj[0] + st.penalty * max(0.0, worst[0])
        if detail:
            return value, obj[0], cons
        if not math.isfinite(value):
            return math.inf, np.zeros_like(theta)
        g_c, g_l = obj[1]()
        g_c, g_l = np.real(g_c), np.real(g_l)
        if worst[0] > 0:
            wc, wlg = worst[1]()
            g_c = g_c + st.penalty * np.real(wc)
            g_l = g_l + st.penalty * np.real(wlg)
        return value, fam.pack_grad(g_c, g_l)


def _scaled(g, k):
    def h():
        a, b = g()
        return k * a, k * b
    return h
