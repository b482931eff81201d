"""The likelihood bank over a record (``flexarm.adapt.likelihood_bank``, whose docstring gives the model (1), the
log-likelihood (2) and the refinement): ``BankRun`` (per-node predictor state, ℓ and χ², the grid estimate and
Gauss-Newton from the best node) and its result, ``BankEstimate``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .._threads import single_blas_thread
from ..errors import DataError, ParameterError
from ..plant.arm_model import check_record
from .bank_kernels import _bank_step, _gn_pass

if TYPE_CHECKING:  # pragma: no cover
    from .bank_model import LikelihoodBank


@dataclass(frozen=True)
class BankEstimate:
    """The bank's refined estimate (read-only).

    Attributes
    ----------
    frequency_hz, sigma_hz : float
        f̂ and its Cramér–Rao σ with the arm's parameters as nuisance (the quadratic's curvature).
    arm : tuple of float
        The arm's relative errors (EI, pad mass, hub inertia) at the maximum.
    arm_sigmas : tuple of float
        Their σ (prior included).
    log_likelihood : float
        ℓ of the best node.
    chi2 : float
        Σ eᵀ S⁻¹ e of the best node.
    n_residuals : int
        Scalar measurements (3 per sample, 1 with a lost vision frame).
    n_parameters : int
        4 (f and the arm's three).
    n_samples : int
    best_node : tuple of float
        (f, e_EI, e_pad, e_hub) of the best node.
    at_band_edge : bool
        The best node is the first or last frequency (no interior maximum).
    converged : bool
        The quadratic has a maximum (negative-definite Hessian) inside the neighbourhood fitted.
    """

    frequency_hz: float
    sigma_hz: float
    arm: tuple[float, float, float]
    arm_sigmas: tuple[float, float, float]
    log_likelihood: float
    chi2: float
    n_residuals: int
    n_parameters: int
    n_samples: int
    best_node: tuple[float, float, float, float]
    at_band_edge: bool
    converged: bool

    @property
    def relative_sigma(self) -> float:
        return self.sigma_hz / self.frequency_hz

    @property
    def reduced_chi2(self) -> float:
        """χ² per scalar innovation at the best node (≈ 1 when its model explains the record)."""
        return self.chi2 / self.n_residuals if self.n_residuals > 0 else math.nan

    def ready(self, rel_3sigma: float = 0.03) -> bool:
        """An interior, converged maximum with 3σ/f̂ <= ``rel_3sigma`` (the swap rule's test)."""
        return bool(self.converged and not self.at_band_edge and math.isfinite(self.sigma_hz)
                    and 3.0 * self.relative_sigma <= rel_3sigma)


class BankRun:
    """The bank advancing over a record: per-node predictor state, ℓ and χ² (made by ``LikelihoodBank.start``).

    ``nodes`` (flat indices, default all) are the nodes advanced by ``push``.
    """

    def __init__(self, bank: LikelihoodBank, nodes=None) -> None:
        self.bank = bank
        if nodes is None:
            idx = np.arange(bank.n_nodes)
        else:
            idx = np.unique(np.asarray(nodes, dtype=np.int64))
            if idx.ndim != 1 or idx.size == 0 or idx[0] < 0 or idx[-1] >= bank.n_nodes:
                raise ParameterError(f"nodes must be flat node indices in [0, {bank.n_nodes}), got {nodes!r}")
        self.nodes = idx.astype(np.int64)
        self.xs = np.zeros((bank.n_nodes, bank.model.n_states))
        self.ll = np.zeros(bank.n_nodes)
        self.chi2 = np.zeros(bank.n_nodes)
        self.n_samples = 0
        self.n_residuals = 0
        self._y = np.zeros((64, 3))
        self._u = np.zeros(64)
        self._vis = np.zeros(64, dtype=np.bool_)

    def push(self, y, u: float) -> None:
        """Advance by one sample: y = [hub angle, payload position, yaw] (NaN vision for a lost frame), u the
        torque applied over the period that follows (N·m)."""
        y = np.asarray(y, dtype=float)
        if y.shape != (3,):
            raise DataError(f"y must be [hub angle, payload position, yaw], got shape {y.shape}")
        if not math.isfinite(y[0]) or not math.isfinite(u):
            raise DataError(f"the hub angle and the torque must be finite, got y[0] = {y[0]!r}, u = {u!r}")
        vis = bool(np.isfinite(y[1]) and np.isfinite(y[2]))
        if np.any(np.isinf(y)):
            raise DataError("y must not contain inf (use NaN for a dropped vision frame)")
        yy = y if vis else np.array([y[0], 0.0, 0.0])
        b = self.bank
        k = min(self.n_samples, b.n_transient)
        _bank_step(self.nodes, self.xs, self.ll, self.chi2, b._a, b._b, b._c, b._gains, b._s_inv, b._log_det,
                   b._hub_gain, b._hub_s, k, yy, float(u), vis)
        if self.n_samples == self._u.size:
            self._y = np.concatenate([self._y, np.zeros_like(self._y)])
            self._u = np.concatenate([self._u, np.zeros_like(self._u)])
            self._vis = np.concatenate([self._vis, np.zeros_like(self._vis)])
        self._y[self.n_samples] = yy
        self._u[self.n_samples] = u
        self._vis[self.n_samples] = vis
        self.n_samples += 1
        self.n_residuals += 3 if vis else 1

    def extend(self, y, u) -> None:
        """``push`` every row of y (n, 3) with u (n,)."""
        y, u = check_record(y, u)
        for k in range(y.shape[0]):
            self.push(y[k], float(u[k]))

    @single_blas_thread
    def estimate(self, *, iterations: int = 25, regain: bool = True, decrement: float = 1e-2,
                 polish: int = 0) -> BankEstimate:
        """The whole estimate at once (``search`` to its end, BLAS on one thread)."""
        work = self.search(iterations=iterations, regain=regain, decrement=decrement, polish=polish)
        while True:
            try:
                next(work)
            except StopIteration as stop:
                return stop.value

    def search(self, start=None, *, iterations: int = 25, regain: bool = True, decrement: float = 1e-2,
               polish: int = 0):
        """The estimate as a generator that yields its work in model evaluations and returns the
        ``BankEstimate``: the best node (or ``start`` = (f, e_EI, e_pad, e_hub), without the grid), then
        Gauss–Newton on ℓ in (f, arm) (module docstring, Refinement). BLAS threads are the caller's (one
        thread is much the faster for these small matrices: ``flexarm._threads``).

        With ``regain`` the predictor at p has its own gains (the Riccati recursion at p: ℓ is then the exact
        log-likelihood of (1) at p), else the gains of the node nearest to p; the prior on the arm
        (σ = ``arm_prior``) is included; the step is halved while the posterior falls; it has converged when
        the Newton decrement gᵀ F⁻¹ g at p is below ``decrement`` (a step of ≤ 0.1 σ). When six halvings of a
        step find no ascent, the iteration goes on with the exact gradient (below). The iteration's gradient
        holds the gains fixed (their own dependence on p is dropped), so its fixed point is near, not at, the
        exact maximum of ℓ (0.04–0.27 σ from it on a record of the model: tests/adapt/test_likelihood_bank.py);
        where that gradient finds no ascent, and for ``polish`` more steps at the end, the exact gradient is used
        (central differences of ℓ, 8 evaluations each, the Gauss–Newton information as the Hessian; each
        such step roughly halves the gap).
        """
        b = self.bank
        if self.n_samples == 0:
            raise DataError("no samples pushed yet")
        if start is None:
            grid = self.grid_estimate()
            if not np.isfinite(grid.log_likelihood):
                return grid
            p = np.array(grid.best_node, dtype=float)
            p[0] = grid.frequency_hz if grid.converged else p[0]
            best_node, grid_edge = grid.best_node, grid.at_band_edge
        else:
            p = np.array(start, dtype=float)
            if p.shape != (4,) or not np.all(np.isfinite(p)) or p[0] <= 0:
                raise ParameterError(f"start must be (f > 0, e_EI, e_pad, e_hub), got {start!r}")
            best_node, grid_edge = tuple(float(v) for v in p), False
        ys, us, vis = self._y[: self.n_samples], self._u[: self.n_samples], self._vis[: self.n_samples]
        prior = np.array([0.0, 1.0, 1.0, 1.0]) / b.arm_prior**2

        def evaluate(p):
            gains = (b.transient_gains(*b.node_model(p[0], tuple(p[1:])), n_steps=self.n_samples) if regain
                     else self._nearest_gains(p))
            ll, chi, grad, info = _gn_pass(*b.sensitivity_model(p), b._c, *gains, ys, us, vis)
            post = ll - 0.5 * float(prior @ p**2)
            return post, ll, chi, grad - prior * p, info + np.diag(prior)

        def exact_gradient(p, fisher):               # central differences of the posterior, steps 0.02 σ
            h = 0.02 * np.sqrt(np.diag(np.linalg.inv(fisher)))
            g = np.empty(4)
            for i in range(4):
                dp = np.zeros(4)
                dp[i] = h[i]
                hi = evaluate(p + dp)[0]
                yield 1
                g[i] = (hi - evaluate(p - dp)[0]) / (2.0 * h[i])
                yield 1
            self.evaluations += 8
            return g

        converged = False
        use_exact = False
        self.evaluations = 1
        cur = evaluate(p)
        yield 1
        for _ in range(iterations):
            post, ll, chi, grad, fisher = cur
            if use_exact:
                grad = yield from exact_gradient(p, fisher)
            try:
                step = np.linalg.solve(fisher, grad)
            except np.linalg.LinAlgError:
                break
            if float(step @ grad) <= decrement:        # the Newton step is ≪ σ in every direction
                converged = True
                break
            scale = max(1.0, abs(step[0]) / (0.05 * p[0]), float(np.max(np.abs(step[1:]))) / 0.1)
            step = step / scale
            for _half in range(6):                     # step halving while the posterior falls
                trial = p + step
                new = evaluate(trial)
                self.evaluations += 1
                yield 1
                if new[0] >= post - 1e-9 * abs(post):
                    break
                step = 0.5 * step
            else:                                      # no ascent: the fixed-gain gradient is off, use the exact one
                if use_exact:
                    break
                use_exact = True
                continue
            p, cur = trial, new
        for _ in range(polish if converged else 0):    # quasi-Newton steps on the exact gradient
            g = yield from exact_gradient(p, cur[4])
            p = p + np.linalg.solve(cur[4], g)
            cur = evaluate(p)
            self.evaluations += 1
            yield 1
        post, ll, chi, grad, fisher = cur
        try:
            cov = np.linalg.inv(fisher)
            ok = bool(np.all(np.diag(cov) > 0))
        except np.linalg.LinAlgError:
            ok = False
        sig = np.sqrt(np.diag(cov)) if ok else np.full(4, np.inf)
        lo, hi = b.frequencies_hz[0], b.frequencies_hz[-1]
        return BankEstimate(frequency_hz=float(p[0]), sigma_hz=float(sig[0]), arm=tuple(float(v) for v in p[1:]),
                            arm_sigmas=tuple(float(v) for v in sig[1:]), log_likelihood=float(ll), chi2=float(chi),
                            n_residuals=self.n_residuals, n_parameters=4, n_samples=self.n_samples,
                            best_node=best_node, at_band_edge=grid_edge or not (lo < p[0] < hi),
                            converged=converged and ok)

    def _nearest_gains(self, p: np.ndarray):
        b = self.bank
        i_f = int(np.argmin(np.abs(b.frequencies_hz - p[0])))
        i_a = int(np.argmin(np.sum((b.arm_nodes - p[1:]) ** 2, axis=1)))
        i = b.node(i_f, i_a)
        return b._gains[i], b._s_inv[i], b._log_det[i], b._hub_gain[i], b._hub_s[i]

    def grid_estimate(self) -> BankEstimate:
        """The estimate from the nodes alone: a quadratic fitted to ℓ around the best node (no new models)."""
        b = self.bank
        if self.n_samples == 0:
            raise DataError("no samples pushed yet")
        ll = np.full(b.n_nodes, -np.inf)
        ll[self.nodes] = self.ll[self.nodes]
        best = int(np.argmax(ll))
        i_f = best // b.n_arm
        nf = b.frequencies_hz.size
        edge = i_f == 0 or i_f == nf - 1
        lo = min(max(i_f - 1, 0), nf - 3)
        rows, vals = [], []
        df = float(b.frequencies_hz[lo + 2] - b.frequencies_hz[lo]) / 2.0
        fc = float(b.frequencies_hz[lo + 1])
        for j in range(lo, lo + 3):
            for a in range(b.n_arm):
                v = ll[b.node(j, a)]
                if np.isfinite(v):
                    rows.append(((b.frequencies_hz[j] - fc) / df, *(b.arm_nodes[a] / b.arm_step)))
                    vals.append(v)
        x = np.asarray(rows)
        v = np.asarray(vals)
        nd = 1 + (3 if b.n_arm > 1 else 0)
        cols, terms = [np.ones(len(v))], []
        for i in range(nd):
            cols.append(x[:, i])
        for i in range(nd):
            for j in range(i, nd):
                if i != j and i > 0 and b.arm_design != "factorial":
                    continue
                cols.append(x[:, i] * x[:, j])
                terms.append((i, j))
        design = np.column_stack(cols)
        coef, *_ = np.linalg.lstsq(design, v, rcond=None)
        g = coef[1: 1 + nd]
        h = np.zeros((nd, nd))
        for (i, j), cval in zip(terms, coef[1 + nd:], strict=True):
            if i == j:
                h[i, i] = 2.0 * cval
            else:
                h[i, j] = h[j, i] = cval
        for i in range(1, nd):                              # the prior on the arm, in units of arm_step
            h[i, i] -= (b.arm_step / b.arm_prior) ** 2
        neg = -h
        converged = True
        try:
            np.linalg.cholesky(neg)
            cov = np.linalg.inv(neg)
            xhat = cov @ g
        except np.linalg.LinAlgError:
            converged = False
            cov = np.full((nd, nd), np.inf)
            xhat = np.zeros(nd)
            xhat[0] = (float(b.frequencies_hz[i_f]) - fc) / df
        if converged and abs(xhat[0]) > 1.5:
            converged = False
        f_hat = fc + df * float(xhat[0])
        sig_f = df * math.sqrt(cov[0, 0]) if converged else math.inf
        arm = tuple(float(b.arm_step * xhat[i]) for i in range(1, nd)) if nd > 1 else (0.0, 0.0, 0.0)
        arm_sig = (tuple(float(b.arm_step * math.sqrt(cov[i, i])) if converged else math.inf
                         for i in range(1, nd)) if nd > 1 else (0.0, 0.0, 0.0))
        return BankEstimate(frequency_hz=f_hat, sigma_hz=sig_f, arm=arm, arm_sigmas=arm_sig,
                            log_likelihood=float(ll[best]), chi2=float(self.chi2[best]),
                            n_residuals=self.n_residuals, n_parameters=1 + 3 * (b.n_arm > 1),
                            n_samples=self.n_samples, best_node=b.node_parameters(best), at_band_edge=edge,
                            converged=converged)
