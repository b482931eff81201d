"""The payload estimate's search: a coarse grid in f, Gauss–Newton on the projected residual, the nonlinear refits
and the Cramér–Rao σ (``flexarm.adapt.estimator``, eq. (3)), as a generator that yields its work in model
evaluations (one unit each; 0 for the cheaper steps between them) so that a loop can spread it.
"""

from __future__ import annotations

import math
from collections.abc import Generator
from typing import TYPE_CHECKING

import numpy as np

from .estimate import PayloadEstimate

if TYPE_CHECKING:
    from .estimator import PayloadEstimator, _Fit, _Record

__all__ = ["gauss_newton", "jacobian", "maximum_likelihood"]

_MIN_RELAXATION = 0.1
"""The nonlinear-terms refit halves its step α (from 1) each time a refit fits worse, and stops below this."""


def jacobian(est: PayloadEstimator, fit: _Fit, rec: _Record, rem: np.ndarray | None):
    """J̃ = (I − P_O) W ∂ŷ/∂p at fixed x_0 (central differences), shape (m, n_p).

    A generator: yields 1 per model evaluation, returns J̃.
    """
    cols = []
    for i in range(fit.p.size):
        h = 1e-6 * fit.p[0] if i == 0 else 1e-5
        resp = []
        for sgn in (1.0, -1.0):
            q = fit.p.copy()
            q[i] += sgn * h
            basis, yuw = est._response(q, rec, rem)
            resp.append(basis @ fit.x0 + yuw)
            yield 1
        cols.append((resp[0] - resp[1]) / (2.0 * h))
    jac = np.column_stack(cols)
    scale = np.linalg.norm(fit.basis, axis=0)
    scale[scale == 0] = 1.0
    proj, *_ = np.linalg.lstsq(fit.basis / scale, jac, rcond=1e-12)
    return jac - (fit.basis / scale) @ proj

def gauss_newton(est: PayloadEstimator, fit: _Fit, rec: _Record, rem: np.ndarray | None, max_step: float):
    """Gauss–Newton on the projected residual from ``fit``; yields evaluation counts, returns (fit, ok)."""
    lo, hi = est.band_hz
    for _ in range(est.max_iterations):
        jac = yield from jacobian(est, fit, rec, rem)
        step, *_ = np.linalg.lstsq(jac, fit.residual, rcond=1e-12)     # J̃ Δp ≈ r
        if abs(step[0]) > max_step:
            step *= max_step / abs(step[0])
        for _ in range(8):                                               # halve until the cost drops
            q = fit.p + step
            q[0] = min(max(q[0], lo), hi)
            trial = est._fit(q, rec, rem)
            yield 1
            if trial.cost <= fit.cost * (1.0 + 1e-12):
                break
            step *= 0.5
        else:
            return fit, abs(step[0]) <= 1e3 * est.rtol * fit.p[0]
        moved = abs(trial.p[0] - fit.p[0])
        fit = trial
        if moved <= est.rtol * fit.p[0]:
            return fit, True
    return fit, False

def maximum_likelihood(est: PayloadEstimator, rec: _Record, start_hz: float | None
                       ) -> Generator[int, None, PayloadEstimate]:
    lo, hi = est.band_hz
    n_extra = len(est.extras)
    evaluations = 0
    duration = rec.n * est.dt
    max_step = est.grid_cycles / duration
    rem = None
    if start_hz is None:
        grid = np.linspace(lo, hi, max(3, math.ceil((hi - lo) / max_step) + 1))
        costs = np.empty(grid.size)
        for i, f in enumerate(grid):
            costs[i] = est._fit(np.concatenate([[f], np.zeros(n_extra)]), rec).cost
            evaluations += 1
            yield 1
        f0 = float(grid[int(np.argmin(costs))])
        max_step = float(grid[1] - grid[0])
    else:
        f0 = min(max(float(start_hz), lo), hi)
    fit = est._fit(np.concatenate([[f0], np.zeros(n_extra)]), rec)
    evaluations += 1
    yield 1
    converged = False
    best = (fit, rem, False)
    relax = 1.0
    for stage in range((est.picard_iterations if est.nonlinear else 0) + 1):
        previous = fit.p[0]
        if stage > 0:
            # the truth's nonlinear terms along the fitted trajectory: r ← r + α (R(x̂) − r)
            states = est._trajectory(fit, rec, rem)
            yield 0
            new = est.model.remainder(float(fit.p[0]), est._extras_tuple(fit.p), states, rec.u)
            rem = new if rem is None else rem + relax * (new - rem)
            yield 0
            fit = est._fit(fit.p, rec, rem)
            evaluations += 1
            yield 1
        gn = gauss_newton(est, fit, rec, rem, max_step)
        while True:
            try:
                count = next(gn)
            except StopIteration as stop:
                fit, converged = stop.value
                break
            evaluations += count
            yield count
        if stage > 1 and fit.cost > best[0].cost:
            # the refit explains the data worse: back to the best one, with a shorter step
            fit, rem, converged = best
            relax *= 0.5
            if relax < _MIN_RELAXATION:
                break
            continue
        best = (fit, rem, converged)
        if stage > 0 and abs(fit.p[0] - previous) <= 1e2 * est.rtol * fit.p[0]:
            break
    fit, rem, converged = best
    jac_work = jacobian(est, fit, rec, rem)
    while True:
        try:
            evaluations += next(jac_work)
            yield 1
        except StopIteration as stop:
            jac = stop.value
            break
    fisher = jac.T @ jac                                                 # F = J̃ᵀ J̃
    try:
        cov = np.linalg.inv(fisher)
        sig = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        sig[~np.isfinite(sig)] = math.inf
    except np.linalg.LinAlgError:
        sig = np.full(fit.p.size, math.inf)
    f_hat = float(fit.p[0])
    edge = min(f_hat - lo, hi - f_hat) <= 1e-6 * f_hat
    nq = est.model.n_q
    omega = 2.0 * math.pi * f_hat
    amp = math.hypot(fit.x0[nq - 1], fit.x0[2 * nq - 1] / omega)
    return PayloadEstimate(
        frequency_hz=f_hat, sigma_hz=float(sig[0]), log_likelihood=est._log_likelihood(fit.cost, rec),
        chi2=fit.cost, n_residuals=int(rec.yw.size), n_parameters=int(fit.p.size + est.model.n_states),
        n_samples=rec.n, duration_s=duration, band_hz=est.band_hz, at_band_edge=bool(edge),
        converged=bool(converged), evaluations=evaluations, names=("frequency_hz", *est.extras),
        values=tuple(float(v) for v in fit.p), sigmas=tuple(float(v) for v in sig),
        pendulum_amplitude_rad=float(amp))
