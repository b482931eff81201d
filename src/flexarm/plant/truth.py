"""The nonlinear truth model of the arm and its payload, integrated in compiled fixed-step loops.

Equations (physics.md §3.2; assembled in ``flexarm.plant.model``):

    M(φ) q̈ = Q − K q − C q̇ − m g l_c sin φ e_φ + f_gyro(φ, q̇)
    f_gyro,φ = J_o sin φ cos φ Ω²                                     (yaw-rate "centrifugal" on the bob)
    f_gyro,r = −2 J_o sin φ cos φ φ̇ Ω g_r + m l_c sin φ φ̇² h_r       (r ≠ φ)

from Lagrange's equations with T = ½ q̇ᵀ M(φ) q̇ (the only configuration dependence is through φ, so
f_gyro = ½ ∂(q̇ᵀMq̇)/∂q − Ṁ q̇ has just these terms). Generalised forces: Q = sat(τ) e_θ + F(t) p, with F(t)
a sum of half-sine pulses at the pad CG (tangential).

A locked pendulum is the holonomic constraint φ ≡ φ_lock: the φ equation is dropped and the remaining
system is linear with the constant mass matrix M_c,rr + J_o sin²φ_lock g_r g_rᵀ. Locking a moving pendulum
is a plastic impact that conserves the generalised momenta of the other coordinates; release keeps q̇.

Integration: classical RK4 with a fixed step (``Timing.max_integration_step_s``, 1 ms in R1) compiled with
numba, advancing one control period per call with the torque held (ZOH). The step is small against the
highest retained mode (153 Hz with 4 modes: omega·dt ≈ 0.96, amplitude error of RK4 ≈ (omega dt)⁶/144 per
step, far below that mode's own structural damping).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numba
import numpy as np

from ..errors import ParameterError, SimulationError
from ..params import Apparatus, Payload
from .linear import linearize
from .model import PlantModel, assemble

__all__ = ["PlantState", "TruthPlant", "half_sine_amplitude"]

_NO_PULSES = np.zeros((0, 3))
_PULSE_STEPS = 40  # RK4 steps across a force pulse at least: the impulse is integrated to ~1e-7
_RK4_DISC = 2.5  # RK4 is stable on the left half of the disc |h lambda| <= 2.5 (its region reaches 2.83 on the
#                  imaginary axis and 2.79 on the real one)


def _check_step(apparatus: Apparatus, payload: Payload, n_modes: int) -> None:
    """Raise ``ParameterError`` naming ``timing.max_integration_step_s`` if RK4 at the truth's step is unstable.

    Every step the plant takes is at most h = ``timing.max_integration_step_s``; RK4 is stable for an
    eigenvalue lambda of the linearised plant when |R(h lambda)| <= 1, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24.
    A step that fails this for the fastest mode makes the simulation diverge (a non-finite state after a
    second or two) rather than merely inaccurate.
    """
    timing = apparatus.timing
    h = timing.max_integration_step_s
    lam = np.linalg.eigvals(linearize(apparatus, payload, n_modes).A)
    z = h * lam
    growth = np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)
    fast = np.abs(z) > 1.0  # slow modes (|z| <= 1, a growth of at most e^Re z) are RK4's accurate range
    if np.any(growth[fast] > 1.0):
        worst = np.max(np.abs(lam))
        raise ParameterError(
            f"timing.max_integration_step_s = {h:g} s is too long for the truth integrator: RK4 is unstable at "
            f"that step for this arm's fastest mode ({worst / (2 * math.pi):.4g} Hz, |h lambda| = {h * worst:.3g}, "
            f"with n_modes = {n_modes} beam modes); it needs timing.max_integration_step_s <= "
            f"{_RK4_DISC / worst:.3g} s, or fewer modes (R1: 1e-3 s with 4 modes)")


def half_sine_amplitude(impulse_n_s: float, duration_s: float) -> float:
    """Peak force of a half-sine pulse of the given integral (N·s) and duration (s): F0 = pi J / (2 T)."""
    return math.pi * impulse_n_s / (2.0 * duration_s)


@numba.njit(cache=True)
def _cholesky_solve(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:  # pragma: no cover - compiled
    """Solve a[:n, :n] x = b[:n] for symmetric positive definite a (in-place copy)."""
    low = np.zeros((n, n))
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= low[j, k] * low[j, k]
        ljj = math.sqrt(s)
        low[j, j] = ljj
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            low[i, j] = s / ljj
    y = np.zeros(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= low[i, k] * y[k]
        y[i] = s / low[i, i]
    x = np.zeros(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= low[k, i] * x[k]
        x[i] = s / low[i, i]
    return x


@numba.njit(cache=True)
def _pulse_force(t: float, pulses: np.ndarray) -> float:  # pragma: no cover - compiled
    """Sum of half-sine pulses; each row is (start s, duration s, peak N)."""
    f = 0.0
    for k in range(pulses.shape[0]):
        tau = t - pulses[k, 0]
        if 0.0 <= tau <= pulses[k, 1]:
            f += pulses[k, 2] * math.sin(math.pi * tau / pulses[k, 1])
    return f


@numba.njit(cache=True)
def _rhs(t, x, torque, force0, pulses, locked, m_c, stiff, damp, g, h, p, ml_c, j_o, mgl):  # pragma: no cover
    """dx/dt for x = [q, q̇] (length 2 n_q). Compiled; see the module docstring for the equations."""
    nq = g.shape[0]
    q = x[:nq]
    qd = x[nq:]
    force = force0 + _pulse_force(t, pulses)
    f = np.empty(nq)
    for i in range(nq):
        s = 0.0
        for j in range(nq):
            s -= stiff[i, j] * q[j] + damp[i, j] * qd[j]
        f[i] = s + force * p[i]
    f[0] += torque
    out = np.zeros(2 * nq)
    phi = q[nq - 1]
    sp, cp = math.sin(phi), math.cos(phi)
    if locked:
        n = nq - 1
        mm = np.empty((n, n))
        for i in range(n):
            for j in range(n):
                mm[i, j] = m_c[i, j] + j_o * sp * sp * g[i] * g[j]
        acc = _cholesky_solve(mm, f, n)
        for i in range(n):
            out[i] = qd[i]
            out[nq + i] = acc[i]
        out[nq - 1] = 0.0
        out[2 * nq - 1] = 0.0
        return out
    omega = 0.0
    for i in range(nq):
        omega += g[i] * qd[i]
    phid = qd[nq - 1]
    mm = np.empty((nq, nq))
    for i in range(nq):
        for j in range(nq):
            mm[i, j] = m_c[i, j] + j_o * sp * sp * g[i] * g[j]
    for i in range(nq - 1):
        mm[i, nq - 1] += ml_c * cp * h[i]
        mm[nq - 1, i] += ml_c * cp * h[i]
    for i in range(nq - 1):
        f[i] += -2.0 * j_o * sp * cp * phid * omega * g[i] + ml_c * sp * phid * phid * h[i]
    f[nq - 1] += j_o * sp * cp * omega * omega - mgl * sp
    acc = _cholesky_solve(mm, f, nq)
    for i in range(nq):
        out[i] = qd[i]
        out[nq + i] = acc[i]
    return out


@numba.njit(cache=True)
def _advance(x, t, dt, nsub, torque, pulses, locked, m_c, stiff, damp, g, h, p, ml_c, j_o, mgl):  # pragma: no cover
    """RK4 over ``nsub`` equal steps of total length ``dt``; returns the new state."""
    hstep = dt / nsub
    y = x.copy()
    for k in range(nsub):
        tk = t + k * hstep
        k1 = _rhs(tk, y, torque, 0.0, pulses, locked, m_c, stiff, damp, g, h, p, ml_c, j_o, mgl)
        k2 = _rhs(tk + 0.5 * hstep, y + 0.5 * hstep * k1, torque, 0.0, pulses, locked, m_c, stiff, damp, g, h, p,
                  ml_c, j_o, mgl)
        k3 = _rhs(tk + 0.5 * hstep, y + 0.5 * hstep * k2, torque, 0.0, pulses, locked, m_c, stiff, damp, g, h, p,
                  ml_c, j_o, mgl)
        k4 = _rhs(tk + hstep, y + hstep * k3, torque, 0.0, pulses, locked, m_c, stiff, damp, g, h, p, ml_c, j_o, mgl)
        y = y + (hstep / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return y


@dataclass(frozen=True)
class PlantState:
    """A snapshot of the truth plant: time (s), q, q̇ (each shape (n_q,)), and whether the pendulum is locked."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    locked: bool


