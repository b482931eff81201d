"""The synthesis's design family: an ``LQGDesign`` with its gains (c_c, L) free, its closed loops with a list of
truth plants as affine functions of the gains, and the analytic gradients of their simple eigenvalues
(``flexarm.control.synthesis``); the swing's decay rate, the bank objective."""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg

from ..errors import ParameterError
from ..params import Apparatus, Payload
from ..poles import s_from_z
from .design import LQGDesign
from .plantcheck import controller_statespace, discrete_truth

__all__ = ["PENDULAR_SHARE", "design_from_gains", "swing_decay_rate"]


def _gains_of(design: LQGDesign) -> tuple[np.ndarray, np.ndarray]:
    """(c_c, L): the controller's output row (``controller_statespace``) and the Kalman gain."""
    return controller_statespace(design)[2][0].copy(), design.L.copy()


def design_from_gains(start: LQGDesign, c_c: np.ndarray, gain_l: np.ndarray, *, label: str | None = None
                      ) -> LQGDesign:
    """The design of ``start``'s family with the output row ``c_c`` and the Kalman gain ``gain_l``.

    Parameters
    ----------
    start : LQGDesign
        Its model (A, B, C, G), weights and noise covariances are kept.
    c_c : ndarray, shape (n_c,)
        u_k = c_c xc_k; n_c = n (xc = x̂; K = −c_c) or n + 1 for a rate-weighted design (xc = [x̂; u_{k−1}];
        K = [−c_c[:n], 1 − c_c[n]]).
    gain_l : ndarray, shape (n, 3)

    Returns
    -------
    LQGDesign
        Its ``S`` is the cost-to-go of the tuned regulator for the design's weights Q, R (a Lyapunov
        solution, equal to the Riccati solution when K is the LQR gain), its ``P`` the predicted error
        covariance of the tuned filter for the design's noise W, V (likewise): what the multiple-model
        baseline reads as the innovation covariance C P Cᵀ + V.
    """
    m = start.model
    n = m.n_states
    c_c = np.asarray(c_c, dtype=float).ravel()
    gain_l = np.asarray(gain_l, dtype=float)
    if c_c.shape != (start.K.shape[1],):
        raise ParameterError(f"c_c must have shape ({start.K.shape[1]},), got {c_c.shape}")
    if gain_l.shape != (n, 3):
        raise ParameterError(f"gain_l must have shape ({n}, 3), got {gain_l.shape}")
    k = -c_c.copy()
    if start.rate_state:
        k[n] = 1.0 - c_c[n]
    k = k[None, :]
    a_r, b_r = start.regulator_matrices()
    a_k = a_r - b_r @ k
    s = start.S
    if np.max(np.abs(np.linalg.eigvals(a_k))) < 1.0:  # S = (A − B K)ᵀ S (A − B K) + Q + Kᵀ R K
        s = scipy.linalg.solve_discrete_lyapunov(a_k.T, start.Q + k.T @ start.R @ k)
    f_l = m.A - gain_l @ m.C
    p = start.P
    if np.max(np.abs(np.linalg.eigvals(f_l))) < 1.0:  # P = (A − L C) P (A − L C)ᵀ + G W Gᵀ + L V Lᵀ
        gwg = m.G @ start.W @ m.G.T
        p = scipy.linalg.solve_discrete_lyapunov(f_l, 0.5 * (gwg + gwg.T) + gain_l @ start.V @ gain_l.T)
    return dataclasses.replace(start, K=k, L=gain_l.copy(), S=0.5 * (s + s.T), P=0.5 * (p + p.T),
                               label=start.label if label is None else label)


