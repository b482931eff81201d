"""The multiple-model controller, the second of the classic adaptive schemes the regulator is compared against.

It follows the controller protocol and the regulator's event conventions (typed events of
``flexarm.adapt.events``: a 'detect' (``ModelDetect``), a 'swap' (``ModelSwap``) and a 'revert'
(``ModelRevert``), each with ``time_s`` and the model's posterior ``probability``), and swaps to the
controllers of the same ``ControllerBank``.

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
from dataclasses import dataclass

import numpy as np

from ...control.bank import ControllerBank
from ...control.controller import LQGController, SwitchingController, TorqueBlend
from ...control.design import EstimatorNoise, LQGDesign, RegulatorWeights, design_lqg, design_model, nominal_design
from ...errors import ParameterError
from ...params import Apparatus, Payload
from ..events import ControllerEvent, ModelDetect, ModelRevert, ModelSwap
from ..handover import hand_over, lqg_controller, map_estimate

__all__ = ["FilterBank", "MultipleModelController", "multiple_model_filters"]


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
    models : tuple of DesignModel
        Each filter's design model (for handing its estimate to a controller of another design).
    """

    frequencies_hz: np.ndarray
    n_states: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    L: np.ndarray
    S: np.ndarray
    models: tuple = ()


def multiple_model_filters(apparatus: Apparatus, frequencies_hz=None, *,
                           noise: EstimatorNoise | None = None) -> FilterBank:
    """The filter bank of ``MultipleModelController``: one design model per hypothesis (the rigid payload of
    ``nominal_design``, a free pendulum per frequency, default the bank grid), all with the same noise model
    (default: the apparatus' sensor noise as the measurement noise, the encoder's quantum over sqrt(12);
    0.01 N·m of hub torque, 0.01 N of tip force and, for the pendulum models, 0.001 N·m of pivot torque as
    process noise), so that the likelihoods compare the dynamics and not the noise assumptions. The
    measurement noise must be about the real one: with the nominal estimator's (3–6 times larger), ln det S
    dominates the likelihood and the rigid model, whose S is the smallest, always wins."""
    from ...control.bank import DEFAULT_GRID_HZ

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
                      n_states=np.array([d.model.n_states for d in designs]), A=a, B=b, C=c, L=ell, S=np.array(s),
                      models=tuple(d.model for d in designs))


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
        self.events: list[ControllerEvent] = []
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
        if best == 0:
            new = lqg_controller(self.nominal_design, "nominal", torque_limit=self.torque_limit,
                                 slew_duration_s=self.slew_duration_s)
            self.events.append(ModelRevert(time_s=t, controller="nominal", probability=p))
        else:
            f = float(self.filters.frequencies_hz[best])
            if self._model == 0:
                self.events.append(ModelDetect(time_s=t, identified_frequency_hz=f, probability=p))
            new = lqg_controller(self.bank.design(f), f"bank {f:.1f} Hz", torque_limit=self.torque_limit,
                                 slew_duration_s=self.slew_duration_s)
            self.events.append(ModelSwap(time_s=t, identified_frequency_hz=f, grid_frequency_hz=f,
                                         controller=new.name, probability=p))
        k = int(self.filters.n_states[best])
        self._active = hand_over(self._active, new, self._blend, blend_samples=self.blend_samples,
                                 estimate=map_estimate(self.filters.models[best], self._x[best, :k], new.design.model))
        self._model, self._lead_count = best, 0
