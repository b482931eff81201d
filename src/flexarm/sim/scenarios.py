"""The paper's two experiments as data: timed events for the closed-loop engine (physics.md §9).

Timings are GUESSES of physics.md §9 except where the paper fixes them (the release at rest in the
disturbance test; the 45° hold, 2 s of regulation and the release coincident with the slew command in the
drop-and-slew test).

``disturbance()`` (Figure 6)

=========  ===============================================================================
t (s)      event
=========  ===============================================================================
0          regulate with the pendulum locked at phi = 0
1.0        tangential half-sine impulse of 0.2 N·s over 10 ms at the pad (rejected, no adaptation)
5.0        release the pendulum at rest (nothing excites it: no adaptation)  — PAPER
8.0        second impulse, the excitation: detect, identify, swap, damp
25.0       end
=========  ===============================================================================

``drop_and_slew()`` (Figure 7)

=========  ===============================================================================
t (s)      event
=========  ===============================================================================
0          regulate with the pendulum locked at 45°  — PAPER
2.0        release the pendulum and command a slew of 0.4 rad (0.4 m at the pad; 3 s quintic)  — PAPER
20.0       end
=========  ===============================================================================

``payload_locked=True`` gives the same events without the release: the pendulum stays locked all run.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ..errors import ParameterError
from .engine import Event, Impulse, Lock, Release, SetPoint, VisionDropout

__all__ = ["DISTURBANCE_IMPULSE_N_S", "MAX_DURATION_S", "SCENARIOS", "Scenario", "as_scenario", "disturbance",
           "drop_and_slew", "get_scenario"]


@dataclass(frozen=True)
class Scenario:
    """A named experiment: initial pendulum state, timed events, duration.

    Attributes
    ----------
    name : str
    duration_s : float
    events : tuple of Impulse, Release, Lock, SetPoint, VisionDropout
    hold_angle_rad : float
        Angle at which the pendulum is locked at t = 0 (rad from the vertical); a ``Release(0.0)`` event
        starts it free.
    excitation_time_s : float or None
        The event that excites the pendulum (second impulse; release), from which pendulum metrics and the
        detection delay are measured.
    slew_duration_s : float
        Duration of the quintic slew a controller should use for the set-point changes (s).
    figure : str
        Which figure of the paper the scenario reproduces ('figure6', 'figure7' or '').
    """

    name: str
    duration_s: float
    events: tuple[Event, ...]
    hold_angle_rad: float = 0.0
    excitation_time_s: float | None = None
    slew_duration_s: float = 3.0
    figure: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "duration_s", _positive("Scenario.duration_s", self.duration_s))
        object.__setattr__(self, "slew_duration_s", _positive("Scenario.slew_duration_s", self.slew_duration_s))
        if abs(self.hold_angle_rad) >= math.pi / 2:
            raise ParameterError(f"Scenario.hold_angle_rad must be within (-pi/2, pi/2), got {self.hold_angle_rad!r}")
        object.__setattr__(self, "events", tuple(sorted(self.events, key=lambda e: e.time_s)))

    def check_duration(self) -> None:
        """Raise ``ParameterError`` if the run would end before one of its events, or last absurdly long.

        Every event must come before the end (an event at or after ``duration_s`` would silently not
        happen, and the metrics measured from the excitation would be meaningless); the message names the
        event and its time. ``duration_s`` may not exceed ``MAX_DURATION_S`` (one hour of simulated time).
        """
        if self.duration_s > MAX_DURATION_S:
            raise ParameterError(f"duration_s = {self.duration_s:g} s is longer than the limit of one run, "
                                 f"MAX_DURATION_S = {MAX_DURATION_S:g} s (one hour of simulated time)")
        late = [e for e in self.events if e.time_s >= self.duration_s]
        if late:
            t_last = late[-1].time_s
            what = " and ".join(_describe(e) for e in late if e.time_s == t_last)
            if self.excitation_time_s == t_last:
                what += " (the excitation)"
            raise ParameterError(f"duration_s = {self.duration_s:g} s ends before the {self.name} scenario's {what} at "
                                 f"{t_last:g} s; give duration_s > {t_last:g} s (the scenario's default is "
                                 f"{_default_duration(self.name)})")

    @property
    def releases(self) -> bool:
        """True if the pendulum is free at some time of the run."""
        return any(isinstance(e, Release) and e.time_s <= self.duration_s for e in self.events)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with fields changed (``duration_s=10.0``)."""
        return dataclasses.replace(self, **changes)

    def locked(self) -> Scenario:
        """The same scenario with the pendulum locked for the whole run (releases and locks removed)."""
        return dataclasses.replace(self, events=tuple(e for e in self.events if not isinstance(e, Release | Lock)))

    def without_pendulum_events(self) -> Scenario:
        """The same scenario for a rigid payload: no release or lock, no hold angle."""
        return dataclasses.replace(self.locked(), hold_angle_rad=0.0)

    def with_vision_dropouts(self, bursts: tuple[tuple[float, float], ...]) -> Scenario:
        """Add bursts of lost vision frames, each (start s, duration s)."""
        extra = tuple(VisionDropout(float(t), float(d)) for t, d in bursts)
        return dataclasses.replace(self, events=self.events + extra)


MAX_DURATION_S = 3600.0
"""Longest run ``flexarm.sim.run`` accepts, s: one hour of simulated time (216,001 samples, 36 MiB of log at
60 Hz; about a minute of wall time with the adaptive controller). The paper's runs last 20–25 s."""


