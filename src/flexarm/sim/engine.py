"""The closed-loop engine: truth plant, sensors and a controller, sample by sample, with timed events.

One control period k (t_k = t_0 + k·T_s), as in physics.md §4:

1. the truth plant's outputs at t_k (``TruthPlant.outputs``) are read by the sensors (seeded noise,
   vision latency, dropped frames; a scheduled vision dropout turns the frame into NaN);
2. the controller gets ``controller_outputs(reading)`` = [hub angle, payload tangential position, payload
   yaw] and the set point r_k, and returns the torque command u_k;
3. the plant integrates one period holding sat(u_k) (zero-order hold, ``TruthPlant.advance``).

``ClosedLoop`` is this loop one control period at a time, stepped by a torque from anywhere (a Gymnasium
environment, a user's loop); ``simulate`` drives it with a controller object.

Scenario events act at the first sample at or after their time (release, lock, set point, vision dropout);
impulses are scheduled on the plant at their exact time. The pendulum angle (true and potentiometer) is
logged and never given to the controller.

The controller protocol
-----------------------
A controller is any object with

- ``dt`` : float, its sample period in s (must equal the apparatus' control period);
- ``reset()`` : return to the state right after construction (the engine calls it before the first sample);
- ``step(y, r) -> float`` : the torque command (N·m) for this period, from y, shape (3,) = [hub angle (rad),
  payload tangential position (m), payload yaw (rad)] (NaN where a vision frame was lost) and the
  payload-angle set point r (rad about the hub axis). It must return a finite number.

Optional, read after every ``step``:

- ``reference`` : float, the shaped payload-angle reference used at this step (rad); logged. Without it the
  set point itself is logged as the reference.
- ``active_name`` : str, which controller or design is in use now (logged per sample); otherwise ``name``,
  otherwise the class name.
- ``drain_events()`` -> list, or an ``events`` list attribute (new entries are collected): the controller's
  own decisions, as typed events with a ``to_dict()`` (``flexarm.adapt.events``) or as dicts (``event_dict``
  reads both). Each should carry ``kind`` (``"detect"``, ``"swap"``, ``"revert"``, …) and any evidence; a
  ``"swap"`` should carry ``identified_frequency_hz`` (the run metrics read it). The engine adds ``time_s``
  (the sample time, unless given), ``sample`` and ``source = "controller"``. ``drain_events``
  is preferred when both exist.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..errors import ParameterError, SimulationError
from ..plant.sensors import SensorReading, SensorSuite, controller_outputs
from ..plant.truth import TruthPlant
from .actions import _EVENT_TYPES, Event, Impulse, Lock, Release, SetPoint, VisionDropout
from .signals import SIGNALS, ClosedLoopLog, RunEvent, Signals

__all__ = [
    "MAX_SAMPLES",
    "SIGNALS",
    "ClosedLoop",
    "ClosedLoopLog",
    "Controller",
    "Event",
    "Impulse",
    "Lock",
    "Release",
    "RunEvent",
    "SetPoint",
    "Signals",
    "VisionDropout",
    "event_dict",
    "simulate",
]

_EPS = 1e-9

MAX_SAMPLES = 2_000_000
"""Most samples a ``ClosedLoop`` (and so ``simulate``) runs: ``simulate``'s log is MAX_SAMPLES x 22 float64
(336 MiB), 9.3 hours of simulated time at R1's 60 Hz. A longer run is refused before anything is allocated."""


@runtime_checkable
class Controller(Protocol):
    """What the engine needs of a controller (see the module docstring for the optional attributes)."""

    dt: float

    def reset(self) -> None: ...

    def step(self, y: np.ndarray, r: float) -> float: ...


def _event_sample(t_event: float, t0: float, dt: float) -> int:
    """Index of the first sample at or after ``t_event`` (times measured from the run's start t0)."""
    return max(0, math.ceil((t_event - t0) / dt - _EPS))