class TruthPlant:
    """The nonlinear arm–payload plant, advanced one control period at a time.

    Parameters
    ----------
    apparatus : Apparatus
    payload : Payload
        ``Payload.rigid()``, a locked pendulum (``.locked(angle)``: held at that angle until ``release()``),
        or a free pendulum.
    n_modes : int, default 4
        Beam modes in the truth model.
    damping : bool, default True
        False switches every damper off (beam, hub friction, pivot): for conservation checks.

    Raises
    ------
    ParameterError
        ``timing.max_integration_step_s`` too long for RK4 to be stable on the fastest retained mode
        (the message gives the longest stable step).

    Examples
    --------
    >>> import flexarm as fa
    >>> plant = fa.plant.TruthPlant(fa.Apparatus.reference(), fa.Payload.pendulum(1.8).locked(0.785))
    >>> plant.release()
    >>> plant.advance(0.0)          # one control period with zero torque
    """

    def __init__(self, apparatus: Apparatus, payload: Payload, *, n_modes: int = 4, damping: bool = True) -> None:
        _check_step(apparatus, payload, n_modes)
        self.model: PlantModel = assemble(apparatus, payload, n_modes)
        self.apparatus = apparatus
        self.payload = payload
        self.dt = apparatus.timing.dt
        self.substeps = apparatus.timing.substeps
        m = self.model
        self._args = (
            np.ascontiguousarray(m.mass_const), np.ascontiguousarray(m.stiffness),
            np.ascontiguousarray(m.damping if damping else np.zeros_like(m.damping)),
            m.g_yaw.copy(), m.h_pivot.copy(), m.p_pad.copy(), float(m.ml_c), float(m.j_o), float(m.gravity_moment),
        )
        self._pulses: list[tuple[float, float, float]] = []
        self.reset()

    # -- state ----------------------------------------------------------------------------------------------
    def reset(self, *, theta: float = 0.0, state: PlantState | None = None) -> None:
        """Return to rest at hub angle ``theta`` with the payload as constructed (or to ``state``)."""
        nq = self.model.n_q
        if state is not None:
            if state.q.shape != (nq,) or state.qd.shape != (nq,):
                raise ParameterError(f"state must have q and qd of shape ({nq},), got {state.q.shape}, "
                                     f"{state.qd.shape}")
            self._x = np.concatenate([state.q, state.qd]).astype(float)
            self._t = float(state.t)
            self._locked = bool(state.locked)
        else:
            self._x = np.zeros(2 * nq)
            self._x[0] = float(theta)
            self._x[nq - 1] = self.payload.lock_angle_rad if self.payload.kind == "pendulum" else 0.0
            self._t = 0.0
            self._locked = not self.payload.is_dynamic
        self._pulses = []
        self.last_torque = 0.0

    @property
    def state(self) -> PlantState:
        nq = self.model.n_q
        return PlantState(t=self._t, q=self._x[:nq].copy(), qd=self._x[nq:].copy(), locked=self._locked)

    @property
    def t(self) -> float:
        return self._t

    @property
    def locked(self) -> bool:
        return self._locked

    # -- events ---------------------------------------------------------------------------------------------
    def release(self) -> None:
        """Release the pendulum (φ̇ stays 0 relative to the pad)."""
        if self.payload.kind != "pendulum":
            raise ParameterError("a rigid payload has no pendulum to release")
        self._locked = False

    def lock(self) -> None:
        """Lock the pendulum at its current angle (plastic impact: other generalised momenta conserved)."""
        if self.payload.kind != "pendulum":
            raise ParameterError("a rigid payload has no pendulum to lock")
        if self._locked:
            return
        nq = self.model.n_q
        q, qd = self._x[:nq], self._x[nq:]
        momenta = self.model.mass_matrix(q[-1]) @ qd
        m_r = self.model.locked_mass_matrix(q[-1])
        self._x[nq:-1] = np.linalg.solve(m_r, momenta[:-1])
        self._x[-1] = 0.0
        self._locked = True

    def apply_impulse(self, impulse_n_s: float, *, start_s: float | None = None, duration_s: float = 0.01) -> None:
        """Schedule a tangential half-sine force pulse at the pad CG of integral ``impulse_n_s`` (N·s)."""
        if not math.isfinite(impulse_n_s):
            raise ParameterError(f"impulse_n_s must be finite, got {impulse_n_s!r}")
        if not duration_s > 0:
            raise ParameterError(f"duration_s must be > 0, got {duration_s!r}")
        t0 = self._t if start_s is None else float(start_s)
        self._pulses.append((t0, float(duration_s), half_sine_amplitude(impulse_n_s, duration_s)))

    # -- integration ----------------------------------------------------------------------------------------
    def advance(self, torque: float, dt: float | None = None) -> None:
        """Integrate one control period (or ``dt``) holding the motor command ``torque`` (saturated)."""
        dt = self.dt if dt is None else float(dt)
        nsub = self.substeps if dt == self.dt else max(1, math.ceil(dt / self.apparatus.timing.max_integration_step_s))
        if not math.isfinite(torque):
            raise SimulationError(f"torque command must be finite, got {torque!r}")
        limit = self.model.torque_limit
        u = min(max(float(torque), -limit), limit)
        self.last_torque = u
        t0, t1 = self._t, self._t + dt
        active = [pl for pl in self._pulses if pl[0] < t1 and pl[0] + pl[1] > t0]
        if not active:
            self._x = _advance(self._x, t0, dt, nsub, u, _NO_PULSES, self._locked, *self._args)
        else:
            # Break the period at each pulse's start and end, so that every RK4 step sees a smooth force,
            # and take at least _PULSE_STEPS steps across a pulse.
            pulses = np.array(active)
            cuts = sorted({t0, t1, *(c for pl in active for c in (pl[0], pl[0] + pl[1]) if t0 < c < t1)})
            shortest = min(pl[1] for pl in active)
            hmax = min(self.apparatus.timing.max_integration_step_s, shortest / _PULSE_STEPS)
            for a, b in itertools.pairwise(cuts):
                n = max(1, math.ceil((b - a) / hmax - 1e-9))
                self._x = _advance(self._x, a, b - a, n, u, pulses, self._locked, *self._args)
        self._t = t1
        self._pulses = [pl for pl in self._pulses if pl[0] + pl[1] >= self._t]
        if not np.all(np.isfinite(self._x)):
            raise SimulationError(f"the truth model diverged at t = {self._t:.4f} s")

    def derivative(self, t: float, x: np.ndarray, torque: float = 0.0, force: float = 0.0) -> np.ndarray:
        """dx/dt of the same equations, shape (2 n_q,), for reference integrators (``solve_ivp``) and checks.

        ``torque`` (N·m, not saturated here) and ``force`` (N, tangential at the pad CG) are held constant;
        scheduled impulses are added.
        """
        pulses = np.array(self._pulses) if self._pulses else _NO_PULSES
        x = np.ascontiguousarray(x, dtype=float)
        return _rhs(float(t), x, float(torque), float(force), pulses, self._locked, *self._args)

    # -- physical outputs ----------------------------------------------------------------------------------
    def outputs(self) -> dict[str, float]:
        """True physical quantities now: hub angle, pad CG inertial x/y, pad yaw, tangential deflection, φ."""
        return outputs_of(self.model, self._x)

    def energy(self, x: np.ndarray | None = None) -> float:
        """Total mechanical energy T + V, J."""
        return energy_of(self.model, self._x if x is None else x)

    def angular_momentum(self, x: np.ndarray | None = None) -> float:
        """Angular momentum about the hub axis H_z = ∂T/∂θ̇, kg·m²/s."""
        x = self._x if x is None else x
        nq = self.model.n_q
        qd = x[nq:]
        return float(self.model.mass_matrix(x[nq - 1])[0] @ qd)


