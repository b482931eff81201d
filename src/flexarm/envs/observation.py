"""What a policy sees: the controllers' measurement with dropped frames held, validity flags, set point and the
shaped reference (shared by the environment and ``PolicyController``, so that both give a policy the same
observation)."""

from __future__ import annotations

import math

import numpy as np

from ..control.profiles import QuinticProfile
from ..errors import ParameterError

__all__ = ["OBSERVATION_NAMES", "OBSERVATION_UNITS", "Observer", "SlewReference", "measurement_of"]

OBSERVATION_NAMES = ("hub_angle_rad", "payload_position_m", "payload_yaw_rad", "hub_angle_valid",
                     "payload_position_valid", "payload_yaw_valid", "setpoint_rad", "reference_rad")
OBSERVATION_UNITS = ("rad", "m", "rad", "1", "1", "1", "rad", "rad")


class SlewReference:
    """The shaped payload-angle reference of flexarm's LQG controllers (``flexarm.control.LQGController``):
    a change of set point starts a quintic slew from where the reference is (position, rate and acceleration
    continuous) to the new set point over ``slew_duration_s``.

    Parameters
    ----------
    dt : float
        Sample period (s); ``step`` is called once per sample.
    slew_duration_s : float
        Duration of each quintic slew (s).
    """

    def __init__(self, dt: float, slew_duration_s: float = 3.0) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ParameterError(f"dt must be a positive finite number, got {dt!r}")
        if not (math.isfinite(slew_duration_s) and slew_duration_s > 0):
            raise ParameterError(f"slew_duration_s must be a positive finite number, got {slew_duration_s!r}")
        self.dt = float(dt)
        self.slew_duration_s = float(slew_duration_s)
        self.reset()

    def reset(self) -> None:
        """At rest at 0 with set point 0."""
        self._profile = QuinticProfile(0.0, self.slew_duration_s, 0.0, 0.0)
        self._setpoint = 0.0
        self._t = 0.0

    def step(self, r: float) -> float:
        """The reference at this sample (rad) for the set point ``r`` (rad); the clock then advances by dt."""
        if r != self._setpoint:
            p, v, a = self._profile.evaluate(self._t)
            self._profile = QuinticProfile(self._t, self.slew_duration_s, p, float(r), v, a)
            self._setpoint = float(r)
        p = self._profile.evaluate(self._t)[0]
        self._t += self.dt
        return p


class Observer:
    """The observation of one sample from the measurement y and the set point r.

    ``observe(y, r)`` returns, shape (8,) float64 (names in ``OBSERVATION_NAMES``): [hub angle (rad), payload
    tangential position (m), payload yaw (rad)] with each lost channel held at its last received value (0
    before the first), a validity flag per channel (1.0 if this sample's value arrived, 0.0 if it is held),
    the set point r (rad) and the shaped reference (rad, ``SlewReference``). Call it once per sample.
    """

    def __init__(self, dt: float, slew_duration_s: float = 3.0) -> None:
        self.reference = SlewReference(dt, slew_duration_s)
        self.reset()

    def reset(self) -> None:
        self.reference.reset()
        self._held = [0.0, 0.0, 0.0]
        self.last_reference = 0.0

    def observe(self, y: np.ndarray, r: float) -> np.ndarray:
        held = self._held
        flags = [1.0, 1.0, 1.0]
        for i, v in enumerate(y.tolist()):
            if math.isfinite(v):
                held[i] = v
            else:
                flags[i] = 0.0
        ref = self.last_reference = self.reference.step(r)
        return np.array([*held, *flags, r, ref])


def measurement_of(obs: np.ndarray) -> tuple[np.ndarray, float]:
    """(y, r) for a flexarm controller from an observation: y of shape (3,) with NaN where the flag says the
    value is held (as the engine gives it), and the set point r (rad)."""
    obs = np.asarray(obs, dtype=float)
    if obs.shape != (len(OBSERVATION_NAMES),):
        raise ParameterError(f"obs must have shape ({len(OBSERVATION_NAMES)},) ({', '.join(OBSERVATION_NAMES)}), "
                             f"got {obs.shape}")
    y = obs[:3].copy()
    y[obs[3:6] < 0.5] = math.nan
    return y, float(obs[6])
