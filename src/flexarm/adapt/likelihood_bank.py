"""A likelihood bank over the payload and the arm: Kalman predictors on a grid, the log-likelihood per node.

The model of each node p = (f, e_EI, e_pad, e_hub) is the known-arm linearisation of
``flexarm.plant.arm_model.ArmModel`` (the payload estimate's model (1), a free pendulum floating at f, the
relative errors of beam stiffness, pad mass and hub inertia), with the applied torque as the known input and
a Gaussian state-space noise model

    x_{k+1} = A(p) x_k + B(p) u_k + w_k,    w_k ~ N(0, Q(p)),    y_k = C x_k + v_k,   v_k ~ N(0, R)   (1)
    x_0 ~ N(0, P_0(p))

R = diag(σ²) the sensor noise (encoder quantum/√12, the vision noise), Q the process noise of generalised
forces held over a period (hub torque, beam, pendulum: a modelling allowance for what the linear node does
not represent, ``process_noise``), P_0 a broad prior on the state at the record's first sample (the state
that the excitation left: ``prior``). Conditioned on the applied torque, the likelihood does not depend on the
control law (a saturated transient is data like any other): the feedback only makes u a function of past y.

The exact log-likelihood of (1) is the Kalman predictor's innovation sum (the prediction-error
decomposition)

    ℓ(p) = −½ Σ_k [ e_kᵀ S_k⁻¹ e_k + log det S_k + m_k log 2π ],   e_k = y_k − C x̂_{k|k−1}        (2)

and its gains K_k and innovation covariances S_k do not depend on the data: they are precomputed per node
for the first ``n_transient`` samples (the Riccati recursion from P_0) and are the steady state (the DARE)
after that (an approximation only where the recursion has not converged). The data step per node is then
x̂ ← A x̂ + B u + K_k e (a compiled loop over the nodes, ``_bank_step``). A sample with a lost vision frame
uses the hub row alone (m_k = 1, gain K_k S_k e₁ / S_k,11); the gains after it are not re-derived (they
assume the frame arrived), a small loss of efficiency, not a bias.

Whitening: e_k S_k^{-1/2} is white under (1), so Σ e_kᵀ S_k⁻¹ e_k ~ χ²(Σ m_k): the bank's own test of the
model (``BankEstimate.reduced_chi2``, ≈ 1 when the node's model explains the record).

Refinement: the grid is a product of a frequency axis and a small arm design (the centre and the faces of
the ±``arm_step`` cube by default, 1 + 6 nodes; a full 3³ factorial with ``arm_design="factorial"``; the
nominal arm alone with ``"nominal"``). ``BankRun.grid_estimate`` fits a quadratic in (f, e) to ℓ around the
best node (no new model). The arm's parameters are identified far more sharply than any affordable node
spacing (σ ≈ 0.3–1 % from a 1.5 s record after an impulse, against nodes 10 % apart), so ``BankRun.estimate``
goes on from the best node by Gauss–Newton in (f, e_EI, e_pad, e_hub) on the stored record: each evaluation
builds the node model at p and its own Riccati gains (ℓ is then the exact log-likelihood of (1) at p), with
the sensitivities ∂x̂/∂p run beside the predictor (``_gn_pass``), a Gaussian prior on e (σ = ``arm_prior``,
the size of the set of arms considered) and step halving. Its information matrix (prior included) gives the
Cramér–Rao covariance, σ_f being the marginal σ with the arm's parameters as nuisance.

Not modelled: the pendulum's large-swing terms (the node is linear: swings of tens of degrees bias f low and
raise χ²) and a vision latency other than the apparatus's (a truth with 2 frames against a 1-frame bank
gives χ² 3–20). Cost and accuracy: ``benchmarks/likelihood_bank_cost.py``, ``benchmarks/bank_vs_estimator.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import scipy.linalg

from .._threads import single_blas_thread
from ..errors import DataError, ParameterError
from ..params import Apparatus
from ..plant.arm_model import ArmModel

__all__ = ["ARM_PARAMETERS", "BankEstimate", "BankEstimator", "BankRun", "LikelihoodBank"]

ARM_PARAMETERS = ("ei", "pad_mass", "hub_inertia")
"""The arm's uncertain parameters of a node: relative errors of beam stiffness EI, pad mass and hub inertia."""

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


