"""BFGS with a weak-Wolfe line search for nonsmooth (max-type) functions (Lewis & Overton, Math. Prog. 2013):
the optimiser of ``flexarm.control.synthesis``."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["BFGSResult", "bfgs_weak_wolfe"]


@dataclass(frozen=True)
class BFGSResult:
    """The outcome of ``bfgs_weak_wolfe``.

    Attributes
    ----------
    x : ndarray        the best point found
    f : float          F(x)
    n_iter : int       BFGS iterations
    n_eval : int       function evaluations
    message : str      why it stopped
    """

    x: np.ndarray
    f: float
    n_iter: int
    n_eval: int
    message: str


def _weak_wolfe(fun, x, f0, g0, d, *, c1=1e-4, c2=0.9, max_steps=40):
    """Bisection/doubling weak-Wolfe line search: t with F(x + t d) ≤ F(x) + c1 t gᵀd (Armijo) and
    ∇F(x + t d)ᵀd ≥ c2 gᵀd (weak curvature). Returns (t, f, g, ok, n_eval)."""
    slope = float(g0 @ d)
    lo, hi, t = 0.0, math.inf, 1.0
    best = (0.0, f0, g0)
    for k in range(1, max_steps + 1):
        f, g = fun(x + t * d)
        if not math.isfinite(f) or f > f0 + c1 * t * slope:
            hi = t  # Armijo fails: shrink
        elif float(g @ d) < c2 * slope:
            best = (t, f, g)
            lo = t  # curvature fails: grow
        else:
            return t, f, g, True, k
        t = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * lo
        if hi - lo < 1e-12 * max(1.0, lo) and math.isfinite(hi):
            break
    return best[0], best[1], best[2], False, max_steps


def bfgs_weak_wolfe(fun: Callable[[np.ndarray], tuple[float, np.ndarray]], x0: np.ndarray, *, max_iter: int = 200,
                    step0: float = 0.1, f_tol: float = 1e-7, patience: int = 8,
                    callback: Callable[[int, float], None] | None = None) -> BFGSResult:
    """Minimise a locally Lipschitz, possibly nonsmooth ``fun`` by BFGS with a weak-Wolfe line search.

    BFGS on a nonsmooth function (a max of smooth ones, as a spectral abscissa) converges to a Clarke
    stationary point in practice when the line search asks only the weak Wolfe conditions (Lewis & Overton,
    Math. Prog. 141, 2013): the inverse Hessian estimate grows ill-conditioned along the directions where F
    has a kink, which is what lets the iterates follow the valley of the kink.

    Parameters
    ----------
    fun : callable x -> (F, ∇F)
        F and a gradient at x (at a kink: the gradient of any active piece).
    x0 : ndarray, shape (n,)
    max_iter : int
    step0 : float
        Length of the first step (the initial inverse Hessian is (step0 / |∇F(x0)|) I).
    f_tol : float
        Stop when F decreased by less than ``f_tol`` (1 + |F|) over ``patience`` iterations in a row.
    callback : callable (iteration, F), optional

    Returns
    -------
    BFGSResult
    """
    x = np.array(x0, dtype=float)
    f, g = fun(x)
    n_eval = 1
    if not math.isfinite(f):
        return BFGSResult(x=x, f=f, n_iter=0, n_eval=1, message="F is not finite at x0")
    n = x.size
    gnorm = float(np.linalg.norm(g))
    h0 = step0 / gnorm if gnorm > 0 else 1.0
    h = h0 * np.eye(n)
    stall, message = 0, "max_iter reached"
    it = 0
    for it in range(1, max_iter + 1):
        d = -h @ g
        reset = False
        if not float(g @ d) < 0:  # lost descent (rounding in H): restart from the scaled gradient
            h = h0 * np.eye(n)
            d = -h @ g
            reset = True
        if float(np.linalg.norm(g)) == 0.0:
            message = "zero gradient"
            break
        t, f_new, g_new, ok, k = _weak_wolfe(fun, x, f, g, d)
        n_eval += k
        if t == 0.0 and not reset:  # H gone bad along a kink: restart once from the scaled gradient (HANSO)
            h = h0 * np.eye(n)
            d = -h @ g
            t, f_new, g_new, ok, k = _weak_wolfe(fun, x, f, g, d)
            n_eval += k
        if t == 0.0:
            message = "line search found no decrease (a nonsmooth stationary point, to the search's precision)"
            break
        s, y = t * d, g_new - g
        x, f_old, f, g = x + s, f, f_new, g_new
        sy = float(s @ y)
        if sy > 1e-300:  # H+ = (I − ρ s yᵀ) H (I − ρ y sᵀ) + ρ s sᵀ
            rho = 1.0 / sy
            hy = h @ y
            h = h - rho * (np.outer(s, hy) + np.outer(hy, s)) + (rho * rho * float(y @ hy) + rho) * np.outer(s, s)
        if callback is not None:
            callback(it, f)
        stall = stall + 1 if f_old - f < f_tol * (1.0 + abs(f)) else 0
        if stall >= patience:
            message = f"F stalled for {patience} iterations"
            break
        if not ok and t < 1e-10:
            message = "line search failed (a nonsmooth stationary point, to the search's precision)"
            break
    return BFGSResult(x=x, f=float(f), n_iter=it, n_eval=n_eval, message=message)
