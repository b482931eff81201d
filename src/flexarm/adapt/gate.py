"""The disturbance gate: unmeasured inputs (an impulse, a release) seen in a running estimator's innovations.

The model behind ESPRIT, Y = Γ X + H U (eq. 5), holds for a Hankel column only if every input acting during
its M samples is in U; an impulse on the tip (or the release of the pendulum) is an unmeasured input, and
the few columns that straddle it would dominate the subspace with a response the model cannot represent.
Such events are seen in the innovations of the running estimator (8–15 standard deviations on the hub angle
for a 0.2 N·s impulse, against < 3.5 in quiet operation): while the gate is shut the identifier is told the
samples are missing, so the straddling columns are left out, and the free response that follows is used as
it is. One closure lasts at most ``max_s``: innovations that stay large after that are the payload mode
itself (a released swing under the rigid-payload estimator), and a gate held shut by them would keep the
identifier blind to exactly what it must see. The first sample of a closure is the origin of the payload
estimate's record (``flexarm.adapt.payload_fit``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..params import Apparatus
from ..plant.actuator import at_torque_limit
from .events import Disturbance

__all__ = ["DisturbanceGate", "GateSettings"]


@dataclass(frozen=True)
class GateSettings:
    """Settings of the disturbance gate (module notes).

    Attributes
    ----------
    threshold : float
        A sample whose innovation exceeds this many running standard deviations on any channel is a disturbance.
    hold_s : float
        The gate stays shut this long after the last exceedance (s).
    max_s : float or None
        One closure lasts at most this long from its first exceedance (s; None: no limit).
    time_constant_s : float
        Time constant of the running innovation variance, updated only while the gate is open (s).
    warmup_s : float
        The innovation level is learnt this long after a start before any sample is gated (s).
    """

    threshold: float = 6.0
    hold_s: float = 0.15
    max_s: float | None = 0.3
    time_constant_s: float = 3.0
    warmup_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("threshold", "hold_s", "time_constant_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ParameterError(f"{name} must be a positive number, got {v!r}")
        if not (isinstance(self.warmup_s, int | float) and math.isfinite(self.warmup_s) and self.warmup_s >= 0):
            raise ParameterError(f"warmup_s must be >= 0, got {self.warmup_s!r}")
        if self.max_s is not None and not (math.isfinite(self.max_s) and self.max_s > 0):
            raise ParameterError(f"max_s must be > 0 or None, got {self.max_s!r}")


class DisturbanceGate:
    """Marks unmeasured disturbances from a running estimator's innovations (see the module notes).

    A sample is gated when any channel's innovation exceeds ``threshold`` running standard deviations, and for
    ``hold_s`` after the last exceedance; the running variance (time constant ``time_constant_s``) is
    learnt for ``warmup_s`` first and updated only while the gate is open.

    With ``max_s`` one closure lasts at most that long from its first exceedance: an impulse is over by
    then, and innovations that stay large are the unmodelled payload mode itself (a released pendulum
    swinging under the rigid-payload estimator), which is what the identifier must see. The gate then
    stays open until the innovations have been below the threshold for ``hold_s`` (re-armed).

    Parameters
    ----------
    apparatus : Apparatus
        For the control period (the innovations arrive once per period).
    settings : GateSettings
    """

    def __init__(self, apparatus: Apparatus, settings: GateSettings) -> None:
        if not isinstance(settings, GateSettings):
            raise ParameterError(f"settings must be a GateSettings, got {settings!r}")
        self.settings = settings
        self.dt = apparatus.timing.dt
        self.gate, self.hold_s, self.max_s = settings.threshold, settings.hold_s, settings.max_s
        self.time_constant_s, self.warmup_s = settings.time_constant_s, settings.warmup_s
        self.reset()

    def reset(self) -> None:
        self._var: np.ndarray | None = None
        self._n = 0
        self._until = -math.inf
        self._start = -math.inf
        self._armed = True
        self._quiet_since = math.inf
        self._saturated_until = -math.inf

    def saturated(self, u: float, limit: float, t: float) -> None:
        """If the torque ``u`` is at ``limit``, gate every sample before ``t + hold_s`` (for an identifier that
        nothing else protects from a saturated transient, such as the RLS baseline's; the self-tuning
        regulator's payload estimate is conditioned on the applied torque and needs no such gate)."""
        if at_torque_limit(u, limit):
            self._saturated_until = t + self.hold_s

    def __call__(self, nu: np.ndarray, t: float) -> tuple[bool, Disturbance | None]:
        """(gated, a 'disturbance' event if one starts at time ``t``) for the innovation ``nu`` (NaN = dropped)."""
        gated, event = self._innovation(nu, t)
        return gated or t < self._saturated_until, event

    def check(self, nu: np.ndarray, t: float, events: list) -> bool:
        """``self(nu, t)``, appending the 'disturbance' event (if one starts) to ``events``: True if gated."""
        gated, event = self(nu, t)
        if event is not None:
            events.append(event)
        return gated

    def _innovation(self, nu: np.ndarray, t: float) -> tuple[bool, Disturbance | None]:
        ok = np.isfinite(nu)
        if self._var is None:
            self._var = np.where(ok, nu * nu, 0.0)
            self._n = 1
            return False, None
        event = None
        warm = self._n * self.dt < self.warmup_s  # learning the innovation level
        z2 = np.where(ok, nu * nu / np.maximum(self._var, 1e-300), 0.0)
        exceeds = not warm and np.max(z2) > self.gate**2
        if exceeds:
            self._quiet_since = math.inf
        elif self._quiet_since == math.inf:
            self._quiet_since = t  # the first quiet sample after an exceedance
        if t - self._quiet_since >= self.hold_s - 1e-12:
            self._armed = True
        if exceeds and self._armed:
            if t >= self._until:
                event = Disturbance(time_s=t, innovation_sigma=float(np.sqrt(z2.max())))
                self._start = t
            self._until = t + self.hold_s
            if self.max_s is not None and self._until > self._start + self.max_s:
                self._until = self._start + self.max_s
                self._armed = False  # the closure has lasted max_s: open, and wait for quiet innovations
        if t < self._until:
            return True, event
        if exceeds:
            return False, event  # disarmed and still exceeding: open, but do not learn this as noise
        alpha = 1.0 / max(1.0, min(self._n, self.time_constant_s / self.dt))
        self._var = np.where(ok, (1 - alpha) * self._var + alpha * nu * nu, self._var)
        self._n += 1
        return False, event