def _arm_design(kind: str, step: float) -> np.ndarray:
    if kind == "faces":
        pts = [(0.0, 0.0, 0.0)]
        for i in range(3):
            for s in (-1.0, 1.0):
                e = [0.0, 0.0, 0.0]
                e[i] = s * step
                pts.append(tuple(e))
        return np.array(pts)
    if kind == "factorial":
        g = (-step, 0.0, step)
        return np.array([(a, b, c) for a in g for b in g for c in g])
    if kind == "nominal":
        return np.zeros((1, 3))
    raise ParameterError(f"arm_design must be 'faces', 'factorial' or 'nominal', got {kind!r}")


class LikelihoodBank:
    """Kalman predictors of the known arm on a grid of payload frequency × arm errors (module docstring).

    Parameters
    ----------
    apparatus : Apparatus
        The nominal arm (sensor noise and vision latency from ``apparatus.sensors``).
    frequencies_hz : array_like, optional
        The frequency axis (Hz, increasing); default ``n_frequencies`` points evenly over ``band_hz``.
    band_hz : (float, float)
        Default (1.0, 3.0) clipped to the lengths the pendulum geometry allows.
    n_frequencies : int
        Points of the default axis (41 over 1–3 Hz: 0.05 Hz apart).
    arm_design : {'faces', 'factorial', 'nominal'}
        The arm nodes at each frequency: the centre and the 6 face centres of the ±``arm_step`` cube, the 27
        points of the 3³ factorial, or the nominal arm alone (f only).
    arm_step : float
        Relative step of the arm nodes (0.1: ±10 %).
    arm_prior : float
        σ of the Gaussian prior on each relative arm error in the refinement (the set's size).
    process_noise : (float, float, float)
        σ of generalised forces held over each period: hub torque (N·m), each beam mode's force (the modal
        coordinate's units), pendulum moment (N·m).
    noise : (float, float, float), optional
        Sensor σ [hub angle (rad), payload position (m), yaw (rad)]; default from ``apparatus.sensors``.
    prior : (float, float, float, float), optional
        σ of the initial state: hub angle (rad), hub rate (rad/s), pendulum angle (rad), pendulum rate
        (rad/s); the beam's modal states get the σ that moves the payload by 2 cm (and that at the mode's
        frequency for the rates), the vision delay chain 5 cm and 0.3 rad.
    n_transient : int
        Samples with precomputed time-varying gains; after them the steady-state (DARE) gains.
    n_modes : int
        Beam modes of the model.
    """

    def __init__(self, apparatus: Apparatus, *, frequencies_hz=None, band_hz: tuple[float, float] | None = None,
                 n_frequencies: int = 41, arm_design: str = "faces", arm_step: float = 0.1,
                 arm_prior: float = 0.1, process_noise: tuple[float, float, float] = (2e-3, 1e-4, 1e-4),
                 noise: tuple[float, float, float] | None = None,
                 prior: tuple[float, float, float, float] = (0.5, 3.0, 0.6, 10.0), n_transient: int = 120,
                 n_modes: int = 4) -> None:
        if not isinstance(apparatus, Apparatus):
            raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
        self.apparatus = apparatus
        self.model = ArmModel(apparatus, n_modes=n_modes)
        if frequencies_hz is None:
            if band_hz is None:
                geo = (apparatus.floating_frequency_for(apparatus.pendulum.pivot_height_m),
                       apparatus.floating_frequency_for(apparatus.pendulum.min_length_m))
                band_hz = (max(1.0, geo[0] * 1.0001), min(3.0, geo[1]))
            lo, hi = (float(v) for v in band_hz)
            if not (0 < lo < hi) or not (math.isfinite(lo) and math.isfinite(hi)):
                raise ParameterError(f"band_hz must be (f_lo, f_hi) with 0 < f_lo < f_hi, got {band_hz!r}")
            if isinstance(n_frequencies, bool) or not isinstance(n_frequencies, int) or n_frequencies < 3:
                raise ParameterError(f"n_frequencies must be an integer >= 3, got {n_frequencies!r}")
            freqs = np.linspace(lo, hi, n_frequencies)
        else:
            freqs = np.asarray(frequencies_hz, dtype=float)
            if freqs.ndim != 1 or freqs.size < 3 or not np.all(np.isfinite(freqs)) or not np.all(freqs > 0) \
                    or not np.all(np.diff(freqs) > 0):
                raise ParameterError("frequencies_hz must be >= 3 increasing positive frequencies (Hz), got "
                                     f"{frequencies_hz!r}")
        for name, v in (("arm_step", arm_step), ("arm_prior", arm_prior)):
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and 0 < v < 1):
                raise ParameterError(f"{name} must be a relative error in (0, 1), got {v!r}")
        self.arm_step = float(arm_step)
        self.arm_prior = float(arm_prior)
        self.arm_design = arm_design
        self.frequencies_hz = freqs
        self.arm_nodes = _arm_design(arm_design, self.arm_step)
        s = apparatus.sensors
        default = (2.0 * math.pi / s.encoder_counts_per_rev / math.sqrt(12.0), s.vision_position_noise_m,
                   s.vision_yaw_noise_rad)
        sig = np.asarray(default if noise is None else noise, dtype=float)
        if sig.shape != (3,) or not np.all(np.isfinite(sig)) or not np.all(sig > 0):
            raise ParameterError(f"noise must be three positive standard deviations, got {noise!r}")
        self.noise = tuple(float(v) for v in sig)
        pn = np.asarray(process_noise, dtype=float)
        if pn.shape != (3,) or not np.all(np.isfinite(pn)) or not np.all(pn >= 0):
            raise ParameterError(f"process_noise must be three non-negative σ (hub, beam, pendulum), got "
                                 f"{process_noise!r}")
        self.process_noise = tuple(float(v) for v in pn)
        pr = np.asarray(prior, dtype=float)
        if pr.shape != (4,) or not np.all(np.isfinite(pr)) or not np.all(pr > 0):
            raise ParameterError(f"prior must be four positive σ (hub angle, hub rate, pendulum angle, "
                                 f"pendulum rate), got {prior!r}")
        self.prior = tuple(float(v) for v in pr)
        a0, _, c0, g0, g1 = self.model.discrete(float(freqs[0]))
        self._a_template = a0.copy()
        self._a_template[: 2 * self.model.n_q, : 2 * self.model.n_q] = 0.0
        self._c_full, self._g0, self._g1 = c0, g0, g1
        if isinstance(n_transient, bool) or not isinstance(n_transient, int) or n_transient < 1:
            raise ParameterError(f"n_transient must be a positive integer, got {n_transient!r}")
        self.n_transient = n_transient
        self._build()

    # -- precomputation ----------------------------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return self.frequencies_hz.size * self.arm_nodes.shape[0]

    @property
    def n_arm(self) -> int:
        return self.arm_nodes.shape[0]

    def node(self, i_f: int, i_arm: int) -> int:
        """Flat index of the node at frequency index ``i_f`` and arm index ``i_arm``."""
        return i_f * self.n_arm + i_arm

    def node_parameters(self, index: int) -> tuple[float, float, float, float]:
        i_f, i_a = divmod(index, self.n_arm)
        e = self.arm_nodes[i_a]
        return (float(self.frequencies_hz[i_f]), float(e[0]), float(e[1]), float(e[2]))

    def node_model(self, frequency_hz: float, arm: tuple[float, float, float] = (0.0, 0.0, 0.0)):
        """(A, B, C, Q, R, P_0) of model (1) at one node."""
        m = self.model
        a, b = self.discrete(frequency_hz, arm)
        c, g0, g1 = self._c_full, self._g0, self._g1
        nq = m.n_q
        force = g0 + g1                                     # a generalised force held over the period
        sig = np.full(nq, self.process_noise[1])
        sig[0] = self.process_noise[0]
        sig[-1] = self.process_noise[2]
        q = (force * sig**2) @ force.T
        r = np.diag(np.square(self.noise))
        so = m.second_order(float(frequency_hz), tuple(float(v) for v in arm))
        p_hub, p_rate, p_phi, p_phid = self.prior
        std = np.zeros(a.shape[0])
        std[0], std[nq] = p_hub, p_rate
        std[nq - 1], std[2 * nq - 1] = p_phi, p_phid
        out = m._out
        for i in range(1, nq - 1):
            gain = abs(out[1, i]) + 1e-12
            w = math.sqrt(max(so["stiffness_beam"][i, i], 1e-12) / so["mass_const"][i, i])
            std[i] = 0.02 / gain
            std[nq + i] = w * 0.02 / gain
        for s in range(m.latency):
            std[2 * nq + 2 * s] = 0.05
            std[2 * nq + 2 * s + 1] = 0.3
        return a, b, c, q, r, np.diag(std**2)

    def discrete(self, frequency_hz: float, arm: tuple[float, float, float] = (0.0, 0.0, 0.0)):
        """(A, B) of ``ArmModel.discrete`` at the node (ZOH torque, the vision delay chain) by a 13 × 13
        Van Loan exponential (the torque input only, none of the generalised-force integrals)."""
        a_c, b_c, _ = self.model.continuous(float(frequency_hz), tuple(float(v) for v in arm))
        n0 = a_c.shape[0]
        aug = np.zeros((n0 + 1, n0 + 1))
        aug[:n0, :n0] = a_c
        aug[:n0, n0] = b_c[:, 0]
        e = scipy.linalg.expm(aug * self.model.dt)
        a = self._a_template.copy()
        a[:n0, :n0] = e[:n0, :n0]
        b = np.zeros(a.shape[0])
        b[:n0] = e[:n0, n0]
        return a, b

    def sensitivity_model(self, p, h: float = 1e-5):
        """(A, B, ∂A/∂p, ∂B/∂p) at p = (f, e_EI, e_pad, e_hub): forward differences, steps h·f and h."""
        a, b = self.discrete(float(p[0]), (float(p[1]), float(p[2]), float(p[3])))
        da = np.empty((4, *a.shape))
        db = np.empty((4, b.size))
        for i in range(4):
            q = np.array(p, dtype=float)
            step = h * q[0] if i == 0 else h
            q[i] += step
            a2, b2 = self.discrete(float(q[0]), (float(q[1]), float(q[2]), float(q[3])))
            da[i] = (a2 - a) / step
            db[i] = (b2 - b) / step
        return a, b, da, db

    def transient_gains(self, a, b, c, q, r, p0, n_steps: int | None = None):
        """(K_k, S_k⁻¹, log det S_k, hub-row gain, S_k,11) for k = 0 … n_transient (the last: steady state) of the
        node model (A, B, C, Q, R, P_0) (``node_model``; B unused). With ``n_steps`` <= n_transient only the
        first ``n_steps`` are computed (a record of that length needs no more; the rest are NaN)."""
        n_t, nx = self.n_transient, a.shape[0]
        n = n_t if n_steps is None else min(int(n_steps), n_t)
        out = (np.full((n_t + 1, nx, 3), np.nan), np.full((n_t + 1, 3, 3), np.nan), np.full(n_t + 1, np.nan),
               np.full((n_t + 1, nx), np.nan), np.full(n_t + 1, np.nan))
        _riccati(a, c, q, r, p0.copy(), n, *out)
        if n < n_t:
            return out
        ps = _dare(a, c, q, r)
        s = c @ ps @ c.T + r
        apc = a @ ps @ c.T
        out[0][n_t] = apc @ np.linalg.inv(s)
        out[1][n_t] = np.linalg.inv(s)
        out[2][n_t] = float(np.linalg.slogdet(s)[1])
        out[3][n_t] = apc[:, 0] / s[0, 0]
        out[4][n_t] = s[0, 0]
        return out

    @single_blas_thread
    def _build(self) -> None:
        n_nodes, n_t = self.n_nodes, self.n_transient
        nx = self.model.n_states
        self._a = np.empty((n_nodes, nx, nx))
        self._b = np.empty((n_nodes, nx))
        self._gains = np.empty((n_nodes, n_t + 1, nx, 3))
        self._s_inv = np.empty((n_nodes, n_t + 1, 3, 3))
        self._log_det = np.empty((n_nodes, n_t + 1))
        self._hub_gain = np.empty((n_nodes, n_t + 1, nx))
        self._hub_s = np.empty((n_nodes, n_t + 1))
        c = None
        for idx in range(n_nodes):
            f, *arm = self.node_parameters(idx)
            a, b, c, q, r, p = self.node_model(f, tuple(arm))
            self._a[idx], self._b[idx] = a, b
            p = _riccati(a, c, q, r, p, n_t, self._gains[idx], self._s_inv[idx], self._log_det[idx],
                         self._hub_gain[idx], self._hub_s[idx])
            ps = _dare(a, c, q, r)
            self._store(idx, n_t, a, c, ps, r)
        self._c = np.ascontiguousarray(c)

    def _store(self, idx, k, a, c, p, r) -> None:
        s = c @ p @ c.T + r
        s_inv = np.linalg.inv(s)
        apc = a @ p @ c.T
        self._gains[idx, k] = apc @ s_inv
        self._s_inv[idx, k] = s_inv
        self._log_det[idx, k] = float(np.linalg.slogdet(s)[1])
        self._hub_gain[idx, k] = apc[:, 0] / s[0, 0]
        self._hub_s[idx, k] = s[0, 0]

    # -- data --------------------------------------------------------------------------------------------------
    def start(self, nodes=None) -> BankRun:
        """A run of the bank from the record's first sample (``BankRun.push`` each sample)."""
        return BankRun(self, nodes)

    def log_likelihood(self, y, u, nodes=None) -> np.ndarray:
        """ℓ of eq. (2) at every node (or at ``nodes``, flat indices; the others NaN) for the record (y, u)."""
        run = self.start(nodes)
        run.extend(y, u)
        out = np.full(self.n_nodes, np.nan)
        out[run.nodes] = run.ll[run.nodes]
        return out

    def estimate(self, y, u) -> BankEstimate:
        """Run every node over (y, u) and refine (``BankRun.estimate``)."""
        run = self.start()
        run.extend(y, u)
        return run.estimate()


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
        y = np.asarray(y, dtype=float)
        u = np.asarray(u, dtype=float)
        if y.ndim != 2 or y.shape[1] != 3:
            raise DataError(f"y must have shape (n, 3) [hub angle, payload position, yaw], got {y.shape}")
        if u.shape != (y.shape[0],):
            raise DataError(f"u must have shape ({y.shape[0]},) like y's rows, got {u.shape}")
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


