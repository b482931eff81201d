"""The LQG controller as a real-time object: ``reset()``, ``step(y, r) -> u``.

Every controller in flexarm (this one, the self-tuning regulator, users' own) follows the same protocol:

- ``dt``: the sample period (s); ``step`` is called once per period;
- ``reset()``: back to the state right after construction;
- ``step(y, r) -> float``: the motor torque (N·m) for this period, from the measurement vector
  y = [hub angle (rad), payload tangential position (m), payload yaw (rad)] (NaN entries are dropped
  samples) and the payload-angle set point r (rad about the hub axis).

Tracking (physics.md §6.1): a change of set point starts a quintic slew of the reference from where the
reference is (position, rate and acceleration continuous) to the new set point over ``slew_duration_s``.
The reference state x_ref is the rigid-body motion of the profile (its rigid-body coordinates from the
profile, every flexible and pendulum coordinate zero, the vision delay states the reference's own delayed
outputs), and u = u_ff − K (x̂ − x_ref) with the rigid-body feedforward u_ff = J θ̈_ref (physics.md §6.1):
the feedback damps whatever the feedforward excites. (Driving the other modal coordinates of x_ref
through the design model instead would make the reference ring at the model's open-loop pendulum
damping, 0.3 %, and the loop would track that ringing.)

A dropped sample (NaN) is handled by predicting without it: the innovation of a missing channel is set to
zero, so the estimator runs open loop on that channel for that sample.
"""

from __future__ import annotations

import math
import weakref
from typing import Any

import numpy as np

from ..errors import DataError, ParameterError
from .design import LQGDesign
from .profiles import QuinticProfile

__all__ = ["LQGController", "SwitchingController", "TorqueBlend"]

