"""The scenario's timed actions on the closed loop: impulses, release and lock of the pendulum, set points,
vision dropouts (``flexarm.sim.engine.ClosedLoop`` schedules them)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

from ..errors import ParameterError
from ..plant.truth import half_sine_amplitude

__all__ = ["Event", "Impulse", "Lock", "Release", "SetPoint", "VisionDropout"]


def _check_time(owner: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
        raise ParameterError(f"{owner}.time_s must be a finite number >= 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Impulse:
    """A tangential half-sine force pulse at the pad CG: integral ``impulse_n_s`` (N·s) over ``duration_s``."""

    time_s: float
    impulse_n_s: float = 0.2
    duration_s: float = 0.01
    kind: ClassVar[str] = "impulse"

    def __post_init__(self) -> None:
        _check_time("Impulse", self.time_s)
        if not math.isfinite(self.impulse_n_s):
            raise ParameterError(f"Impulse.impulse_n_s must be finite, got {self.impulse_n_s!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ParameterError(f"Impulse.duration_s must be > 0, got {self.duration_s!r}")

    def details(self) -> dict[str, Any]:
        return {"impulse_n_s": self.impulse_n_s, "duration_s": self.duration_s,
                "peak_force_n": half_sine_amplitude(self.impulse_n_s, self.duration_s)}


@dataclass(frozen=True)
class Release:
    """Release the pendulum where it is (at rest relative to the pad)."""

    time_s: float
    kind: ClassVar[str] = "release"

    def __post_init__(self) -> None:
        _check_time("Release", self.time_s)

    def details(self) -> dict[str, Any]:
        return {}


@dataclass(frozen=True)
class Lock:
    """Lock the pendulum at its current angle (plastic impact, see ``TruthPlant.lock``)."""

    time_s: float
    kind: ClassVar[str] = "lock"

    def __post_init__(self) -> None:
        _check_time("Lock", self.time_s)

    def details(self) -> dict[str, Any]:
        return {}


@dataclass(frozen=True)
class SetPoint:
    """A new payload-angle set point (rad about the hub): the controller starts a slew towards it."""

    time_s: float
    setpoint_rad: float
    kind: ClassVar[str] = "slew_start"

    def __post_init__(self) -> None:
        _check_time("SetPoint", self.time_s)
        if not math.isfinite(self.setpoint_rad):
            raise ParameterError(f"SetPoint.setpoint_rad must be finite, got {self.setpoint_rad!r}")

    def details(self) -> dict[str, Any]:
        return {"setpoint_rad": self.setpoint_rad}


@dataclass(frozen=True)
class VisionDropout:
    """Every vision frame in [time_s, time_s + duration_s) is lost (NaN payload position and yaw)."""

    time_s: float
    duration_s: float
    kind: ClassVar[str] = "vision_dropout"

    def __post_init__(self) -> None:
        _check_time("VisionDropout", self.time_s)
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ParameterError(f"VisionDropout.duration_s must be > 0, got {self.duration_s!r}")

    def details(self) -> dict[str, Any]:
        return {"duration_s": self.duration_s}


Event = Impulse | Release | Lock | SetPoint | VisionDropout
_EVENT_TYPES = (Impulse, Release, Lock, SetPoint, VisionDropout)