class ClosedLoop:
    """The engine one control period at a time: the plant, its sensors and the scenario, stepped by a torque.

    ``simulate`` is this loop driven by a controller object; a Gymnasium environment (``flexarm.envs``) or a
    user's own loop drives it with torques from elsewhere. Construction schedules the events (impulses go
    onto the plant at once) and takes the first reading; then each ``step(u)`` logs sample k with the
    torque u, integrates one period holding sat(u) (not after the last sample) and reads sample k + 1.

    Parameters
    ----------
    plant : TruthPlant
        Advanced in place; its clock at construction is the run's t = 0 (event times are relative to it).
    sensors : SensorSuite
        Read once per sample with its own generator (seed it for a reproducible run).
    duration_s : float
        Samples t = 0, T_s, …, duration_s (``n_samples`` = round(duration_s / T_s) + 1, at most ``MAX_SAMPLES``).
    events : sequence of Impulse, Release, Lock, SetPoint, VisionDropout
    initial_setpoint_rad : float
        Set point before the first ``SetPoint`` (rad).

    Attributes
    ----------
    n_samples : int
    sample : int
        Index k of the sample whose measurement is ``y`` (n_samples once the last one has been stepped).
    y : ndarray, shape (3,)
        The measurement a controller is given at sample k: [hub angle (rad), payload tangential position (m),
        payload yaw (rad)], NaN where the vision frame was lost (a fresh array per sample).
    setpoint : float
        The payload-angle set point r_k (rad).
    reading : SensorReading
        Every sensor at sample k (the potentiometer too: for logging, never for a controller).
    truth : dict
        ``TruthPlant.outputs()`` at sample k (the true pendulum angle ``phi`` too).
    """

    def __init__(self, plant: TruthPlant, sensors: SensorSuite, *, duration_s: float, events: Sequence[Event] = (),
                 initial_setpoint_rad: float = 0.0) -> None:
        if not isinstance(plant, TruthPlant):
            raise ParameterError(f"plant must be a TruthPlant, got {type(plant).__name__}")
        if not isinstance(sensors, SensorSuite):
            raise ParameterError(f"sensors must be a SensorSuite, got {type(sensors).__name__}")
        if isinstance(duration_s, bool) or not isinstance(duration_s, int | float) or not duration_s > 0 \
                or not math.isfinite(duration_s):
            raise ParameterError(f"duration_s must be a positive finite number, got {duration_s!r}")
        events = list(events)
        for ev in events:
            if not isinstance(ev, _EVENT_TYPES):
                raise ParameterError(f"events must be Impulse, Release, Lock, SetPoint or VisionDropout, got {ev!r}")
            if isinstance(ev, Release | Lock) and plant.payload.kind != "pendulum":
                raise ParameterError(f"{type(ev).__name__} at {ev.time_s} s: a rigid payload has no pendulum")
        self.plant, self.sensors = plant, sensors
        self.duration_s = float(duration_s)
        dt = self.dt = plant.dt
        t0 = self._t0 = plant.t
        n = self.n_samples = round(duration_s / dt) + 1
        if n > MAX_SAMPLES:
            raise ParameterError(f"duration_s = {duration_s!r} s is {n:,} samples at {1 / dt:g} Hz; the log holds at "
                                 f"most MAX_SAMPLES = {MAX_SAMPLES:,} ({MAX_SAMPLES * len(SIGNALS) * 8 / 2**20:.0f} "
                                 f"MiB), {(MAX_SAMPLES - 1) * dt:.0f} s at this rate")
        self._radius = plant.model.pad_radius_m
        self._limit = plant.model.torque_limit

        # Schedules: set point per sample, forced vision dropouts, and actions at sample instants.
        setpoint = self._setpoints = np.full(n, float(initial_setpoint_rad))
        forced = self._forced_dropout = np.zeros(n, dtype=bool)
        actions: dict[int, list[tuple[Event, dict[str, Any]]]] = {}
        self._events: list[RunEvent] = []
        for ev in sorted(events, key=lambda e: e.time_s):
            k = _event_sample(t0 + ev.time_s, t0, dt)
            if isinstance(ev, Impulse):
                if ev.time_s <= duration_s:
                    plant.apply_impulse(ev.impulse_n_s, start_s=t0 + ev.time_s, duration_s=ev.duration_s)
                    self._events.append(RunEvent.from_dict({"time_s": float(ev.time_s), "kind": ev.kind,
                                                            "source": "scenario", **ev.details()}, event=ev))
                continue
            if k >= n:
                continue
            extra: dict[str, Any] = {}
            if isinstance(ev, SetPoint):
                setpoint[k:] = ev.setpoint_rad
            elif isinstance(ev, VisionDropout):
                k1 = min(n, _event_sample(t0 + ev.time_s + ev.duration_s, t0, dt))
                forced[k:k1] = True
                extra["n_samples"] = k1 - k
            actions.setdefault(k, []).append((ev, extra))
        self._actions = actions
        self._previous_setpoint = float(initial_setpoint_rad)
        self._data = np.empty((n, len(SIGNALS)))
        self._controller_names: list[str] = []
        self._code_of: dict[str, int] = {}
        self.sample = 0
        self._sense()

    @property
    def done(self) -> bool:
        """True once every sample has been stepped."""
        return self.sample >= self.n_samples

    @property
    def time_s(self) -> float:
        """Time of sample k since the start of the run (s)."""
        return self.sample * self.dt

    def _sense(self) -> None:
        """Scenario actions at sample k, then the sensors."""
        k = self.sample
        plant = self.plant
        if k in self._actions:
            for ev, extra in self._actions[k]:
                entry: dict[str, Any] = {"time_s": float(ev.time_s), "kind": ev.kind, "source": "scenario",
                                         "sample": k, **ev.details(), **extra}
                if isinstance(ev, Release):
                    entry["pendulum_angle_rad"] = plant.outputs()["phi"]
                    plant.release()
                elif isinstance(ev, Lock):
                    entry["pendulum_angle_rad"] = plant.outputs()["phi"]
                    plant.lock()
                elif isinstance(ev, SetPoint):
                    entry["previous_setpoint_rad"] = self._previous_setpoint
                    entry["setpoint_m"] = self._radius * ev.setpoint_rad
                    entry["previous_setpoint_m"] = self._radius * self._previous_setpoint
                    self._previous_setpoint = ev.setpoint_rad
                self._events.append(RunEvent.from_dict(entry, event=ev))
        out = self.truth = plant.outputs()
        reading = self.sensors.read(out)
        if self._forced_dropout[k] and reading.vision_valid:
            nan = math.nan
            reading = SensorReading(reading.hub_angle, nan, nan, nan, reading.pendulum_angle, False)
        self.reading = reading
        self.y = controller_outputs(reading, self._radius)
        self.setpoint = float(self._setpoints[k])

    def step(self, u: float, *, reference: float | None = None, controller: str = "",
             events: Sequence[Any] = ()) -> tuple[float, ...]:
        """Log sample k with the torque command ``u`` (N·m), hold sat(u) over one period, read sample k + 1.

        Parameters
        ----------
        u : float
            Torque command (N·m, finite); the motor applies it clipped to its limit.
        reference : float, optional
            The shaped payload-angle reference at this sample (rad), logged (default: the set point).
        controller : str
            Name of the controller in use (logged per sample in ``active_controller``).
        events : sequence of typed events or dicts
            The controller's decisions at this sample (see the module docstring), logged as ``RunEvent`` with
            ``time_s`` (the sample time unless given), ``sample`` and ``source = "controller"``.

        Returns
        -------
        tuple of float
            The row logged for sample k, in the order of ``SIGNALS`` (the truth at t_k, y_k, the torques).
        """
        k = self.sample
        if k >= self.n_samples:
            raise SimulationError(f"the run is over: all {self.n_samples} samples have been stepped")
        u = float(u)
        if not math.isfinite(u):
            raise SimulationError(f"the torque command must be finite, got {u!r} at t = {k * self.dt:.4f} s")
        t = self._t0 + k * self.dt
        r = self.setpoint
        ref = r if reference is None else float(reference)
        code = self._code_of.get(controller)
        if code is None:
            code = self._code_of[controller] = len(self._controller_names)
            self._controller_names.append(controller)
        for ev in events:
            entry = {"time_s": t, "kind": "controller", **event_dict(ev)}
            entry["time_s"] = float(entry["time_s"])
            entry.setdefault("source", "controller")
            entry["sample"] = k
            self._events.append(RunEvent.from_dict(entry, event=None if isinstance(ev, Mapping) else ev))
        # -- log this sample (truth at t_k, the measurement y_k, the torque held over [t_k, t_k+1))
        out, reading, y = self.truth, self.reading, self.y
        limit, radius = self._limit, self._radius
        u_applied = min(max(u, -limit), limit)
        theta = out["theta"]
        px, py = out["pad_x"], out["pad_y"]
        bearing = math.atan2(py, px)
        bearing = theta + (bearing - theta + math.pi) % (2.0 * math.pi) - math.pi
        pos = radius * bearing
        pos_ref = radius * ref
        row = (t - self._t0, r, ref, theta, px, py, pos, radius * r, pos_ref, pos - pos_ref, out["pad_yaw"],
               out["deflection"], out["phi"], reading.pendulum_angle, y[0], y[1], y[2], u, u_applied,
               1.0 if reading.vision_valid else 0.0, 1.0 if self.plant.locked else 0.0, code)
        self._data[k] = row
        self.sample = k + 1
        # -- the plant over one period (not after the last logged sample), and the next reading
        if k < self.n_samples - 1:
            self.plant.advance(u)
            self._sense()
        return row

    def row(self, k: int = -1) -> np.ndarray:
        """The logged row of sample k (default: the last one stepped), shape (n_signals,) (a view)."""
        if k < 0:
            k += self.sample
        if not 0 <= k < self.sample:
            raise IndexError(f"sample {k} has not been stepped (0 … {self.sample - 1})")
        return self._data[k]

    def log(self, *, wall_time_s: float = math.nan) -> ClosedLoopLog:
        """The log of the samples stepped so far (all of them once ``done``)."""
        events = sorted(self._events, key=lambda e: e.time_s)  # stable: scenario actions stay first
        names = tuple(self._controller_names)
        signals = Signals(data=self._data[:self.sample].copy(), names=tuple(s[0] for s in SIGNALS),
                          units=tuple(s[1] for s in SIGNALS), descriptions=tuple(s[2] for s in SIGNALS),
                          controller_names=names)
        return ClosedLoopLog(signals=signals, events=events, wall_time_s=wall_time_s)