class _Family:
    """The closed loops of one design family with a list of truth plants, as affine functions of θ.

    θ are scaled deviations from the start: (c_c, L) = (c_c0, L0) + scale ∘ θ. Every matrix is
    A(θ) = F0 + U c_cᵀ-columns + rows(L M) (see ``closed``), so that a simple eigenvalue's gradient is
    dλ/dc_c = (wᴴ U) v_c / (wᴴ v) and dλ/dL = conj(w_x) (M v)ᵀ / (wᴴ v).
    """

    def __init__(self, start: LQGDesign) -> None:
        m = start.model
        self.start = start
        self.n = m.n_states
        self.rate = start.rate_state
        self.n_c = self.n + (1 if self.rate else 0)
        self.dt = m.dt
        c0, l0 = _gains_of(start)
        self.p0 = np.concatenate([c0, l0.ravel()])
        scale = np.abs(self.p0)
        nc = self.n_c
        for sl in (slice(0, nc), slice(nc, None)):  # floor: a share of the group's rms, so zeros can move
            grp = scale[sl]
            floor = 1e-2 * float(np.sqrt(np.mean(grp**2))) if grp.size else 0.0
            scale[sl] = np.maximum(grp, max(floor, 1e-12))
        self.scale = scale
        # controller-internal matrices (xc of size n_c): A_c = E (A) Eᵀ + bu c_c − E L C Eᵀ
        self.a_int = np.zeros((nc, nc))
        self.a_int[: self.n, : self.n] = m.A
        self.bu = np.zeros(nc)
        self.bu[: self.n] = m.B[:, 0]
        if self.rate:
            self.bu[self.n] = 1.0
        self.c_model = m.C

    # parameters ------------------------------------------------------------------------------------------
    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = self.p0 + self.scale * theta
        return p[: self.n_c], p[self.n_c:].reshape(self.n, 3)

    def pack_grad(self, g_c: np.ndarray, g_l: np.ndarray) -> np.ndarray:
        return np.concatenate([g_c, g_l.ravel()]) * self.scale

    def design(self, theta: np.ndarray, label: str) -> LQGDesign:
        c_c, gain_l = self.unpack(theta)
        return design_from_gains(self.start, c_c, gain_l, label=label)

    # matrices --------------------------------------------------------------------------------------------
    def closed(self, plant, c_c, gain_l):
        """(A_cl, U, M) of the loop with plant (a_p, b_p, c_p): A_cl = [[a_p, b_p c_c], [E L c_p, A_c]]."""
        a_p, b_p, c_p = plant
        n_p, n, nc = a_p.shape[0], self.n, self.n_c
        a = np.zeros((n_p + nc, n_p + nc))
        a[:n_p, :n_p] = a_p
        u = np.concatenate([b_p, self.bu])
        a[:, n_p:] += np.outer(u, c_c)
        m_row = np.zeros((3, n_p + nc))  # rows n_p..n_p+n get L (c_p x_p − C x̂)
        m_row[:, :n_p] = c_p
        m_row[:, n_p: n_p + n] = -self.c_model
        a[n_p:, n_p:] += self.a_int
        a[n_p: n_p + n] += gain_l @ m_row
        return a, u, m_row

    def controller_matrix(self, c_c, gain_l):
        a = self.a_int + np.outer(self.bu, c_c)
        a[: self.n, : self.n] -= gain_l @ self.c_model
        return a

    def eig_grad(self, w, v, lam, n_p, u, m_row):
        """(dλ/dc_c, dλ/dL) of a simple eigenvalue λ of ``closed`` (complex arrays)."""
        den = np.vdot(w, v)
        g_c = (np.vdot(w, u) * v[n_p:]) / den
        g_l = np.outer(np.conj(w[n_p: n_p + self.n]), m_row @ v) / den
        return g_c, g_l


PENDULAR_SHARE = 0.25
"""A closed-loop pole carries the swing when its share of energy in the pendulum's potential is at least this
fraction of the payload branch's: the bank's objective is the slowest of those poles. (Under a bank design the
pendulum hybridises with the pad servo: at 2.3 Hz on R1 the branch, 2.39 Hz at −3.78/s, has the share 0.134, and
a 1.90 Hz pole at −3.21/s has 0.124; the simulated swing decays at 3.23/s, the second pole's rate.)"""


def _pendulum_shares(vr: np.ndarray, s: np.ndarray, energy: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(indices, shares) of the poles 0 < Im s < 2 pi · 10 Hz: each mode shape's share of energy in the
    pendulum's gravity potential, k_phi |phi|² / (q* K q + q̇* M q̇) (``robustness._branch_index``'s measure,
    from the exact eigenvectors ``vr``)."""
    root_k, e = energy
    n = e.shape[0]
    cand = np.nonzero((s.imag > 0) & (s.imag < 2 * np.pi * 10.0))[0]
    q = vr[:n, cand]
    pot = (root_k * np.abs(q[n // 2 - 1])) ** 2
    tot = np.maximum(np.real(np.einsum("ik,ij,jk->k", q.conj(), e, q)), 1e-300)
    return cand, pot / tot


def _eig_lr(a: np.ndarray):
    lam, wl, vr = scipy.linalg.eig(a, left=True, right=True)
    return lam, wl, vr


def _log_abs_grad(lam, g):
    """d log|λ| from dλ: Re(conj(λ) dλ) / |λ|²."""
    return np.real(np.conj(lam) * g) / (abs(lam) ** 2)


def swing_decay_rate(design: LQGDesign, apparatus: Apparatus, payload: Payload, n_modes: int = 6) -> float:
    """The synthesis objective on the design point, as a decay rate (1/s): −σ of the slowest closed-loop pole
    that carries the swing (``PENDULAR_SHARE``) for a pendulum, of the slowest pole for a rigid payload. The
    rate at which a simulated swing's envelope decays under the linear loop."""
    a_p, b_p, c_p, energy = discrete_truth(apparatus, payload, design.model.dt, n_modes=n_modes)
    fam = _Family(design)
    a = fam.closed((a_p, b_p, c_p), *_gains_of(design))[0]
    lam, vr = np.linalg.eig(a)
    s = s_from_z(lam, design.model.dt)
    sig = s.real
    if energy is None:
        return -float(np.max(sig))
    cand, share = _pendulum_shares(vr, s, energy)
    return -float(np.max(sig[cand[share >= PENDULAR_SHARE * np.max(share)]]))