def energy_of(model: PlantModel, x: np.ndarray) -> float:
    """T + V of state x = [q, q̇] (J); a locked pendulum has φ̇ = 0, so the same M(φ) serves."""
    nq = model.n_q
    q, qd = x[:nq], x[nq:]
    kinetic = 0.5 * qd @ model.mass_matrix(q[-1]) @ qd
    potential = 0.5 * q @ model.stiffness @ q + model.gravity_moment * (1.0 - math.cos(q[-1]))
    return float(kinetic + potential)


def outputs_of(model: PlantModel, x: np.ndarray) -> dict[str, float]:
    """Physical outputs of state x = [q, q̇]: see ``TruthPlant.outputs``."""
    nq = model.n_q
    q = x[:nq]
    theta = float(q[0])
    y_rel = float(model.p_pad[1:-1] @ q[1:-1])  # tangential pad-CG deflection in the hub frame
    yaw = float(model.g_yaw[:-1] @ q[:-1])
    r = model.pad_radius_m
    c, s = math.cos(theta), math.sin(theta)
    return {
        "theta": theta,
        "pad_x": r * c - y_rel * s,
        "pad_y": r * s + y_rel * c,
        "pad_yaw": yaw,
        "deflection": y_rel,
        "phi": float(q[-1]),
    }