_REPLAY_GAINS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""Per design, {n: the gains of an n-sample replay} (``LQGController.estimate_from``)."""


class LQGController:
    """Predictor LQG with slew tracking, for a design from ``flexarm.control.design``.

    Parameters
    ----------
    design : LQGDesign
    torque_limit : float, default 10.0
        The command is clipped to ±torque_limit (N·m) and the estimator is fed the clipped value.
    slew_duration_s : float, default 3.0
        Duration of the quintic slew started by a change of set point.
    name : str, optional

    Attributes
    ----------
    reference : float
        The shaped payload-angle reference at the last step (rad): the exogenous signal of the loop.
    t : float
        Time since reset (s), advanced by ``dt`` per step.
    """

    def __init__(self, design: LQGDesign, *, torque_limit: float = 10.0, slew_duration_s: float = 3.0,
                 name: str | None = None) -> None:
        if not torque_limit > 0:
            raise ParameterError(f"torque_limit must be > 0, got {torque_limit!r}")
        if not slew_duration_s > 0:
            raise ParameterError(f"slew_duration_s must be > 0, got {slew_duration_s!r}")
        self.design = design
        m = design.model
        self.dt = m.dt
        self.torque_limit = float(torque_limit)
        self.slew_duration_s = float(slew_duration_s)
        self.name = name or design.label or "lqg"
        self._a, self._b, self._c = m.A, m.B[:, 0], m.C
        self._rate = design.rate_state
        n_x = m.n_states
        self._k, self._l = design.K[0, :n_x], design.L
        self._k_u = float(design.K[0, n_x]) if self._rate else 0.0
        n_modes = m.n_modal // 2
        self._n_modal = m.n_modal
        self._i_rigid, self._i_rigid_rate = 0, n_modes
        self._inertia = m.rigid_inertia
        self._gain = m.rigid_gain
        self.reset()

    # -- state ---------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """At rest at hub angle 0 with set point 0 (as after construction)."""
        n = self.design.model.n_states
        self._x = np.zeros(n)
        self._x_ref = np.zeros(n)
        self._profile = QuinticProfile(0.0, self.slew_duration_s, 0.0, 0.0)
        self._setpoint = 0.0
        self.t = 0.0
        self.reference = 0.0
        self.last_u = 0.0
        self._du_prev = 0.0  # u_{k−1} − u_ff,{k−1}, the regulator's torque state when rate-weighted
        self.last_innovation = np.zeros(3)

    @property
    def estimate(self) -> np.ndarray:
        """The predicted state estimate x̂_{k|k−1}, shape (n,) (a copy)."""
        return self._x.copy()

    def set_estimate(self, x: np.ndarray) -> None:
        """Overwrite the state estimate (bumpless transfer between designs)."""
        x = np.asarray(x, dtype=float)
        if x.shape != self._x.shape or not np.all(np.isfinite(x)):
            raise ParameterError(f"estimate must be a finite array of shape {self._x.shape}, got shape {x.shape}")
        self._x = x.copy()

    def estimate_from(self, x0: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        """Set the estimate to what this estimator would hold had it run over recorded data.

        Starting from the predicted estimate ``x0`` (of this design's state, before the first sample), the
        predictor x̂ ← A x̂ + B u_k + L (y_k − C x̂) runs over the measurements ``y`` (shape (n, 3); NaN
        for a dropped channel, zero innovation there, as in ``step``) and the torques really applied
        ``u`` (shape (n,)); the result is x̂ after the last sample. The tracking state is not touched.

        Without a dropped channel the predictor is linear and time-invariant, x̂ ← F x̂ + [B, L] [u_k; y_k]
        with F = A − L C, and the result is F^n x0 plus one product with the stacked F^j [B, L] (cached per
        design and length): a few microseconds instead of n matrix-vector steps (a 2 s replay at 60 Hz
        took about 1 ms, the worst step of the self-tuning regulator). With one, the samples are stepped.
        """
        x = np.array(x0, dtype=float)
        y = np.asarray(y, dtype=float)
        u = np.asarray(u, dtype=float)
        if x.shape != self._x.shape or y.ndim != 2 or y.shape[1] != 3 or u.shape != (y.shape[0],):
            raise DataError(f"estimate_from needs x0 of shape {self._x.shape}, y of shape (n, 3) and u of shape "
                            f"(n,), got {x.shape}, {y.shape}, {u.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
            raise DataError("estimate_from: x0 and u must be finite")
        if np.all(np.isfinite(y)):
            if y.shape[0]:
                f_n, gains = self._replay_gains(y.shape[0])
                x = f_n @ x + gains @ np.column_stack([u, y]).ravel()
            self._x = x
            return
        innov = np.empty(3)
        for y_k, u_k in zip(y, u, strict=True):
            np.subtract(y_k, self._c @ x, out=innov)
            innov[~np.isfinite(innov)] = 0.0
            x = self._a @ x + self._b * u_k + self._l @ innov
        self._x = x

    def _replay_gains(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(F^n, [F^(n-1) [B, L], ..., F [B, L], [B, L]]) for ``estimate_from`` over n samples."""
        cache = _REPLAY_GAINS.setdefault(self.design, {})
        if n not in cache:
            f = self._a - self._l @ self._c
            block = np.column_stack([self._b, self._l])  # (n_x, 4): the input [u_k; y_k]
            blocks = [block]
            for _ in range(n - 1):
                blocks.append(f @ blocks[-1])
            cache[n] = (np.linalg.matrix_power(f, n), np.hstack(blocks[::-1]))
        return cache[n]

    def physical_estimate(self) -> np.ndarray:
        """[theta, y_pad, psi_pad, and their rates] of the estimate, shape (6,)."""
        return self.design.model.physical @ self._x

    def tracking_state(self) -> dict:
        """What a successor controller needs to continue the slew: time, set point, profile, reference."""
        return {"t": self.t, "setpoint": self._setpoint, "profile": self._profile,
                "reference_physical": self.design.model.physical @ self._x_ref, "last_u": self.last_u}

    def set_tracking_state(self, state: dict) -> None:
        """Continue a slew started by another controller (see ``tracking_state``)."""
        self.t = float(state["t"])
        self._setpoint = float(state["setpoint"])
        self._profile = state["profile"]
        self.last_u = float(state["last_u"])
        p, v, _ = self._profile.evaluate(self.t)
        self._x_ref = np.zeros_like(self._x_ref)
        self._x_ref[self._i_rigid] = p / self._gain
        self._x_ref[self._i_rigid_rate] = v / self._gain
        self.reference = p

    def correct_last_input(self, applied: float) -> None:
        """Tell the estimator that the torque applied in the last step was ``applied``, not its own command.

        For torque blending during a bumpless transfer: x̂_{k+1|k} += B (applied − u_k).
        """
        if not math.isfinite(applied):
            raise DataError(f"applied torque must be finite, got {applied!r}")
        self._x += self._b * (applied - self.last_u)
        self._du_prev += applied - self.last_u
        self.last_u = float(applied)

    # -- the loop ------------------------------------------------------------------------------------------
    def step(self, y: np.ndarray, r: float = 0.0) -> float:
        """Torque command for this sample (N·m) from measurements ``y`` (shape (3,)) and set point ``r`` (rad)."""
        y = np.asarray(y, dtype=float)
        if y.shape != (3,):
            raise DataError(f"y must have shape (3,) [hub angle, payload position, payload yaw], got {y.shape}")
        if not math.isfinite(r):
            raise DataError(f"set point r must be finite, got {r!r}")
        if r != self._setpoint:
            p, v, a = self._profile.evaluate(self.t)
            self._profile = QuinticProfile(self.t, self.slew_duration_s, p, float(r), v, a)
            self._setpoint = float(r)
        # Reference for this sample: rigid-body coordinates from the profile, feedforward at mid-period.
        p, v, _ = self._profile.evaluate(self.t)
        _, _, a_mid = self._profile.evaluate(self.t + 0.5 * self.dt)
        self._x_ref[self._i_rigid] = p / self._gain
        self._x_ref[self._i_rigid_rate] = v / self._gain
        self.reference = p
        u_ff = self._inertia * a_mid
        if self._rate:
            # δu_k = δu_{k−1} − K [x̂ − x_ref; δu_{k−1}],  u_k = u_ff + δu_k
            du = self._du_prev - float(self._k @ (self._x - self._x_ref)) - self._k_u * self._du_prev
            u = u_ff + du
        else:
            # u_k = u_ff − K (x̂_{k|k−1} − x_ref,k)
            u = u_ff - float(self._k @ (self._x - self._x_ref))
        u = min(max(u, -self.torque_limit), self.torque_limit)
        self._du_prev = u - u_ff  # what was really applied (saturation included)
        # x̂_{k+1|k} = A x̂ + B u + L (y − C x̂), zero innovation on missing channels
        innov = y - self._c @ self._x
        self.last_innovation = innov.copy()  # NaN where a sample was dropped
        innov[~np.isfinite(innov)] = 0.0
        self._x = self._a @ self._x + self._b * u + self._l @ innov
        # x_ref,k+1: rigid-body coordinates from the profile (next step), every other modal coordinate zero;
        # the vision delay chain carries the reference's own delayed outputs, x_ref,d ← (A x_ref)_d.
        shifted = self._a[self._n_modal:] @ self._x_ref
        self._x_ref = np.zeros_like(self._x_ref)
        self._x_ref[self._n_modal:] = shifted
        self.t += self.dt
        self.last_u = u
        return u


class TorqueBlend:
    """Bumpless hand-over between two controllers: the outgoing one keeps running for ``n`` samples and its
    torque is mixed into the incoming one's, u = (1 − α) u_old + α u_new with α = 1 − left / (n + 1); both
    estimators are told the torque really applied (``correct_last_input``)."""

    def __init__(self) -> None:
        self.previous: LQGController | None = None
        self._left = 0
        self._n = 0

    def start(self, previous: LQGController, n: int) -> None:
        """Blend out of ``previous`` over the next ``n`` samples."""
        self.previous, self._left, self._n = previous, n, n

    def apply(self, active: LQGController, u: float, y: np.ndarray, r: float) -> float:
        """The torque to apply this sample, given the active controller's command ``u`` from (y, r)."""
        if self.previous is None:
            return u
        u_old = self.previous.step(y, r)
        alpha = 1.0 - self._left / (self._n + 1)
        u = (1.0 - alpha) * u_old + alpha * u
        active.correct_last_input(u)
        self.previous.correct_last_input(u)
        self._left -= 1
        if self._left <= 0:
            self.previous = None
        return u


class SwitchingController:
    """What the controllers that switch among LQG designs share (the self-tuning regulator and the
    baselines of ``flexarm.sweep``): the active LQG, its bumpless torque blend and the decision log.

    A subclass sets ``_active`` (an ``LQGController``), ``_blend`` (a ``TorqueBlend``), ``events`` (a list of
    the typed events of ``flexarm.adapt.events``) and ``_undrained = 0`` in its ``reset()``, and calls
    ``_active_torque`` at the start of its ``step``.
    """

    _active: LQGController
    _blend: TorqueBlend
    events: list[Any]
    _undrained: int

    @property
    def active_name(self) -> str:
        """The name of the controller in use."""
        return self._active.name

    @property
    def reference(self) -> float:
        """The active controller's shaped reference (rad)."""
        return self._active.reference

    @property
    def active_controller(self) -> LQGController:
        """The LQG in use."""
        return self._active

    def drain_events(self) -> list[Any]:
        """Events since the last call (typed events, read by attribute; ``to_dict()`` for the log's dict)."""
        new = self.events[self._undrained:]
        self._undrained = len(self.events)
        return new

    def _active_torque(self, y: np.ndarray, r: float) -> tuple[np.ndarray, float]:
        """(y as a checked array, the torque to apply): the active controller's command, blended."""
        y = np.asarray(y, dtype=float)
        if y.shape != (3,):
            raise DataError(f"y must have shape (3,) [hub angle, payload position, payload yaw], got {y.shape}")
        u = self._active.step(y, r)
        return y, self._blend.apply(self._active, u, y, r)
