"""The classic adaptive schemes the self-tuning regulator is compared against, as flexarm controllers.

Both follow the controller protocol (``dt``, ``reset()``, ``step(y, r) -> torque``; they pass
``flexarm.control.check_controller``) and the regulator's event conventions: a 'detect' event and a 'swap'
event (each with ``time_s`` and ``identified_frequency_hz``) when they change to a pendulum controller.
Both swap to the controllers of the same ``ControllerBank`` as the regulator, so that only the way the
payload is recognised differs. (The nominal and oracle LQGs, the two non-adaptive references, are
``flexarm.control.LQGController`` with ``nominal_design`` and ``pendulum_design``.)

``RLSSelfTuningRegulator``
    The indirect self-tuning regulator with a recursive-least-squares identifier: the scheme of the
    regulator of ``flexarm.adapt`` (the same prefiltered, decimated, noise-scaled closed-loop signals, a
    disturbance gate of the same kind, the same critical region, ``locus.lookup`` and bank, the same
    persistence rule and a bumpless swap; the settings of its defaults) with the ESPRIT modal tracker
    replaced by an ARX model fitted by exponentially weighted RLS. It is written on the public pieces
    (``PayloadLocus``, ``ControllerBank``, ``LQGController``), not on the regulator's internals.
    References: K. J. Åström and
    B. Wittenmark, "On self tuning regulators", Automatica 9 (1973) 185–199; K. J. Åström and B. Wittenmark,
    *Adaptive Control*, 2nd ed. (Addison-Wesley, 1995), §2.2 (RLS with forgetting) and §3.3 (indirect STR);
    L. Ljung, *System Identification*, 2nd ed. (1999), §11.2 (recursive least squares) and §9.3 (the
    covariance of the estimates).

``MultipleModelController``
    Multiple-model adaptive control: a bank of steady-state Kalman filters, one for the rigid payload and
    one per bank frequency, run in parallel on the measurements and the applied torque; the posterior
    probability of each model is updated from its innovation likelihood (Bayes' rule, the recursion of
    Magill and Lainiotis) with a lower bound so that a model can come back, and the controller of the
    most probable model is used once its probability has stayed above a threshold. References:
    D. T. Magill, "Optimal adaptive estimation of sampled stochastic processes", IEEE TAC 10 (1965)
    434–439; D. G. Lainiotis, "Partitioning: a unifying framework for adaptive systems", Proc. IEEE 64
    (1976) 1126–1143; M. Athans et al., "The stochastic control of the F-8C aircraft using a
    multiple model adaptive control (MMAC) method", IEEE TAC 22 (1977) 768–780.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..adapt.frontend import SosFilter as _SosFilter
from ..adapt.gate import InnovationGate
from ..adapt.handover import transfer_estimate as _transfer_estimate
from ..control.bank import ControllerBank
from ..control.controller import LQGController, SwitchingController, TorqueBlend
from ..control.design import EstimatorNoise, LQGDesign, RegulatorWeights, design_lqg, design_model, nominal_design
from ..errors import ParameterError
from ..params import Apparatus, Payload
from ..poles import damping_ratio, s_from_z

__all__ = ["ArxFit", "ArxTracker", "FilterBank", "MultipleModelController", "RLSSelfTuningRegulator", "RLSSettings",
           "multiple_model_filters"]


# -- the RLS identifier ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ArxFit:
    """The poles of one ARX estimate, in the form the regulator's decision rule reads.

    Attributes
    ----------
    s : ndarray, shape (k,), complex
        Continuous poles ln(z) / dt (rad/s), Im s >= 0.
    damping : ndarray, shape (k,)
    snr : ndarray, shape (k,)
        |Im z| / sd(z): the pole's distance from the real axis in standard errors (sd from the RLS
        covariance by first-order perturbation of the roots, dz/da_j = −z^(n−j) / A'(z)).
    near_nyquist, confident : ndarray of bool, shape (k,)
        Damped frequency above 0.9 × Nyquist; ``snr >= 1 & ~near_nyquist``.
    order : int
        The ARX order n_a.
    """

    s: np.ndarray
    damping: np.ndarray
    snr: np.ndarray
    near_nyquist: np.ndarray
    confident: np.ndarray
    order: int


class ArxTracker:
    """Exponentially weighted RLS of an ARX model on one output channel, with the tracker's interface.

    y_k + a_1 y_{k−1} + … + a_na y_{k−na} = b_1 u_{k−1} + … + b_nb u_{k−nb} + e_k

    θ̂_k = θ̂_{k−1} + K_k (y_k − φ_kᵀ θ̂_{k−1}),  K_k = P_{k−1} φ_k / (λ + φ_kᵀ P_{k−1} φ_k),
    P_k = (P_{k−1} − K_k φ_kᵀ P_{k−1}) / λ                                   (Åström & Wittenmark eq. 2.21)

    A sample with a NaN (a dropped frame, or a sample the disturbance gate withholds) stops the updates
    until ``na`` (and ``nb``) clean samples have refilled the regressor. Every ``every`` updates after the
    first ``1 / (1 − λ)`` (the memory, ``window``), the poles are returned as an ``ArxFit``.

    Parameters
    ----------
    dt : float
        Sample period of the data (s).
    na, nb : int
        Orders of the output and input polynomials (nb = 0 for output-only data).
    channel : int
        Which output channel is modelled.
    forgetting : float
        λ in (0, 1).
    every : int
    """

    def __init__(self, *, dt: float, na: int = 8, nb: int = 4, channel: int = 1, forgetting: float = 0.985,
                 every: int = 2, p0: float = 1e3) -> None:
        if not 0 < forgetting < 1:
            raise ParameterError(f"forgetting must be in (0, 1), got {forgetting!r}")
        if na < 2 or nb < 0:
            raise ParameterError(f"need na >= 2 and nb >= 0, got na={na!r}, nb={nb!r}")
        self.dt, self.na, self.nb, self.channel = float(dt), int(na), int(nb), int(channel)
        self.lam, self.every, self.p0 = float(forgetting), int(every), float(p0)
        self.window = round(1.0 / (1.0 - self.lam))
        self.reset()

    def reset(self) -> None:
        n = self.na + self.nb
        self.theta = np.zeros(n)
        self.P = self.p0 * np.eye(n)
        self.sigma2 = 1.0
        self._y: deque[float] = deque(maxlen=self.na)
        self._u: deque[float] = deque(maxlen=max(1, self.nb))
        self._updates = 0

    def update(self, y: np.ndarray, u: np.ndarray | None = None) -> ArxFit | None:
        yk = float(y[self.channel])
        uk = float(u[0]) if (u is not None and self.nb) else 0.0
        if not (math.isfinite(yk) and math.isfinite(uk)):
            self._y.clear()
            self._u.clear()
            return None
        fit = None
        if len(self._y) == self.na and (self.nb == 0 or len(self._u) == self.nb):
            phi = np.concatenate([-np.array(self._y)[::-1], np.array(self._u)[::-1][: self.nb]])
            p_phi = self.P @ phi
            gain = p_phi / (self.lam + phi @ p_phi)
            err = yk - phi @ self.theta
            self.theta = self.theta + gain * err
            self.P = (self.P - np.outer(gain, p_phi)) / self.lam
            self.P = 0.5 * (self.P + self.P.T)
            self.sigma2 = self.lam * self.sigma2 + (1 - self.lam) * err * err
            self._updates += 1
            if self._updates >= self.window and self._updates % self.every == 0:
                fit = self._fit()
        self._y.append(yk)
        if self.nb:
            self._u.append(uk)
        return fit

    def _fit(self) -> ArxFit:
        a = self.theta[: self.na]
        z = np.roots(np.concatenate([[1.0], a]))
        # dz_i/da_j = −z_i^(na−j) / A'(z_i), j = 1..na;  Var z ≈ g Σ_a gᴴ with Σ_a = σ² P_aa (Ljung §9.3)
        dpoly = np.polyder(np.concatenate([[1.0], a]))
        g = -(z[:, None] ** np.arange(self.na - 1, -1, -1)[None, :]) / np.polyval(dpoly, z)[:, None]
        cov = self.sigma2 * self.P[: self.na, : self.na]
        var = np.real(np.einsum("ij,jk,ik->i", g, cov, g.conj()))
        keep = z.imag >= 0
        z, var = z[keep], var[keep]
        with np.errstate(divide="ignore"):
            s = s_from_z(z, self.dt)
        mag = np.abs(s)
        damping = np.where(mag > 0, -s.real / np.where(mag > 0, mag, 1.0), 1.0)
        snr = np.abs(z.imag) / np.sqrt(np.maximum(var, 1e-300))
        near = np.abs(np.angle(z)) >= 0.9 * np.pi
        return ArxFit(s=s, damping=damping, snr=snr, near_nyquist=near, confident=(snr >= 1) & ~near, order=self.na)


@dataclass(frozen=True)
class RLSSettings:
    """Tuning of ``RLSSelfTuningRegulator``. The signal path and the decision rule have the values of the
    ESPRIT regulator's defaults (``flexarm.adapt.RegulatorSettings``); the identifier's are its own.

    Attributes
    ----------
    decimation, prefilter_hz, prefilter_order, noise_scale, use_reference_input :
        The identification signals: tracking errors scaled by the sensor noise, the shaped reference as
        input, a causal Butterworth low-pass and decimation (to 20 Hz).
    disturbance_gate, gate_hold_s, innovation_time_constant_s :
        Samples whose innovation exceeds ``disturbance_gate`` running standard deviations (and the next
        ``gate_hold_s``) are withheld from the identifier (unmeasured impulses, the release).
    gate_max_s, gate_saturation :
        As in ``RegulatorSettings``: one closure of the gate lasts at most ``gate_max_s``; samples at the
        torque limit (and ``gate_hold_s`` after) are withheld too.
    na, nb, channel, forgetting, every :
        The ``ArxTracker``.
    min_snr : float
        Smallest ``ArxFit.snr`` of a candidate pole (its distance from the real axis in standard errors).
    confirmations, confirm_tolerance :
        Consecutive estimates showing a candidate in the critical region, within this relative frequency
        spread, before it is believed.
    blend_samples : int
        Torque blend from the old controller to the new one.
    """

    decimation: int = 3
    prefilter_hz: float = 5.0
    prefilter_order: int = 4
    noise_scale: tuple[float, float, float] = (2e-4, 5e-4, 5e-3)
    use_reference_input: bool = True
    disturbance_gate: float = 6.0
    gate_hold_s: float = 0.15
    gate_max_s: float | None = 0.3
    gate_saturation: bool = True
    innovation_time_constant_s: float = 3.0
    na: int = 8
    nb: int = 4
    channel: int = 1
    forgetting: float = 0.985
    every: int = 2
    min_snr: float = 4.0
    confirmations: int = 6
    confirm_tolerance: float = 0.03
    blend_samples: int = 5


class RLSSelfTuningRegulator(SwitchingController):
    """Indirect self-tuning regulator with an RLS/ARX identifier (see the module docstring).

    The nominal LQG runs; the closed-loop tracking errors (scaled by the sensor noise), with the shaped
    slew reference as the input, are low-passed and decimated, gated against unmeasured disturbances and
    fed to an ``ArxTracker``; a pole of the ARX estimate in the critical region of ``locus`` with
    ``snr >= min_snr``, in ``confirmations`` consecutive estimates at a consistent frequency, is looked up
    (``locus.lookup``) to a floating frequency and the nearest bank controller is swapped in (estimate
    mapped through the physical coordinates, slew continued, torque blended). After the swap it latches.
    Events: 'disturbance' (gate), 'detect' and 'swap' with ``time_s`` and ``identified_frequency_hz``.

    Parameters
    ----------
    apparatus : Apparatus
        The arm the controllers are designed for.
    locus : PayloadLocus, optional
        Default ``flexarm.adapt.payload_locus(apparatus)``.
    bank : ControllerBank, optional
    nominal : LQGDesign, optional
    settings : RLSSettings, optional
    slew_duration_s : float
    name : str
    """

    def __init__(self, apparatus: Apparatus, *, locus=None, bank: ControllerBank | None = None,
                 nominal: LQGDesign | None = None, settings: RLSSettings | None = None, slew_duration_s: float = 3.0,
                 name: str = "rls-str") -> None:
        import scipy.signal

        from ..adapt import payload_locus

        if not isinstance(apparatus, Apparatus):
            raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
        self.apparatus = apparatus
        self.settings = st = RLSSettings() if settings is None else settings
        self.nominal_design = nominal_design(apparatus) if nominal is None else nominal
        self.locus = payload_locus(apparatus, design=self.nominal_design) if locus is None else locus
        self.bank = ControllerBank(apparatus) if bank is None else bank
        self.name = name
        self.dt = apparatus.timing.dt
        self.torque_limit = apparatus.hub.torque_limit_n_m
        self.slew_duration_s = float(slew_duration_s)
        self._id_dt = self.dt * st.decimation
        self._n_in = 1 if st.use_reference_input else 0
        self._tracker = ArxTracker(dt=self._id_dt, na=st.na, nb=st.nb if self._n_in else 0, channel=st.channel,
                                   forgetting=st.forgetting, every=st.every)
        sos = scipy.signal.butter(st.prefilter_order, st.prefilter_hz, fs=1.0 / self.dt, output="sos")
        self._filter = _SosFilter(sos, 3 + self._n_in)
        self._scale = 1.0 / np.asarray(st.noise_scale, dtype=float)
        r_c = apparatus.hub.radius_m + apparatus.beam.length_m + apparatus.pad.cg_offset_m
        self._ref_gain = np.array([1.0, r_c, 1.0])
        self._disturbance_gate = InnovationGate(dt=self.dt, gate=st.disturbance_gate, hold_s=st.gate_hold_s,
                                                time_constant_s=st.innovation_time_constant_s,
                                                max_s=st.gate_max_s)
        self.reset()

    def reset(self) -> None:
        self._active = LQGController(self.nominal_design, torque_limit=self.torque_limit,
                                     slew_duration_s=self.slew_duration_s, name="nominal")
        self._blend = TorqueBlend()
        self._tracker.reset()
        self._filter.reset()
        self._k = 0
        self._candidates: list[complex] = []
        self._disturbance_gate.reset()
        self.events: list[dict] = []
        self._undrained = 0
        self.history: list[ArxFit] = []
        self.swapped_frequency_hz: float | None = None

    def step(self, y: np.ndarray, r: float = 0.0) -> float:
        y, u = self._active_torque(y, r)
        if self.settings.gate_saturation:
            self._disturbance_gate.saturated(u, self.torque_limit, (self._k + 1) * self.dt)
        if self.swapped_frequency_hz is None:  # latch: identify only until the swap
            self._identify(y, self._active.reference)
        self._k += 1
        return float(u)

    def _identify(self, y: np.ndarray, reference: float) -> None:
        st = self.settings
        gated = self._disturbance_gate.check(self._active.last_innovation, self._k * self.dt, self.events)
        e = (y - self._ref_gain * reference) * self._scale
        x = np.append(e, reference * self._scale[0]) if self._n_in else e
        on_sample = self._k % st.decimation == 0
        missing = np.full(3 + self._n_in, np.nan)
        if not np.all(np.isfinite(x)):
            if on_sample:
                self._feed(missing)
            return
        xf = self._filter(x)
        if on_sample:
            self._feed(missing if gated else xf)

    def _feed(self, x: np.ndarray) -> None:
        fit = self._tracker.update(x[:3], x[3:] if self._n_in else None)
        if fit is None:
            return
        self.history.append(fit)
        st = self.settings
        hits = np.nonzero(self.locus.region.contains(fit.s) & ~fit.near_nyquist & (fit.snr >= st.min_snr))[0]
        if hits.size == 0:
            self._candidates.clear()
            return
        s = complex(fit.s[hits[int(np.argmax(fit.snr[hits]))]])
        if self._candidates and abs(s.imag - self._candidates[-1].imag) > st.confirm_tolerance * s.imag:
            self._candidates.clear()
        self._candidates.append(s)
        if len(self._candidates) >= st.confirmations:
            self._swap_to(fit)

    def _swap_to(self, fit: ArxFit) -> None:
        cands = self._candidates[-self.settings.confirmations:]
        s_hat = complex(np.median([c.real for c in cands]), np.median([c.imag for c in cands]))
        t = self._k * self.dt
        f_hat = float(self.locus.lookup(s_hat))
        evidence = {"pole_re": s_hat.real, "pole_im": s_hat.imag, "damping": float(damping_ratio(s_hat)),
                    "order": fit.order, "window_s": self._tracker.window * self._id_dt}
        self.events.append({"time_s": t, "kind": "detect", "identified_frequency_hz": f_hat, **evidence})
        f_grid, design = self.bank.nearest(f_hat)
        old = self._active
        new = LQGController(design, torque_limit=self.torque_limit, slew_duration_s=self.slew_duration_s,
                            name=f"bank {f_grid:.1f} Hz")
        new.set_tracking_state(old.tracking_state())
        new.set_estimate(_transfer_estimate(old, new))
        self._blend.start(old, self.settings.blend_samples)
        self._active = new
        self.swapped_frequency_hz = f_hat
        self._candidates.clear()
        self.events.append({"time_s": t, "kind": "swap", "identified_frequency_hz": f_hat, "grid_frequency_hz": f_grid,
                            "controller": new.name})


# -- the multiple-model scheme -----------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class FilterBank:
    """Steady-state predictor Kalman filters of the rigid payload and of each bank frequency, stacked.

    Attributes
    ----------
    frequencies_hz : ndarray, shape (m,)
        NaN for the rigid model (index 0), then the pendulum models' floating frequencies.
    n_states : ndarray of int, shape (m,)
    A, L : ndarray, shape (m, n, n) and (m, n, 3)
        Zero-padded to the largest model (n states).
    B : ndarray, shape (m, n)
    C : ndarray, shape (m, 3, n)
    S : ndarray, shape (m, 3, 3)
        Innovation covariance C P Cᵀ + V of each filter.
    """

    frequencies_hz: np.ndarray
    n_states: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    L: np.ndarray
    S: np.ndarray


def multiple_model_filters(apparatus: Apparatus, frequencies_hz=None, *,
                           noise: EstimatorNoise | None = None) -> FilterBank:
    """The filter bank of ``MultipleModelController``: one design model per hypothesis (the rigid payload of
    ``nominal_design``, a free pendulum per frequency, default the bank grid), all with the same noise model
    (default: the apparatus' sensor noise as the measurement noise, the encoder's quantum over sqrt(12);
    0.01 N·m of hub torque, 0.01 N of tip force and, for the pendulum models, 0.001 N·m of pivot torque as
    process noise), so that the likelihoods compare the dynamics and not the noise assumptions. The
    measurement noise must be about the real one: with the nominal estimator's (3–6 times larger), ln det S
    dominates the likelihood and the rigid model, whose S is the smallest, always wins."""
    from ..control.bank import DEFAULT_GRID_HZ

    grid = np.asarray(DEFAULT_GRID_HZ if frequencies_hz is None else frequencies_hz, dtype=float)
    if noise is None:
        sens = apparatus.sensors
        quantum = 2 * math.pi / sens.encoder_counts_per_rev
        base = EstimatorNoise(torque=0.01, force=0.01, pivot=0.001,
                              measurement=(max(quantum / math.sqrt(12), 1e-6), max(sens.vision_position_noise_m, 1e-6),
                                           max(sens.vision_yaw_noise_rad, 1e-6)))
    else:
        base = noise
    designs = [design_lqg(design_model(apparatus, Payload.rigid()), RegulatorWeights(), base)]
    pend_noise = EstimatorNoise(torque=base.torque, force=base.force, pivot=base.pivot or 0.03,
                                measurement=base.measurement)
    designs += [design_lqg(design_model(apparatus, Payload.pendulum(float(f))), RegulatorWeights(), pend_noise)
                for f in grid]
    m, n = len(designs), max(d.model.n_states for d in designs)
    a, b, c, ell, s = np.zeros((m, n, n)), np.zeros((m, n)), np.zeros((m, 3, n)), np.zeros((m, n, 3)), []
    for i, d in enumerate(designs):
        k = d.model.n_states
        a[i, :k, :k], b[i, :k], c[i, :, :k], ell[i, :k] = d.model.A, d.model.B[:, 0], d.model.C, d.L
        s.append(d.model.C @ d.P @ d.model.C.T + d.V)
    return FilterBank(frequencies_hz=np.concatenate([[np.nan], grid]),
                      n_states=np.array([d.model.n_states for d in designs]), A=a, B=b, C=c, L=ell, S=np.array(s))


class MultipleModelController(SwitchingController):
    """Multiple-model adaptive control by innovation likelihood (see the module docstring).

    At each sample: the active LQG computes the torque; each filter i of the bank forms its innovation
    ν_i = y − C_i x̂_i (the channels present), its log-likelihood ℓ_i = −½ (ν_iᵀ S_i⁻¹ ν_i + ln det S_i), and
    the posterior p_i ∝ p_i exp(ℓ_i) (Magill's recursion), bounded below by ``p_min``; then
    x̂_i ← A_i x̂_i + B_i u + L_i ν_i with the applied torque. When a model other than the active one has
    had p > ``threshold`` for ``hold_s``, its controller is swapped in: the bank LQG of that frequency, or the
    nominal LQG for the rigid model (a 'revert'), with its estimate taken from the filter of the same model
    (same coordinates) and the torque blended over ``blend_samples``.

    Parameters
    ----------
    apparatus : Apparatus
        The arm the controllers and filters are designed for.
    bank : ControllerBank, optional
    nominal : LQGDesign, optional
    filters : FilterBank, optional
        Default ``multiple_model_filters(apparatus, bank.frequencies_hz)``.
    p_min : float
        Lower bound of every model probability.
    threshold : float
        Posterior probability a model must hold to be switched to.
    hold_s : float
        How long it must hold it (s).
    blend_samples : int
    slew_duration_s : float
    name : str
    """

    def __init__(self, apparatus: Apparatus, *, bank: ControllerBank | None = None, nominal: LQGDesign | None = None,
                 filters: FilterBank | None = None, p_min: float = 1e-4, threshold: float = 0.99, hold_s: float = 0.5,
                 blend_samples: int = 5, slew_duration_s: float = 3.0, name: str = "multiple-model") -> None:
        if not isinstance(apparatus, Apparatus):
            raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
        if not 0 < p_min < threshold < 1:
            raise ParameterError(f"need 0 < p_min < threshold < 1, got p_min={p_min!r}, threshold={threshold!r}")
        self.apparatus = apparatus
        self.bank = ControllerBank(apparatus) if bank is None else bank
        self.nominal_design = nominal_design(apparatus) if nominal is None else nominal
        self.filters = multiple_model_filters(apparatus, self.bank.frequencies_hz) if filters is None else filters
        if self.filters.A.shape[1] and not np.allclose(self.filters.frequencies_hz[1:], self.bank.frequencies_hz):
            raise ParameterError("filters must be designed for the bank's frequencies")
        self.dt = apparatus.timing.dt
        self.torque_limit = apparatus.hub.torque_limit_n_m
        self.p_min, self.threshold = float(p_min), float(threshold)
        self.hold = max(1, round(hold_s / self.dt))
        self.blend_samples = int(blend_samples)
        self.slew_duration_s = float(slew_duration_s)
        self.name = name
        # ln det S and S⁻¹ for every subset of channels present: all three, or the encoder alone.
        fb = self.filters
        self._s_inv = {3: np.linalg.inv(fb.S), 1: 1.0 / fb.S[:, :1, :1]}
        self._logdet = {3: np.linalg.slogdet(fb.S)[1], 1: np.log(fb.S[:, 0, 0])}
        self.reset()

    def reset(self) -> None:
        m, n = self.filters.A.shape[:2]
        self._x = np.zeros((m, n))
        self.log_p = np.full(m, -math.log(m))
        self._model = 0
        self._active = LQGController(self.nominal_design, torque_limit=self.torque_limit,
                                     slew_duration_s=self.slew_duration_s, name="nominal")
        self._blend = TorqueBlend()
        self._lead, self._lead_count = 0, 0
        self.events: list[dict] = []
        self._undrained = 0
        self._k = 0

    @property
    def probabilities(self) -> np.ndarray:
        """Posterior probability of each model (rigid first), shape (m,)."""
        return np.exp(self.log_p)

    def step(self, y: np.ndarray, r: float = 0.0) -> float:
        y, u = self._active_torque(y, r)
        fb = self.filters
        nu = y[None, :] - np.einsum("mij,mj->mi", fb.C, self._x)  # ν_i = y − C_i x̂_i
        present = np.isfinite(y)
        if present.all():
            quad = np.einsum("mi,mij,mj->m", nu, self._s_inv[3], nu)
            ll = -0.5 * (quad + self._logdet[3])
        elif present[0]:
            ll = -0.5 * (nu[:, 0] ** 2 * self._s_inv[1][:, 0, 0] + self._logdet[1])
        else:
            ll = np.zeros(len(nu))
        nu[:, ~present] = 0.0
        # p_i ∝ p_i exp(ℓ_i), normalised, bounded below by p_min (in logs)
        lp = self.log_p + ll
        lp -= lp.max() + math.log(np.exp(lp - lp.max()).sum())
        lp = np.maximum(lp, math.log(self.p_min))
        self.log_p = lp - math.log(np.exp(lp).sum())
        # x̂_i ← A_i x̂_i + B_i u + L_i ν_i
        self._x = (np.einsum("mij,mj->mi", fb.A, self._x) + fb.B * u + np.einsum("mij,mj->mi", fb.L, nu))
        self._decide()
        self._k += 1
        return float(u)

    def _decide(self) -> None:
        best = int(np.argmax(self.log_p))
        if best == self._model or self.log_p[best] < math.log(self.threshold):
            self._lead_count = 0
            return
        self._lead_count = self._lead_count + 1 if best == self._lead else 1
        self._lead = best
        if self._lead_count < self.hold:
            return
        t = self._k * self.dt
        p = float(np.exp(self.log_p[best]))
        old = self._active
        if best == 0:
            new = LQGController(self.nominal_design, torque_limit=self.torque_limit,
                                slew_duration_s=self.slew_duration_s, name="nominal")
            self.events.append({"time_s": t, "kind": "revert", "controller": "nominal", "probability": p})
        else:
            f = float(self.filters.frequencies_hz[best])
            if self._model == 0:
                self.events.append({"time_s": t, "kind": "detect", "identified_frequency_hz": f, "probability": p})
            new = LQGController(self.bank.design(f), torque_limit=self.torque_limit,
                                slew_duration_s=self.slew_duration_s, name=f"bank {f:.1f} Hz")
            self.events.append({"time_s": t, "kind": "swap", "identified_frequency_hz": f, "grid_frequency_hz": f,
                                "controller": new.name, "probability": p})
        new.set_tracking_state(old.tracking_state())
        k = int(self.filters.n_states[best])
        new.set_estimate(self._x[best, :k])  # the filter of the same model: the same coordinates
        self._blend.start(old, self.blend_samples)
        self._active = new
        self._model, self._lead_count = best, 0
