"""The closed-loop engine, the scenarios and their metrics.

``run(scenario, apparatus=..., payload=..., controller=..., seed=...)`` runs a named experiment
(``"disturbance"``, ``"drop-and-slew"``) with a controller object (names are the registry's: ``flexarm.run``)
and returns a ``RunResult`` with ``signals``, ``events`` (``RunEvent`` records) and
``metrics``; ``simulate`` is the engine underneath, for any plant, sensor suite and controller, and ``ClosedLoop`` the
same engine one control period at a time (stepped by torques from anywhere: ``flexarm.envs``).
"""

from . import engine, metrics, runner, scenarios
from .engine import (
    SIGNALS,
    ClosedLoop,
    ClosedLoopLog,
    Controller,
    Impulse,
    Lock,
    Release,
    RunEvent,
    SetPoint,
    Signals,
    VisionDropout,
    simulate,
)
from .metrics import Metrics
from .runner import DEFAULT_FLOATING_FREQUENCY_HZ, Prepared, RunResult, prepare, run
from .scenarios import SCENARIOS, Scenario, disturbance, drop_and_slew, get_scenario

__all__ = [
    "DEFAULT_FLOATING_FREQUENCY_HZ",
    "SCENARIOS",
    "SIGNALS",
    "ClosedLoop",
    "ClosedLoopLog",
    "Controller",
    "Impulse",
    "Lock",
    "Metrics",
    "Prepared",
    "Release",
    "RunEvent",
    "RunResult",
    "Scenario",
    "SetPoint",
    "Signals",
    "VisionDropout",
    "disturbance",
    "drop_and_slew",
    "engine",
    "get_scenario",
    "metrics",
    "prepare",
    "run",
    "runner",
    "scenarios",
    "simulate",
]
