"""The likelihood bank's compiled inner loops (``flexarm.adapt.likelihood_bank``, whose docstring gives the
model (1) and the log-likelihood (2)): the data step of every node (``_bank_step``), the Riccati recursion
(``_riccati``), the steady state by doubling (``_dare``) and the Gauss-Newton pass with its sensitivities
(``_gn_pass``)."""

from __future__ import annotations

import math

import numba
import numpy as np

_LOG_2PI = math.log(2.0 * math.pi)


@numba.njit(cache=True)
def _bank_step(nodes, xs, ll, chi, a, b, c, gains, s_inv, log_det, hub_gain, hub_s, k_index, y, u,
               vision_ok):  # pragma: no cover - compiled
    """One sample for the listed nodes: accumulate ℓ and χ² of the innovation, advance the predictor."""
    n = xs.shape[1]
    e = np.empty(3)
    for t in range(nodes.size):
        i = nodes[t]
        x = xs[i]
        for r in range(3):
            acc = y[r]
            for j in range(n):
                acc -= c[r, j] * x[j]
            e[r] = acc
        xn = np.empty(n)
        for r in range(n):
            acc = b[i, r] * u
            for j in range(n):
                acc += a[i, r, j] * x[j]
            xn[r] = acc
        if vision_ok:
            q = 0.0
            for r in range(3):
                for j in range(3):
                    q += e[r] * s_inv[i, k_index, r, j] * e[j]
            ll[i] -= 0.5 * (q + log_det[i, k_index] + 3.0 * 1.8378770664093453)
            chi[i] += q
            for r in range(n):
                xn[r] += gains[i, k_index, r, 0] * e[0] + gains[i, k_index, r, 1] * e[1] \
                    + gains[i, k_index, r, 2] * e[2]
        else:
            s = hub_s[i, k_index]
            q = e[0] * e[0] / s
            ll[i] -= 0.5 * (q + math.log(s) + 1.8378770664093453)
            chi[i] += q
            for r in range(n):
                xn[r] += hub_gain[i, k_index, r] * e[0]
        for r in range(n):
            x[r] = xn[r]


@numba.njit(cache=True)
def _riccati(a, c, q, r, p, n_t, gains, s_inv, log_det, hub_gain, hub_s):  # pragma: no cover - compiled
    """The predictor's Riccati recursion from P_0 = p for n_t samples: K_k, S_k⁻¹, log det S_k, the hub-row gain
    and S_k,11 into the arrays; returns P_{n_t}. Joseph form: P ← (A − K C) P (A − K C)ᵀ + K R Kᵀ + Q."""
    for k in range(n_t):
        pc = p @ c.T
        s = c @ pc + r
        si = np.linalg.inv(s)
        apc = a @ pc
        kg = apc @ si
        gains[k] = kg
        s_inv[k] = si
        log_det[k] = np.linalg.slogdet(s)[1]
        hub_gain[k] = apc[:, 0] / s[0, 0]
        hub_s[k] = s[0, 0]
        ak = a - kg @ c
        p = ak @ p @ ak.T + kg @ r @ kg.T + q
        p = 0.5 * (p + p.T)
    return p


@numba.njit(cache=True)
def _dare(a, c, q, r):  # pragma: no cover - compiled
    """The predictor's steady-state covariance P = A P (I + Cᵀ R⁻¹ C P)⁻¹ Aᵀ + Q by the structure-preserving
    doubling algorithm (Chu, Fan, Lin & Wang 2004): quadratic convergence, no Schur decomposition."""
    n = a.shape[0]
    eye = np.eye(n)
    ak = a.T.copy()
    gk = c.T @ np.linalg.solve(r, c)
    hk = q.copy()
    for _ in range(100):
        w = np.linalg.inv(eye + gk @ hk)
        a_next = ak @ w @ ak
        g_next = gk + ak @ w @ gk @ ak.T
        h_next = hk + ak.T @ hk @ w @ ak
        h_next = 0.5 * (h_next + h_next.T)
        done = np.max(np.abs(h_next - hk)) <= 1e-14 * np.max(np.abs(h_next))
        ak, gk, hk = a_next, 0.5 * (g_next + g_next.T), h_next
        if done:
            break
    return hk


@numba.njit(cache=True)
def _gn_pass(a, b, da, db, c, gains, s_inv, log_det, hub_gain, hub_s, ys, us, vis):  # pragma: no cover - compiled
    """One predictor at p with the gains of a node, and its sensitivities ξ_i = ∂x̂/∂p_i:
    returns (ℓ, χ², ∇ℓ, Gauss–Newton information Σ (∂e)ᵀ S⁻¹ ∂e) over the record."""
    n = a.shape[0]
    npar = da.shape[0]
    n_t = gains.shape[0] - 1
    x = np.zeros(n)
    xi = np.zeros((npar, n))
    grad = np.zeros(npar)
    info = np.zeros((npar, npar))
    e = np.empty(3)
    de = np.empty((npar, 3))
    se = np.empty(3)
    ll = 0.0
    chi = 0.0
    for k in range(ys.shape[0]):
        kk = min(k, n_t)
        for r in range(3):
            acc = ys[k, r]
            for j in range(n):
                acc -= c[r, j] * x[j]
            e[r] = acc
            for i in range(npar):
                acc = 0.0
                for j in range(n):
                    acc -= c[r, j] * xi[i, j]
                de[i, r] = acc
        m = 3 if vis[k] else 1
        if vis[k]:
            for r in range(3):
                acc = 0.0
                for j in range(3):
                    acc += s_inv[kk, r, j] * e[j]
                se[r] = acc
            q = e[0] * se[0] + e[1] * se[1] + e[2] * se[2]
            ll -= 0.5 * (q + log_det[kk] + 3.0 * 1.8378770664093453)
            for i in range(npar):
                grad[i] -= de[i, 0] * se[0] + de[i, 1] * se[1] + de[i, 2] * se[2]
                for j in range(i, npar):
                    acc = 0.0
                    for r in range(3):
                        for t in range(3):
                            acc += de[i, r] * s_inv[kk, r, t] * de[j, t]
                    info[i, j] += acc
        else:
            sh = hub_s[kk]
            q = e[0] * e[0] / sh
            ll -= 0.5 * (q + math.log(sh) + 1.8378770664093453)
            for i in range(npar):
                grad[i] -= de[i, 0] * e[0] / sh
                for j in range(i, npar):
                    info[i, j] += de[i, 0] * de[j, 0] / sh
        chi += q
        u = us[k]
        xn = np.empty(n)
        xin = np.empty((npar, n))
        for r in range(n):
            acc = b[r] * u
            for j in range(n):
                acc += a[r, j] * x[j]
            for i in range(npar):
                acc2 = db[i, r] * u
                for j in range(n):
                    acc2 += a[r, j] * xi[i, j] + da[i, r, j] * x[j]
                if m == 3:
                    for t in range(3):
                        acc2 += gains[kk, r, t] * de[i, t]
                else:
                    acc2 += hub_gain[kk, r] * de[i, 0]
                xin[i, r] = acc2
            if m == 3:
                acc += gains[kk, r, 0] * e[0] + gains[kk, r, 1] * e[1] + gains[kk, r, 2] * e[2]
            else:
                acc += hub_gain[kk, r] * e[0]
            xn[r] = acc
        x = xn
        xi = xin
    for i in range(npar):
        for j in range(i):
            info[i, j] = info[j, i]
    return ll, chi, grad, info
