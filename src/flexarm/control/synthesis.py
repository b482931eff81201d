"""Robust designs synthesised for an apparatus: multi-plant nonsmooth tuning of the LQG's gains (issue 19).

The design family is the observer-based controller of ``flexarm.control.design`` with its gains free:

    x̂_{k+1} = A x̂_k + B u_k + L (y_k − C x̂_k),     u_k = c_c xc_k                (design model A, B, C)

with xc = x̂ (or [x̂; u_{k−1}] for a rate-weighted design) and c_c = −K (or [−K_x, 1 − k_u]). The model, its
state basis and the delay chain stay those of the LQG the synthesis starts from; only K and L move. This
fixed-order structure is kept (rather than a free (A_c, B_c, C_c)) because the estimate keeps its physical
meaning: ``LQGController`` runs it unchanged, the bank's bumpless hand-over maps it between designs
(``DesignModel.physical``), the torque really applied still enters the estimator under saturation, and the
slew reference x_ref is still a state of the model.

The tuning is HIFOO/HANSO style (Burke, Henrion, Lewis, Overton, IFAC 2006; Lewis & Overton, Math. Prog.
2013): BFGS with a weak-Wolfe line search (``bfgs_weak_wolfe``) on a nonsmooth exact penalty

    F(θ) = f(θ) + μ max(0, max_j g_j(θ))

over a finite set of plants (the set's friction-free corners, the design point, and the worst plants found
so far), with analytic gradients: a simple eigenvalue λ of a closed-loop matrix A(θ) moves by
dλ = wᴴ dA v / (wᴴ v) (v, w its right and left eigenvectors), and every matrix here is affine in (c_c, L).

- f: for a bank design, Re s of the slowest pole that carries the swing on the design point (``PENDULAR_SHARE``,
  ``swing_decay_rate``: under a bank design the pendulum hybridises with the pad servo, so not the branch
  alone); for the nominal, the largest Re s of the loop (every pole's decay).
- g_j: every pole but the branch at σ ≤ −σ_req on every plant; the branch at σ ≤ −``branch_sigma``; the
  controller itself stable (|z| ≤ ``controller_radius``); the regulator stable under any saturation gain in
  [0.1, 1] (``saturation_radius`` ≤ ``saturation_limit``); the disk margin at the plant input no lower than
  ``min_disk_margin`` and the noise-driven rms torque no higher than ``max_noise_torque_n_m`` (both on the
  design point; default: the nominal's LQG start's own, and for a bank design the worst of the 'robust' LQG
  bank, ``bank_bounds``).

After each tuning round, a worst-case search over the continuous set (``worst_case_search``: L-BFGS-B in the
box of relative errors and friction, at each latency, started from the worst corners) looks for a plant that
violates the constraints; it joins the tuning set and the design is tuned again. A design is accepted only
when ``robustness`` passes it on the whole set (its corners, friction corners and random draws) and the
worst-case search finds no violating plant. If the tuned gains fail and the start passes, the largest step
from the start towards them that passes is taken (bisection), or else the start; otherwise ``synthesize``
raises ``SynthesisError`` with what failed and, where the cause is structural (a beam mode near the Nyquist
frequency, a torque limit), the key and the value that would work.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize

from .._threads import single_blas_thread
from ..errors import FlexarmError, ParameterError
from ..params import Apparatus, Payload
from ..poles import s_from_z
from .design import LQGDesign, nominal_design, pendulum_design
from .robustness import (
    SECTOR_GAINS,
    RobustnessReport,
    UncertaintySet,
    _point_text,
    controller_statespace,
    discrete_truth,
    disk_margins_at_input,
    noise_torque_rms,
    perturbed_apparatus,
    robustness,
)

__all__ = [
    "PLAUSIBLE_RANGES",
    "BFGSResult",
    "SynthesisError",
    "SynthesisResult",
    "SynthesisSettings",
    "bank_bounds",
    "bfgs_weak_wolfe",
    "design_from_gains",
    "first_pinned_mode_hz",
    "plausible_arms",
    "structural_limits",
    "swing_decay_rate",
    "synthesize",
    "synthesize_bank",
    "worst_case_search",
]


class SynthesisError(FlexarmError, RuntimeError):
    """No design of the family passes the uncertainty set; the message says why and what would work."""


# --------------------------------------------------------------------------------------------------------------
# BFGS with a weak-Wolfe line search (Lewis & Overton 2013), for nonsmooth (max-type) functions
# --------------------------------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------------------------------
# The design family: an LQGDesign with its gains free
# --------------------------------------------------------------------------------------------------------------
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


BOUND_MARGIN = 2e-3
"""The relative margin inside the disk-margin and noise-torque bounds at which the tuning holds them."""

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


# --------------------------------------------------------------------------------------------------------------
# Settings and result
# --------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SynthesisSettings:
    """What ``synthesize`` asks of a design and how hard it searches.

    Attributes
    ----------
    sigma_min : float, default 1.0
        Every pole but the payload branch at σ ≤ −sigma_min (1/s) on the whole set (``robustness``'s check).
    sigma_margin : float, default 0.1
        Extra decay asked on the tuning plants (1/s), so that the draws and the continuous set's interior
        keep σ ≤ −sigma_min.
    branch_sigma : float, default 0.2
        The payload branch at σ ≤ −branch_sigma on every tuning plant (1/s).
    controller_radius : float, default 0.999
        The controller's own poles at |z| ≤ controller_radius.
    saturation_limit : float, default 0.999
        ``saturation_radius`` ≤ saturation_limit.
    min_disk_margin : float or None
        Disk margin (balanced, at the plant input, design point) at least this. None: for the nominal, its
        LQG start's; for a bank design, the least of the 'robust' LQG bank's over ``DEFAULT_GRID_HZ``
        (``bank_bounds``: the tuned bank is no worse than the worst design of the bank it starts from).
    max_noise_torque_n_m : float or None
        Noise-driven rms torque (design point) at most this, N·m. None: the nominal's start's; for a bank
        design, the largest of the 'robust' LQG bank's (``bank_bounds``).
    penalty : float, default 20.0
        μ of the exact penalty (per unit of constraint violation, 1/s).
    max_iter : int, default 400
        BFGS iterations per tuning round.
    worst_case_rounds : int, default 2
        Rounds of (tuning, worst-case search); the plants found join the tuning set.
    worst_case_starts : int, default 4
        Corners the worst-case search starts from (the worst ones), per latency.
    backtrack_halvings : int, default 10
        When the tuned gains fail the acceptance and the start passes it: halvings of the bisection for the
        largest step from the start towards them that passes (0: keep the start).
    """

    sigma_min: float = 1.0
    sigma_margin: float = 0.1
    branch_sigma: float = 0.2
    controller_radius: float = 0.999
    saturation_limit: float = 0.999
    min_disk_margin: float | None = None
    max_noise_torque_n_m: float | None = None
    penalty: float = 20.0
    max_iter: int = 400
    worst_case_rounds: int = 2
    worst_case_starts: int = 4
    backtrack_halvings: int = 10

    def __post_init__(self) -> None:
        for name in ("sigma_min", "sigma_margin", "branch_sigma", "penalty"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"SynthesisSettings.{name} must be >= 0 and finite, got {v!r}")
        for name in ("controller_radius", "saturation_limit"):
            v = getattr(self, name)
            if not 0 < v <= 1:
                raise ParameterError(f"SynthesisSettings.{name} must be in (0, 1], got {v!r}")
        for name in ("min_disk_margin", "max_noise_torque_n_m"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ParameterError(f"SynthesisSettings.{name} must be > 0 and finite (or None), got {v!r}")
        for name in ("max_iter", "worst_case_rounds", "worst_case_starts", "backtrack_halvings"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ParameterError(f"SynthesisSettings.{name} must be a non-negative integer, got {v!r}")


@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """A verified design (``synthesize``).

    Attributes
    ----------
    design : LQGDesign          the accepted design (the start's family, tuned gains)
    start : LQGDesign           the LQG it started from
    payload : Payload           what it was designed for (rigid: the nominal)
    report : RobustnessReport   ``robustness`` on the whole set (passed)
    start_report : RobustnessReport
    objective, start_objective : float
        −Re s of the payload branch at the design point (a bank design) or the loop's least decay (nominal),
        1/s, of the design and of its start.
    worst_case : tuple of dict  plants found by the worst-case search and added to the tuning set
    worst_case_margin : float   the least constraint slack the final worst-case search found (1/s; ≥ 0)
    seconds : float             wall time of the synthesis
    log : tuple of str          one line per round
    """

    design: LQGDesign
    start: LQGDesign
    payload: Payload
    report: RobustnessReport
    start_report: RobustnessReport
    objective: float
    start_objective: float
    worst_case: tuple[dict, ...]
    worst_case_margin: float
    seconds: float
    log: tuple[str, ...] = field(default=())


# --------------------------------------------------------------------------------------------------------------
# The penalty over a set of plants
# --------------------------------------------------------------------------------------------------------------
_CORNER_KEYS = ("beam_stiffness", "pad_mass", "hub_inertia", "bob_mass")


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


# --------------------------------------------------------------------------------------------------------------
# Worst-case search over the continuous set
# --------------------------------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------------------------------
# synthesize
# --------------------------------------------------------------------------------------------------------------
def _tuning_points(apparatus: Apparatus, unc: UncertaintySet) -> list[dict]:
    """The set's corners without friction (friction only damps the hub; the check has it)."""
    lo_f = unc.friction_range(apparatus)[0]
    n_corner = len(unc.points(apparatus)) - unc.n_random
    return [p for p in unc.points(apparatus)[:n_corner] if p["hub_friction_n_m_s"] == lo_f]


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


@single_blas_thread
def synthesize(apparatus: Apparatus, uncertainty: UncertaintySet | None = None, *,
               payload_hz: float | Sequence[float] | None = None, settings: SynthesisSettings | None = None,
               start: LQGDesign | None = None, n_modes: int = 6,
               progress: Callable[[str], None] | None = None) -> SynthesisResult | tuple[SynthesisResult, ...]:
    """Verified robust designs for ``apparatus``: the LQG family, tuned over the uncertainty set.

    Parameters
    ----------
    apparatus : Apparatus
    uncertainty : UncertaintySet, optional
        The set the designs must hold on (default ``UncertaintySet()``: ±20 % on EI, pad, hub, bob; friction;
        latency 1–2 frames).
    payload_hz : float, sequence of float or None
        None: the nominal (rigid-payload) design. A floating frequency (Hz): the bank design for that
        pendulum. A sequence: one bank design per frequency (a tuple of results).
    settings : SynthesisSettings, optional
    start : LQGDesign, optional
        The design to start from (default: ``nominal_design`` / ``pendulum_design`` with the 'robust'
        recipe).
    n_modes : int, default 6
        Flexible beam modes of the truth plants.
    progress : callable str -> None, optional
        Called with one line per tuning round.

    Returns
    -------
    SynthesisResult (a tuple of them for a sequence of frequencies)

    Raises
    ------
    SynthesisError
        No design passes: the message has ``robustness``'s failures of the best design found and the
        structural limits found (``structural_limits``), naming the key and what would work.
    """
    if not isinstance(apparatus, Apparatus):
        raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
    if payload_hz is not None and not np.isscalar(payload_hz):
        return tuple(synthesize(apparatus, uncertainty, payload_hz=float(f), settings=settings, n_modes=n_modes,
                                progress=progress) for f in payload_hz)
    st = SynthesisSettings() if settings is None else settings
    unc = UncertaintySet() if uncertainty is None else uncertainty
    t0 = time.perf_counter()
    say = progress or (lambda _line: None)
    if payload_hz is None:
        payload = Payload.rigid()
        check_payloads = (payload, *(Payload.pendulum(f) for f in (1.2, 1.5, 1.85, 2.2, 2.5)))
        name = "nominal"
        base = _start_or_refuse(lambda: nominal_design(apparatus), name) if start is None else start
    else:
        f = float(payload_hz)
        if not (math.isfinite(f) and f > 0):
            raise ParameterError(f"payload_hz must be a positive frequency (Hz), got {payload_hz!r}")
        apparatus.pendulum_length_for(f)
        payload = Payload.pendulum(f)
        check_payloads = (payload,)
        name = f"pendulum {f:.2f} Hz"
        base = _start_or_refuse(lambda: pendulum_design(apparatus, f), name) if start is None else start
    if abs(base.model.dt - apparatus.timing.dt) > 1e-12:
        raise ParameterError(f"start's sample period {base.model.dt!r} s differs from the apparatus's "
                             f"{apparatus.timing.dt!r} s")
    start_report = robustness(base, apparatus, check_payloads, uncertainty=unc, sigma_min=st.sigma_min,
                              n_modes=n_modes)
    if payload_hz is None:
        dm0 = disk_margins_at_input(base, apparatus, payload, n_modes=n_modes)[0]
        rms0 = noise_torque_rms(base, apparatus, payload, n_modes=n_modes)
    else:
        dm0, rms0 = bank_bounds(apparatus, n_modes=n_modes)
    dm_min = st.min_disk_margin if st.min_disk_margin is not None else dm0
    rms_max = st.max_noise_torque_n_m if st.max_noise_torque_n_m is not None else rms0
    if not (math.isfinite(dm_min) and dm_min > 0 and math.isfinite(rms_max)):
        dm_min, rms_max = (dm_min if math.isfinite(dm_min) and dm_min > 0 else 0.3,
                           rms_max if math.isfinite(rms_max) else 1.0)
    obj0 = swing_decay_rate(base, apparatus, payload, n_modes)
    if payload_hz is None and start_report.passed and _accept_start(start_report, dm_min, rms_max):
        # the nominal's job is to hold on the set; its swing damping is the bank's reference, not an objective
        slack, worst_pt = worst_case_search(base, apparatus, payload, unc, settings=st,
                                            n_starts=st.worst_case_starts, n_modes=n_modes)
        if slack > 0:
            line = f"{name}: the LQG start passes the set (worst-case slack {slack:+.3f}/s); kept untuned"
            say(line)
            return SynthesisResult(design=base, start=base, payload=payload, report=start_report,
                                   start_report=start_report, objective=obj0, start_objective=obj0, worst_case=(),
                                   worst_case_margin=float(slack), seconds=time.perf_counter() - t0, log=(line,))
    family = _Family(base)
    points = _tuning_points(apparatus, unc)
    found: list[dict] = []
    theta = np.zeros(family.p0.size)
    log = []
    label = f"{name} (synthesised)"
    best_design, slack = base, -math.inf

    def failures_of(design: LQGDesign) -> tuple[RobustnessReport, list[str]]:
        rep = robustness(design, apparatus, check_payloads, uncertainty=unc, sigma_min=st.sigma_min,
                         n_modes=n_modes)
        out = list(rep.failures)
        if rep.passed:
            if rep.disk_margin < dm_min * (1 - 1e-6):
                out.append(f"disk margin {rep.disk_margin:.3f} below the bound {dm_min:.3f}")
            if rep.torque_rms_n_m > rms_max * (1 + 1e-6):
                out.append(f"noise torque {rep.torque_rms_n_m:.4g} N·m above the bound {rms_max:.4g} N·m")
            if np.max(np.abs(np.linalg.eigvals(controller_statespace(design)[0]))) >= 1.0:
                out.append("the controller itself is unstable")
        return rep, out

    for attempt in range(2):
        for rnd in range(st.worst_case_rounds + 1):
            problem = _Problem(family, apparatus, payload, points + found, st, dm_min, rms_max, n_modes,
                               extra_payloads=check_payloads[1:])
            res = bfgs_weak_wolfe(problem.evaluate, theta, max_iter=st.max_iter)
            x = res.x
            _, obj, cons = problem.evaluate(x, detail=True)
            viol = max(c[0] for c in cons)
            design = family.design(x, label)
            slack, worst_pt = worst_case_search(design, apparatus, payload, unc, settings=st,
                                                n_starts=st.worst_case_starts, n_modes=n_modes)
            line = (f"{name}: round {rnd + 1}: F {res.f:+.4f}, branch/loop decay {-obj:.3f}/s "
                    f"(start {obj0:.3f}), worst violation {viol:+.4f} on {len(problem.plants)} plants "
                    f"({res.n_iter} iterations, {res.n_eval} evaluations; {res.message}); "
                    f"worst-case slack {slack:+.3f}/s at {_point_text(worst_pt)}")
            log.append(line)
            say(line)
            theta = x
            if viol <= 1e-3 and slack > 0:  # 1e-3/s of the tuning margin; the acceptance is robustness() below
                best_design = design
                break
            best_design = design
            if slack > 0:  # no new plant: another round would solve the same problem again
                break
            found.append(worst_pt)

        report, failures = failures_of(best_design)
        # plants of the whole set that the tuned design fails join the tuning set once (the worst-case search
        # is local: at 2.3 Hz with a 0.3 N·m noise bound it missed a draw where a 19 Hz beam mode decays at
        # 0.975/s)
        bad = sorted((c for c in report.checks if c.spectral_radius >= 1.0 or c.least_sigma > -st.sigma_min),
                     key=lambda c: c.least_sigma, reverse=True)[:4]
        if attempt > 0 or not bad:
            break
        for c in bad:
            if c.point not in found:
                found.append(c.point)
        log.append(f"{name}: the tuned design fails {len(bad)} plant(s) of the set (e.g. "
                   f"{_point_text(bad[0].point)}); they join the tuning set")
        say(log[-1])
    if not failures and slack <= 0:
        failures.append(f"the worst-case search found a failing plant inside the set (slack {slack:+.3f}/s)")
    if failures and start_report.passed and _accept_start(start_report, dm_min, rms_max):
        # the tuned gains fail: back along the segment from the verified start to them, to the largest step
        # that passes (1.4 Hz on R1: the tuning stalled at a saturation radius of 1.0004; 3.59/s against 1.21/s)
        lo, hi = 0.0, 1.0
        for _ in range(st.backtrack_halvings):
            mid = 0.5 * (lo + hi)
            if not failures_of(family.design(mid * theta, label))[1]:
                lo = mid
            else:
                hi = mid
        if lo > 0:
            cand = family.design(lo * theta, label)
            slack_b = worst_case_search(cand, apparatus, payload, unc, settings=st, n_starts=st.worst_case_starts,
                                        n_modes=n_modes)[0]
            if slack_b > 0:
                log.append(f"{name}: the tuned design failed ({'; '.join(failures)}); {lo:.4f} of its step from "
                           f"the start passes (worst-case slack {slack_b:+.3f}/s) and is kept")
                say(log[-1])
                best_design, slack = cand, slack_b
                report, failures = failures_of(cand)
    if failures and start_report.passed and _accept_start(start_report, dm_min, rms_max):
        # the tuned gains failed the whole set: the start is the verified design
        log.append(f"{name}: the tuned design failed ({'; '.join(failures)}); the start passes and is kept")
        say(log[-1])
        best_design, report, failures = base, start_report, []
        slack = worst_case_search(base, apparatus, payload, unc, settings=st, n_starts=st.worst_case_starts,
                                  n_modes=n_modes)[0]
        if slack <= 0:
            failures.append(f"the worst-case search found a failing plant inside the set (slack {slack:+.3f}/s)")
    if failures:
        why = structural_limits(apparatus, unc)
        raise SynthesisError(f"no {name} design passes the uncertainty set: " + "; ".join(failures)
                             + ("; " + "; ".join(why) if why else ""))
    return SynthesisResult(design=best_design, start=base, payload=payload, report=report, start_report=start_report,
                           objective=swing_decay_rate(best_design, apparatus, payload, n_modes), start_objective=obj0,
                           worst_case=tuple(found), worst_case_margin=float(slack),
                           seconds=time.perf_counter() - t0, log=tuple(log))


@functools.lru_cache(maxsize=64)
def _bank_bounds(apparatus: Apparatus, freqs: tuple[float, ...], n_modes: int) -> tuple[float, float]:
    dms, rmss = [], []
    for f in freqs:
        try:
            d = pendulum_design(apparatus, f)
        except (ValueError, np.linalg.LinAlgError):  # a Riccati solution that fails: no design to bound by
            continue
        p = Payload.pendulum(f)
        dms.append(disk_margins_at_input(d, apparatus, p, n_modes=n_modes)[0])
        rmss.append(noise_torque_rms(d, apparatus, p, n_modes=n_modes))
    if not dms:
        raise SynthesisError(f"the 'robust' LQG bank cannot be designed for this apparatus at any of "
                             f"{', '.join(f'{f:g}' for f in freqs)} Hz (the Riccati solutions fail)")
    return float(min(dms)), float(max(rmss))


@single_blas_thread
def bank_bounds(apparatus: Apparatus, frequencies_hz: Sequence[float] | None = None, *,
                n_modes: int = 6) -> tuple[float, float]:
    """(least disk margin, largest noise-driven rms torque N·m) of the 'robust' LQG bank (``pendulum_design``)
    over ``frequencies_hz`` (default ``DEFAULT_GRID_HZ``): the bounds a synthesised bank design must meet by
    default. R1: 0.347 (at 1.3 Hz) and 0.140 N·m (at 2.3 Hz). A frequency whose LQG cannot be designed (its
    Riccati solution fails) is left out; ``SynthesisError`` if every one fails."""
    from .bank import DEFAULT_GRID_HZ

    freqs = tuple(float(f) for f in (DEFAULT_GRID_HZ if frequencies_hz is None else frequencies_hz))
    if not freqs or any(not (math.isfinite(f) and f > 0) for f in freqs):
        raise ParameterError(f"frequencies_hz must be positive frequencies (Hz), got {frequencies_hz!r}")
    return _bank_bounds(apparatus, freqs, int(n_modes))


def _start_or_refuse(make: Callable[[], LQGDesign], name: str) -> LQGDesign:
    """The 'robust' LQG start, or ``SynthesisError`` when its Riccati solutions fail for this apparatus."""
    try:
        return make()
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise SynthesisError(f"the {name} LQG start (the 'robust' recipe) cannot be designed for this apparatus: "
                             f"its Riccati solution failed ({str(exc).splitlines()[0][:120]})") from None


def _accept_start(report: RobustnessReport, dm_min: float, rms_max: float) -> bool:
    return report.disk_margin >= dm_min * (1 - 1e-6) and report.torque_rms_n_m <= rms_max * (1 + 1e-6)



def _knot(args):
    apparatus, uncertainty, f, settings, n_modes = args
    try:
        return f, synthesize(apparatus, uncertainty, payload_hz=f, settings=settings, n_modes=n_modes), None
    except SynthesisError as exc:
        return f, None, str(exc)


def synthesize_bank(apparatus: Apparatus, uncertainty: UncertaintySet | None = None,
                    frequencies_hz: Sequence[float] | None = None, *, settings: SynthesisSettings | None = None,
                    n_modes: int = 6, jobs: int = 1,
                    progress: Callable[[int, int, str], None] | None = None) -> tuple[SynthesisResult, ...]:
    """``synthesize`` at every knot of a bank, in ``jobs`` processes; results in increasing frequency.

    Parameters
    ----------
    frequencies_hz : sequence of float, optional
        The knots (default ``flexarm.control.bank.DEFAULT_GRID_HZ``, 1.2–2.5 Hz every 0.1 Hz).
    jobs : int, default 1
        Worker processes (each with one BLAS thread).
    progress : callable (done, total, line), optional
        Called as each knot finishes.

    Raises
    ------
    SynthesisError
        Some knot has no design that passes: every such knot's reason, one per line.
    """
    from .bank import DEFAULT_GRID_HZ

    freqs = [float(f) for f in (DEFAULT_GRID_HZ if frequencies_hz is None else frequencies_hz)]
    if not freqs or any(not (math.isfinite(f) and f > 0) for f in freqs):
        raise ParameterError(f"frequencies_hz must be positive frequencies (Hz), got {frequencies_hz!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ParameterError(f"jobs must be a positive integer, got {jobs!r}")
    for f in freqs:
        apparatus.pendulum_length_for(f)
    tasks = [(apparatus, uncertainty, f, settings, n_modes) for f in freqs]
    done: dict[float, SynthesisResult] = {}
    errors: dict[float, str] = {}

    def collect(item):
        f, res, err = item
        if res is not None:
            done[f] = res
            line = f"{f:g} Hz: decay {res.start_objective:.2f} -> {res.objective:.2f}/s in {res.seconds:.0f} s"
        else:
            errors[f] = err
            line = f"{f:g} Hz: refused"
        if progress is not None:
            progress(len(done) + len(errors), len(freqs), line)

    if jobs == 1:
        for t in tasks:
            collect(_knot(t))
    else:
        import concurrent.futures
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
            for item in pool.map(_knot, tasks):
                collect(item)
    if errors:
        raise SynthesisError("\n".join(errors[f] for f in sorted(errors)))
    return tuple(done[f] for f in sorted(done))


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