def _bank_for(apparatus: Apparatus) -> LikelihoodBank:
    """One default bank per apparatus per process (its build is seconds of CPU)."""
    bank = _BANKS.get(apparatus)
    if bank is None:
        bank = _BANKS[apparatus] = LikelihoodBank(apparatus)
    return bank


_BANKS: dict[Apparatus, LikelihoodBank] = {}


class BankEstimator:
    """The bank behind ``PayloadEstimator``'s interface (``start`` → ``EstimateJob``, ``dt``), for the estimate
    room (``flexarm.adapt.payload_fit``, ``EstimateSettings.estimator = "bank"``).

    A cold job pushes the record through every node (one work unit per 15 samples), then searches; a warm
    one (``start_hz`` given, after an estimate that converged) starts Gauss–Newton at (``start_hz``, the last
    converged arm) without the grid. Work units are model evaluations (2–3 ms of CPU each with their
    Riccati gains: more than one of ``PayloadEstimator``'s). The result is a ``PayloadEstimate`` with
    ``names`` (frequency_hz, ei, pad_mass, hub_inertia), ``n_parameters`` 4 and no swing amplitude (NaN).

    Parameters
    ----------
    apparatus : Apparatus
    bank : LikelihoodBank, optional
        Default: one ``LikelihoodBank(apparatus)`` per apparatus, built once per process.
    latencies : tuple of int, optional
        Vision latencies (frames) to consider: one default bank each; a cold job runs the record through all
        and searches in the one whose best node has the highest ℓ (``latency_frames``: the latest choice;
        warm jobs stay in it).
    """

    names = ("frequency_hz", *ARM_PARAMETERS)

    def __init__(self, apparatus: Apparatus, bank: LikelihoodBank | None = None, *,
                 latencies: tuple[int, ...] | None = None) -> None:
        if bank is not None and not isinstance(bank, LikelihoodBank):
            raise ParameterError(f"bank must be a LikelihoodBank, got {type(bank).__name__}")
        if latencies is None:
            self.banks = [_bank_for(apparatus) if bank is None else bank]
        else:
            if bank is not None:
                raise ParameterError("give bank or latencies, not both")
            lat = tuple(latencies)
            if not lat or any(isinstance(v, bool) or not isinstance(v, int) or v < 0 for v in lat) \
                    or len(set(lat)) != len(lat):
                raise ParameterError(f"latencies must be distinct non-negative frame counts, got {latencies!r}")
            self.banks = [_bank_for(apparatus.replace(sensors={"vision_latency_frames": v})) for v in lat]
        self.bank = self.banks[0]
        self.dt = self.bank.model.dt
        self.band_hz = (float(self.bank.frequencies_hz[0]), float(self.bank.frequencies_hz[-1]))
        self._arm: tuple[float, float, float] | None = None
        self.latency_frames = self.bank.model.latency

    def start(self, y, u, *, start_hz: float | None = None):
        from .estimate import EstimateJob

        y = np.array(y, dtype=float)
        u = np.array(u, dtype=float)
        if y.ndim != 2 or y.shape[1] != 3 or u.shape != (y.shape[0],):
            raise DataError(f"y must have shape (n, 3) and u (n,), got {y.shape} and {u.shape}")
        return EstimateJob(self._work(y, u, start_hz))

    def _work(self, y, u, start_hz):
        warm = start_hz is not None and self._arm is not None
        banks = [self.bank] if warm else self.banks
        runs = [b.start(None if not warm else [0]) for b in banks]
        units = 0
        for run in runs:
            for k in range(y.shape[0]):
                run.push(y[k], float(u[k]))
                if not warm and k % 15 == 14:
                    units += 1
                    yield 1
        # the vision latency: the bank whose best node explains the record best (the same data, exact likelihoods)
        i = int(np.argmax([np.max(r.ll[r.nodes]) for r in runs]))
        run = runs[i]
        start = (float(start_hz), *self._arm) if warm else None
        est = yield from run.search(start)
        self.bank = banks[i]
        self.latency_frames = self.bank.model.latency
        if est.converged:
            self._arm = est.arm
        return self._as_payload_estimate(est, run.evaluations + units)

    def _as_payload_estimate(self, est: BankEstimate, evaluations: int):
        from .estimate import PayloadEstimate

        return PayloadEstimate(
            frequency_hz=est.frequency_hz, sigma_hz=est.sigma_hz, log_likelihood=est.log_likelihood, chi2=est.chi2,
            n_residuals=est.n_residuals, n_parameters=est.n_parameters, n_samples=est.n_samples,
            duration_s=est.n_samples * self.dt, band_hz=self.band_hz, at_band_edge=est.at_band_edge,
            converged=est.converged, evaluations=evaluations, names=self.names,
            values=(est.frequency_hz, *est.arm), sigmas=(est.sigma_hz, *est.arm_sigmas),
            pendulum_amplitude_rad=math.nan)
