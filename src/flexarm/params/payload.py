"""The payload: rigid, or a pendulum of given floating frequency (or length), locked at an angle or free."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..errors import ParameterError
from .apparatus import Apparatus
from .sections import _check_number

__all__ = ["Payload"]


@dataclass(frozen=True)
class Payload:
    """What the pad carries: a rigid payload, or a pendulum (locked at an angle, or free).

    Use the constructors: ``Payload.rigid()``, ``Payload.pendulum(floating_frequency_hz=1.8)`` (or
    ``length_m=...``), then ``.locked(angle_rad)`` / ``.released()``. The pendulum length is resolved against
    an apparatus (``length(apparatus)``), because the floating frequency depends on the bob and pad masses.

    Attributes
    ----------
    kind : {'rigid', 'pendulum'}
    floating_frequency_hz : float or None
        The payload parameter of the paper: frequency with the pad detached and floating, Hz.
    length_m : float or None
        Alternatively, the pendulum length itself, m.
    is_locked : bool
        Locked pendulum: a rigid payload with the bob held at ``lock_angle_rad`` from the vertical.
    lock_angle_rad : float
    """

    kind: str = "rigid"
    floating_frequency_hz: float | None = None
    length_m: float | None = None
    is_locked: bool = True
    lock_angle_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("rigid", "pendulum"):
            raise ParameterError(f"Payload.kind must be 'rigid' or 'pendulum', got {self.kind!r}")
        if self.kind == "pendulum":
            if (self.floating_frequency_hz is None) == (self.length_m is None):
                raise ParameterError("a pendulum payload needs exactly one of floating_frequency_hz or length_m, "
                                     f"got floating_frequency_hz={self.floating_frequency_hz!r}, "
                                     f"length_m={self.length_m!r}")
            if self.floating_frequency_hz is not None:
                _check_number("Payload", "floating_frequency_hz", self.floating_frequency_hz, positive=True)
            if self.length_m is not None:
                _check_number("Payload", "length_m", self.length_m, positive=True)
        a = _check_number("Payload", "lock_angle_rad", self.lock_angle_rad)
        if abs(a) >= math.pi / 2:
            raise ParameterError(f"Payload.lock_angle_rad must be within (-pi/2, pi/2), got {a!r}")
        if self.kind == "rigid" and (not self.is_locked or a != 0.0):
            raise ParameterError("a rigid payload has no pendulum to release or tilt; use Payload.pendulum(...)")

    @classmethod
    def rigid(cls) -> Payload:
        """A rigid payload: the bob is part of the pad, held at the pivot (no pendulum degree of freedom)."""
        return cls()

    @classmethod
    def pendulum(cls, floating_frequency_hz: float | None = None, *, length_m: float | None = None) -> Payload:
        """A free pendulum of the given floating frequency (Hz) or length (m)."""
        return cls(kind="pendulum", floating_frequency_hz=floating_frequency_hz, length_m=length_m,
                   is_locked=False)

    def locked(self, angle_rad: float = 0.0) -> Payload:
        """The same pendulum, mechanically locked at ``angle_rad`` from the vertical (rigid payload)."""
        if self.kind != "pendulum":
            raise ParameterError("only a pendulum payload can be locked at an angle")
        return dataclasses.replace(self, is_locked=True, lock_angle_rad=angle_rad)

    def released(self) -> Payload:
        """The same pendulum, free to swing."""
        if self.kind != "pendulum":
            raise ParameterError("a rigid payload cannot be released")
        return dataclasses.replace(self, is_locked=False, lock_angle_rad=0.0)

    @property
    def is_dynamic(self) -> bool:
        """True for a free pendulum (a degree of freedom of its own)."""
        return self.kind == "pendulum" and not self.is_locked

    def length(self, apparatus: Apparatus) -> float:
        """Pendulum length on ``apparatus``, m (0.0 for a rigid payload: bob at the pivot)."""
        if self.kind == "rigid":
            return 0.0
        if self.length_m is not None:
            lo, hi = apparatus.pendulum.min_length_m, apparatus.pendulum.pivot_height_m
            if not lo <= self.length_m < hi:
                raise ParameterError(f"Payload.length_m={self.length_m!r} is outside what the geometry allows "
                                     f"[{lo:g}, {hi:g}) m")
            return float(self.length_m)
        # __post_init__ guarantees exactly one of length_m and floating_frequency_hz for a pendulum
        return apparatus.pendulum_length_for(float(self.floating_frequency_hz))  # type: ignore[arg-type]

    def floating_frequency(self, apparatus: Apparatus) -> float | None:
        """Floating frequency on ``apparatus``, Hz (None for a rigid payload)."""
        if self.kind == "rigid":
            return None
        if self.floating_frequency_hz is not None:
            apparatus.pendulum_length_for(self.floating_frequency_hz)  # validates the geometry
            return float(self.floating_frequency_hz)
        return apparatus.floating_frequency_for(self.length(apparatus))
