"""The likelihood bank's grid of node models and its estimate record (``flexarm.adapt.likelihood_bank``, whose
docstring gives the model (1) and the log-likelihood (2)): ``LikelihoodBank`` (the nodes, their precomputed
gains; ``start`` gives a ``BankRun`` over a record)."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from .._threads import single_blas_thread
from ..errors import ParameterError
from ..params import Apparatus
from ..plant.arm_model import ArmModel, sensor_noise
from .bank_kernels import _dare, _riccati
from .bank_run import BankEstimate, BankRun

ARM_PARAMETERS = ("ei", "pad_mass", "hub_inertia")
"""The arm's uncertain parameters of a node: relative errors of beam stiffness EI, pad mass and hub inertia."""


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
        self.noise = sensor_noise(apparatus, noise)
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