def event_dict(event: Any) -> dict[str, Any]:
    """A controller's decision as the dict the log keeps: ``event.to_dict()`` for a typed event
    (``flexarm.adapt.events``), a copy for a mapping; anything else is refused (``SimulationError``)."""
    to_dict = getattr(event, "to_dict", None)
    if callable(to_dict):
        return dict(to_dict())
    if isinstance(event, Mapping):
        return dict(event)
    raise SimulationError(f"a controller event must be a typed event with to_dict() or a dict, got {event!r}")


def simulate(plant: TruthPlant, sensors: SensorSuite, controller: Controller, *, duration_s: float,
             events: Sequence[Event] = (), initial_setpoint_rad: float = 0.0,
             progress: Callable[[float, float], None] | None = None) -> ClosedLoopLog:
    """Run the closed loop for ``duration_s`` from the plant's current state (a ``ClosedLoop`` driven by
    ``controller``).

    Parameters
    ----------
    plant : TruthPlant
        Advanced in place; its clock at entry is the run's t = 0 (event times are relative to it).
    sensors : SensorSuite
        Read once per sample with its own generator (seed it for a reproducible run).
    controller : Controller
        See the module docstring; ``reset()`` is called first. ``controller.dt`` must equal ``plant.dt``.
    duration_s : float
        Samples are logged at t = 0, T_s, …, duration_s (n = round(duration_s / T_s) + 1 samples, at most
        ``MAX_SAMPLES``).
    events : sequence of Impulse, Release, Lock, SetPoint, VisionDropout
    initial_setpoint_rad : float
        Set point before the first ``SetPoint`` (rad).
    progress : callable (t_s, duration_s) -> None, optional
        Called about 100 times during the run and once at the end.

    Returns
    -------
    ClosedLoopLog
        ``signals`` (see ``SIGNALS``; shape (n, 22)), ``events`` (dicts with ``time_s``, ``kind``,
        ``source`` and details, sorted by time) and ``wall_time_s``.
    """
    if not isinstance(plant, TruthPlant):
        raise ParameterError(f"plant must be a TruthPlant, got {type(plant).__name__}")
    for attr in ("dt", "reset", "step"):
        if not hasattr(controller, attr):
            raise ParameterError(f"controller must have dt, reset() and step(y, r); {type(controller).__name__} "
                                 f"has no {attr!r}")
    if not math.isclose(float(controller.dt), plant.dt, rel_tol=1e-9):
        raise ParameterError(f"controller.dt = {controller.dt!r} s differs from the plant's control period "
                             f"{plant.dt!r} s")
    loop = ClosedLoop(plant, sensors, duration_s=duration_s, events=events,
                      initial_setpoint_rad=initial_setpoint_rad)
    n = loop.n_samples
    dt = plant.dt

    controller.reset()  # before looking up its optional attributes: reset may rebuild them
    fallback_name = str(getattr(controller, "name", type(controller).__name__))
    drain = getattr(controller, "drain_events", None)
    drain = drain if callable(drain) else None
    listed = getattr(controller, "events", None) if drain is None else None
    listed = listed if isinstance(listed, list) else None
    has_reference = hasattr(controller, "reference")
    every = max(1, n // 100)

    n_listed = len(listed) if listed is not None else 0
    start = time.perf_counter()
    for k in range(n):
        u = controller.step(loop.y, loop.setpoint)
        try:
            u = float(u)
        except (TypeError, ValueError):
            raise SimulationError(f"controller {fallback_name!r} returned {u!r} at t = {k * dt:.4f} s; "
                                  "step(y, r) must return a float") from None
        if not math.isfinite(u):
            raise SimulationError(f"controller {fallback_name!r} returned a non-finite torque {u!r} at "
                                  f"t = {k * dt:.4f} s")
        ref = float(controller.reference) if has_reference else None
        name = getattr(controller, "active_name", None) or fallback_name
        # -- controller events
        if drain is not None:
            new = drain()
        elif listed is not None and len(listed) > n_listed:
            new = listed[n_listed:]
            n_listed = len(listed)
        else:
            new = None
        loop.step(u, reference=ref, controller=name, events=new or ())
        if progress is not None and (k % every == 0 or k == n - 1):
            progress(k * dt, float(duration_s))
    wall = time.perf_counter() - start
    return loop.log(wall_time_s=wall)