def _describe(event: Event) -> str:
    if isinstance(event, Impulse):
        return f"impulse of {event.impulse_n_s:g} N·s"
    if isinstance(event, SetPoint):
        return f"slew to {event.setpoint_rad:g} rad"
    if isinstance(event, VisionDropout):
        return "vision dropout"
    return type(event).__name__.lower()


def _default_duration(name: str) -> str:
    factory = SCENARIOS.get(name)
    return f"{factory().duration_s:g} s" if factory is not None else "not known"


def _positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


DISTURBANCE_IMPULSE_N_S = 0.5
"""Default tip impulse of the disturbance test, N·s. physics.md §9 guesses 0.2 N·s; with R1's sensors the
payload mode that a 0.2 N·s impulse leaves is at the identifier's noise floor (measured: 0–2 detections in
15 runs), while 0.5 N·s (a 23 cm/s kick of the 2.2 kg pad, briefly saturating the 10 N·m motor) is seen."""


def disturbance(*, impulse_n_s: float = DISTURBANCE_IMPULSE_N_S, second_impulse_n_s: float | None = None,
                impulse_duration_s: float = 0.01, first_impulse_s: float = 1.0, release_s: float = 5.0,
                second_impulse_s: float = 8.0, duration_s: float = 25.0, payload_locked: bool = False) -> Scenario:
    """The disturbance-response test (Figure 6; physics.md §9).

    Parameters
    ----------
    impulse_n_s, second_impulse_n_s : float
        Integral of the tangential half-sine tip pulses (N·s); the second defaults to the first.
    impulse_duration_s : float
        Pulse duration (s).
    first_impulse_s, release_s, second_impulse_s : float
        Event times (s), in this order.
    duration_s : float
    payload_locked : bool
        Never release the pendulum (the rigid-payload control experiment: no adaptation expected).
    """
    j2 = impulse_n_s if second_impulse_n_s is None else second_impulse_n_s
    _positive("impulse_duration_s", impulse_duration_s)
    _positive("duration_s", duration_s)
    if not 0 <= first_impulse_s < release_s < second_impulse_s:
        raise ParameterError("the disturbance test needs 0 <= first_impulse_s < release_s < second_impulse_s, got "
                             f"{first_impulse_s!r}, {release_s!r}, {second_impulse_s!r}")
    events: tuple[Event, ...] = (
        Impulse(first_impulse_s, impulse_n_s, impulse_duration_s),
        Release(release_s),
        Impulse(second_impulse_s, j2, impulse_duration_s),
    )
    sc = Scenario(name="disturbance", duration_s=float(duration_s), events=events, hold_angle_rad=0.0,
                  excitation_time_s=float(second_impulse_s), figure="figure6")
    return sc.locked() if payload_locked else sc


def drop_and_slew(*, hold_angle_rad: float = math.pi / 4, release_s: float = 2.0, slew_rad: float = 0.4,
                  slew_duration_s: float = 3.0, duration_s: float = 20.0,
                  payload_locked: bool = False) -> Scenario:
    """The drop-and-slew test (Figure 7; physics.md §9).

    Parameters
    ----------
    hold_angle_rad : float
        Angle at which the pendulum is held until the release (PAPER: 45°).
    release_s : float
        Release time, which is also the start of the slew (PAPER: after 2 s of regulation).
    slew_rad : float
        Payload-angle slew about the hub (rad; 0.4 rad is 0.4 m at the R1 pad).
    slew_duration_s : float
        Duration of the quintic slew (s).
    duration_s : float
    payload_locked : bool
        Keep the pendulum locked at ``hold_angle_rad`` for the whole run.
    """
    _positive("slew_duration_s", slew_duration_s)
    _positive("duration_s", duration_s)
    if not math.isfinite(slew_rad):
        raise ParameterError(f"slew_rad must be finite, got {slew_rad!r}")
    events: tuple[Event, ...] = (Release(release_s), SetPoint(release_s, float(slew_rad)))
    sc = Scenario(name="drop-and-slew", duration_s=float(duration_s), events=events,
                  hold_angle_rad=float(hold_angle_rad), excitation_time_s=float(release_s),
                  slew_duration_s=float(slew_duration_s), figure="figure7")
    return sc.locked() if payload_locked else sc


SCENARIOS = {"disturbance": disturbance, "drop-and-slew": drop_and_slew}
"""The named scenarios: name -> factory taking keyword parameters."""


def get_scenario(name: str, *, duration_s: float | None = None, payload_locked: bool = False) -> Scenario:
    """The named scenario ('disturbance' or 'drop-and-slew') with its default timings.

    ``duration_s`` overrides the default duration; for other parameters call the factory
    (``disturbance(...)``, ``drop_and_slew(...)``).
    """
    try:
        factory = SCENARIOS[name]
    except KeyError:
        raise ParameterError(f"unknown scenario {name!r}; known scenarios: {', '.join(SCENARIOS)}") from None
    sc = factory(payload_locked=payload_locked)
    return sc if duration_s is None else sc.replace(duration_s=float(duration_s))


def as_scenario(scenario: str | Scenario, *, duration_s: float | None = None) -> Scenario:
    """A scenario given by name (``get_scenario``) or as a ``Scenario``, with ``duration_s`` (s) overriding its
    duration."""
    if isinstance(scenario, str):
        sc = get_scenario(scenario)
    elif isinstance(scenario, Scenario):
        sc = scenario
    else:
        raise ParameterError(f"scenario must be a name or a Scenario, got {scenario!r}")
    return sc if duration_s is None else sc.replace(duration_s=float(duration_s))
