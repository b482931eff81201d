"""Sensor models (physics.md §4): hub encoder, vision of the pad target, pendulum potentiometer.

- Hub encoder: quantised to 2 pi / counts_per_rev, no latency.
- Vision: inertial x, y and yaw of the pad target with white noise, optional constant bias, a latency of
  whole frames (the value reported at step k is the state at step k − latency) and optional dropped frames,
  reported as NaN.
- Pendulum potentiometer: noisy pendulum angle, for logging only. ``controller_outputs`` never reads it.

The controller and the identifier see ``controller_outputs(reading)``: [hub angle (rad), payload tangential
position (m), payload yaw (rad)], the tangential position being the arc R_c · atan2(y, x) (physics.md §4),
which linearises to the ``y_pad`` output of ``flexarm.plant.linearize``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..params import Sensors

__all__ = ["CONTROLLER_OUTPUT_NAMES", "SensorReading", "SensorSuite", "controller_outputs"]

CONTROLLER_OUTPUT_NAMES = ("theta", "y_pad", "psi_pad")


@dataclass(frozen=True)
class SensorReading:
    """One sample of every sensor. Vision fields are NaN when the frame was dropped.

    Attributes
    ----------
    hub_angle : float          encoder, rad
    pad_x, pad_y : float       vision, inertial position of the pad target, m
    pad_yaw : float            vision, inertial yaw, rad
    pendulum_angle : float     potentiometer, rad (logging only)
    vision_valid : bool
    """

    hub_angle: float
    pad_x: float
    pad_y: float
    pad_yaw: float
    pendulum_angle: float
    vision_valid: bool


class SensorSuite:
    """The sensors of the testbed, with their own random generator.

    Parameters
    ----------
    sensors : Sensors
        Noise, bias, latency, dropout and resolution (``Apparatus.sensors``).
    rng : numpy.random.Generator or int or None
        Source of the sensor noise (SPEC 7): a Generator, or a seed for ``numpy.random.default_rng``.
    """

    def __init__(self, sensors: Sensors, *, rng: np.random.Generator | int | None = None) -> None:
        self.params = sensors
        self._seed = rng
        self.reset(rng=rng)

    def reset(self, *, rng: np.random.Generator | int | None = None) -> None:
        """Empty the latency buffer and restart the noise from ``rng`` (or the constructor's)."""
        src = self._seed if rng is None else rng
        self.rng = src if isinstance(src, np.random.Generator) else np.random.default_rng(src)
        self._buffer: deque[tuple[float, float, float]] = deque(maxlen=self.params.vision_latency_frames + 1)

    def read(self, truth: dict[str, float]) -> SensorReading:
        """Sample every sensor given the true outputs of ``TruthPlant.outputs()`` at this instant."""
        p = self.params
        quantum = 2.0 * math.pi / p.encoder_counts_per_rev
        hub = round(truth["theta"] / quantum) * quantum
        current = (truth["pad_x"], truth["pad_y"], truth["pad_yaw"])
        if not self._buffer:
            self._buffer.extend([current] * p.vision_latency_frames)  # at start the camera shows the initial pose
        self._buffer.append(current)
        x, y, yaw = self._buffer[0]
        noise = self.rng.standard_normal(4)
        dropped = p.vision_dropout_probability > 0.0 and self.rng.random() < p.vision_dropout_probability
        pend = truth["phi"] + p.pendulum_noise_rad * noise[3]
        if dropped:
            return SensorReading(hub, math.nan, math.nan, math.nan, pend, False)
        return SensorReading(
            hub_angle=hub,
            pad_x=x + p.vision_bias_x_m + p.vision_position_noise_m * noise[0],
            pad_y=y + p.vision_bias_y_m + p.vision_position_noise_m * noise[1],
            pad_yaw=yaw + p.vision_bias_yaw_rad + p.vision_yaw_noise_rad * noise[2],
            pendulum_angle=pend,
            vision_valid=True,
        )


def controller_outputs(reading: SensorReading, pad_radius_m: float) -> np.ndarray:
    """[hub angle, payload tangential position, payload yaw], shape (3,): what a controller may use.

    The tangential position is the arc R_c · angle(x, y), unwrapped next to the hub angle so that slews past
    ±pi stay continuous. A dropped vision frame gives NaN in the last two entries.
    """
    theta = reading.hub_angle
    if not reading.vision_valid:
        return np.array([theta, math.nan, math.nan])
    bearing = math.atan2(reading.pad_y, reading.pad_x)
    bearing = theta + (bearing - theta + math.pi) % (2.0 * math.pi) - math.pi
    return np.array([theta, pad_radius_m * bearing, reading.pad_yaw])
