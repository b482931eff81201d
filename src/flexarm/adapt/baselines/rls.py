"""The RLS self-tuning regulator, the first of the classic adaptive schemes the regulator is compared against.

It follows the controller protocol (``dt``, ``reset()``, ``step(y, r) -> torque``; it passes
``flexarm.control.check_controller``) and the regulator's event conventions: typed events of
``flexarm.adapt.events``, a 'detect' (``RlsDetect``) and a 'swap' (``Swap``), each with ``time_s`` and
``identified_frequency_hz``, when it changes to a pendulum controller, and swaps to the controllers of the
same ``ControllerBank``. It is built from the regulator's parts: the front end (``flexarm.adapt.frontend``),
the disturbance gate (``flexarm.adapt.gate``), the confirmation rule (``flexarm.adapt.detector.confirm``) and
the estimate hand-over (``flexarm.adapt.handover``); only the identifier differs.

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
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ...control.bank import ControllerBank
from ...control.controller import SwitchingController, TorqueBlend
from ...control.design import LQGDesign, nominal_design
from ...errors import ParameterError
from ...params import Apparatus
from ...poles import damping_ratio, s_from_z
from ..detector import ConfirmationRule, confirm
from ..events import ControllerEvent, RlsDetect, Swap
from ..frontend import FrontEnd, FrontEndSettings
from ..gate import DisturbanceGate, GateSettings
from ..handover import hand_over, lqg_controller

__all__ = ["ArxFit", "ArxTracker", "RLSSelfTuningRegulator", "RLSSettings"]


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
        damping = damping_ratio(s)
        snr = np.abs(z.imag) / np.sqrt(np.maximum(var, 1e-300))
        near = np.abs(np.angle(z)) >= 0.9 * np.pi
        return ArxFit(s=s, damping=damping, snr=snr, near_nyquist=near, confident=(snr >= 1) & ~near, order=self.na)


def _positive_int(name: str, v) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise ParameterError(f"{name} must be a positive integer, got {v!r}")


@dataclass(frozen=True)
class RLSSettings:
    """Tuning of ``RLSSelfTuningRegulator``: the regulator's front end, gate and confirmation rule, and its own
    identifier.

    Attributes
    ----------
    front_end : FrontEndSettings
        The identification signals (default: the regulator's, without bridging lost frames).
    gate : GateSettings
        The disturbance gate (the regulator's default).
    na, nb : int
        Orders of the ARX output and input polynomials (``ArxTracker``).
    channel : int
        The output channel the ARX model is fitted to (0 hub angle, 1 payload position, 2 yaw).
    forgetting : float
        RLS forgetting factor λ in (0, 1) (memory 1 / (1 − λ) samples).
    every : int
        Poles every ``every`` RLS updates.
    rule : ConfirmationRule
        The candidate's SNR (``ArxFit.snr``: its distance from the real axis in standard errors), the
        consecutive estimates and their frequency spread before it is believed.
    blend_samples : int
        Torque blend from the old controller to the new one.
    saturation_gate : bool
        Also withhold the samples at which the torque is at its limit, and the gate's ``hold_s`` after (a
        saturated loop is not the linear closed loop whose poles the locus describes, and the RLS scheme has no
        estimate conditioned on the applied torque to confirm its candidate).
    """

    front_end: FrontEndSettings = field(default_factory=lambda: FrontEndSettings(bridge_frames=0))
    gate: GateSettings = field(default_factory=GateSettings)
    na: int = 8
    nb: int = 4
    channel: int = 1
    forgetting: float = 0.985
    every: int = 2
    rule: ConfirmationRule = field(default_factory=lambda: ConfirmationRule(min_snr=4.0, confirmations=6,
                                                                              confirm_tolerance=0.03))
    blend_samples: int = 5
    saturation_gate: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.front_end, FrontEndSettings):
            raise ParameterError(f"front_end must be a FrontEndSettings, got {self.front_end!r}")
        if not isinstance(self.gate, GateSettings):
            raise ParameterError(f"gate must be a GateSettings, got {self.gate!r}")
        if not isinstance(self.saturation_gate, bool):
            raise ParameterError(f"saturation_gate must be True or False, got {self.saturation_gate!r}")
        if not isinstance(self.rule, ConfirmationRule):
            raise ParameterError(f"rule must be a ConfirmationRule, got {self.rule!r}")
        for name in ("na", "every", "blend_samples"):
            _positive_int(name, getattr(self, name))
        if isinstance(self.nb, bool) or not isinstance(self.nb, int) or self.nb < 0:
            raise ParameterError(f"nb must be a non-negative integer, got {self.nb!r}")
        if self.channel not in (0, 1, 2):
            raise ParameterError(f"channel must be 0, 1 or 2, got {self.channel!r}")
        if not (isinstance(self.forgetting, int | float) and 0 < self.forgetting < 1):
            raise ParameterError(f"forgetting must be in (0, 1), got {self.forgetting!r}")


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
        from ..locus import payload_locus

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
        self._id_dt = self.dt * st.front_end.decimation
        self._n_in = st.front_end.n_inputs
        self._tracker = ArxTracker(dt=self._id_dt, na=st.na, nb=st.nb if self._n_in else 0, channel=st.channel,
                                   forgetting=st.forgetting, every=st.every)
        self._front = FrontEnd(apparatus, st.front_end)
        self._disturbance_gate = DisturbanceGate(apparatus, st.gate)
        self.reset()

    def reset(self) -> None:
        self._active = lqg_controller(self.nominal_design, "nominal", torque_limit=self.torque_limit,
                                      slew_duration_s=self.slew_duration_s)
        self._blend = TorqueBlend()
        self._tracker.reset()
        self._front.reset()
        self._k = 0
        self._candidates: tuple = ()
        self._disturbance_gate.reset()
        self.events: list[ControllerEvent] = []
        self._undrained = 0
        self.history: list[ArxFit] = []
        self.swapped_frequency_hz: float | None = None

    def step(self, y: np.ndarray, r: float = 0.0) -> float:
        y, u = self._active_torque(y, r)
        if self.settings.saturation_gate:
            self._disturbance_gate.saturated(u, self.torque_limit, (self._k + 1) * self.dt)
        if self.swapped_frequency_hz is None:  # latch: identify only until the swap
            self._identify(y, self._active.reference)
        self._k += 1
        return float(u)

    def _identify(self, y: np.ndarray, reference: float) -> None:
        gated = self._disturbance_gate.check(self._active.last_innovation, self._k * self.dt, self.events)
        sample = self._front(self._k, y, reference, gated)
        if sample is None:
            return
        fit = self._tracker.update(sample[0], sample[1] if self._n_in else None)
        if fit is None:
            return
        self.history.append(fit)
        rule = self.settings.rule
        self._candidates = confirm(self._candidates, fit, self._k * self.dt, self.locus.region, rule)
        if len(self._candidates) >= rule.confirmations:
            self._swap_to(fit)

    def _swap_to(self, fit: ArxFit) -> None:
        cands = self._candidates[-self.settings.rule.confirmations:]
        s_hat = complex(np.median([c.s.real for c in cands]), np.median([c.s.imag for c in cands]))
        t = self._k * self.dt
        f_hat = float(self.locus.lookup(s_hat))
        self.events.append(RlsDetect(time_s=t, identified_frequency_hz=f_hat, pole_re=s_hat.real,
                                     pole_im=s_hat.imag, damping=float(damping_ratio(s_hat)), order=fit.order,
                                     window_s=self._tracker.window * self._id_dt))
        f_grid, design = self.bank.nearest(f_hat)
        new = lqg_controller(design, f"bank {f_grid:.1f} Hz", torque_limit=self.torque_limit,
                             slew_duration_s=self.slew_duration_s)
        self._active = hand_over(self._active, new, self._blend, blend_samples=self.settings.blend_samples)
        self.swapped_frequency_hz = f_hat
        self._candidates = ()
        self.events.append(Swap(time_s=t, identified_frequency_hz=f_hat, grid_frequency_hz=f_grid,
                                controller=new.name))


