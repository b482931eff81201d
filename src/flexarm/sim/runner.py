"""``flexarm.sim.run``: one named experiment with one controller, from parameters to signals and metrics.

    >>> import flexarm as fa
    >>> ctrl = fa.controllers.make_controller("nominal", fa.Apparatus.reference())
    >>> result = fa.sim.run("disturbance", controller=ctrl, seed=0, duration_s=9.0)
    >>> result.metrics.scenario, result.signals["payload_error_m"].shape
    ('disturbance', (541,))

``run`` takes any object that follows the controller protocol of ``flexarm.sim.engine``, and knows no
controller names: a name ('nominal', 'oracle', 'adaptive', ...) is the registry's, ``flexarm.controllers``,
whose ``run`` (``flexarm.run``) resolves it for the run (``prepare``) and then calls this one.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..params import Apparatus, Payload
from ..plant.sensors import SensorSuite
from ..plant.truth import TruthPlant
from .engine import Controller, RunEvent, Signals, simulate
from .metrics import Metrics, jsonable, run_metrics
from .scenarios import Scenario, as_scenario

__all__ = ["DEFAULT_FLOATING_FREQUENCY_HZ", "Prepared", "RunResult", "prepare", "run"]

DEFAULT_FLOATING_FREQUENCY_HZ = 1.8
"""The default payload: a free pendulum floating at 1.8 Hz, mid-range of the paper's 1.2–2.5 Hz."""

@dataclass(frozen=True, eq=False)
class RunResult:
    """One closed-loop run.

    Attributes
    ----------
    signals : Signals
        Time-first log, ``signals["pendulum_angle_rad"]`` etc. (see ``flexarm.sim.engine.SIGNALS``).
    events : list of RunEvent
        Scenario and controller events in time order (``flexarm.sim.signals.RunEvent``: ``time_s``, ``kind``,
        ``source``, ``sample``, ``details``, the recorded ``event``); ``to_dict()`` is JSON-serialisable.
    metrics : Metrics
        See ``flexarm.sim.metrics.run_metrics`` (a frozen record; ``metrics.to_dict()`` is JSON-serialisable).
    scenario : Scenario
        The scenario as run (after ``duration_s`` / locking / rigid-payload adjustments).
    controller : str
        The controller's name: ``run``'s ``name``, else the object's ``name`` ('nominal', 'adaptive', ...; the
        registry's name when ``flexarm.run`` resolved one).
    controller_object : object
        The controller itself, in its state at the end of the run (e.g. the regulator's identification
        history, for Figure 5).
    apparatus : Apparatus
    payload : Payload
        The payload as given (its lock state during the run follows the scenario).
    seed : int or list of int
        Entropy of the seed sequence the sensor noise was drawn from (a rerun with
        ``seed=numpy.random.SeedSequence(result.seed)``, or ``seed=result.seed`` when it is an int, repeats
        the run exactly).
    """

    signals: Signals
    events: list[RunEvent]
    metrics: Metrics
    scenario: Scenario
    controller: str
    controller_object: Any
    apparatus: Apparatus
    payload: Payload
    seed: int | list[int]


@dataclass(frozen=True)
class Prepared:
    """A run's scenario as it will run and its payload, before any controller: what a registry needs to
    design the controller for it (``flexarm.controllers.run``)."""

    scenario: Scenario
    apparatus: Apparatus
    payload: Payload
    plant_payload: Payload
    floating_frequency_hz: float | None
    pendulum_free: bool


def prepare(scenario: str | Scenario = "disturbance", *, apparatus: Apparatus | None = None,
            payload: Payload | None = None, duration_s: float | None = None, payload_locked: bool = False,
            vision_dropouts: tuple[tuple[float, float], ...] = ()) -> Prepared:
    """The scenario after ``duration_s`` / locking / rigid-payload adjustments, and the payload (see ``run``)."""
    arm = Apparatus.reference() if apparatus is None else apparatus
    if not isinstance(arm, Apparatus):
        raise ParameterError(f"apparatus must be an Apparatus, got {type(arm).__name__}")
    pay = Payload.pendulum(DEFAULT_FLOATING_FREQUENCY_HZ) if payload is None else payload
    if not isinstance(pay, Payload):
        raise ParameterError(f"payload must be a Payload, got {type(pay).__name__}")
    sc = as_scenario(scenario, duration_s=duration_s)
    if vision_dropouts:
        sc = sc.with_vision_dropouts(tuple(vision_dropouts))
    # The payload during the run.
    if pay.kind == "rigid":
        sc = sc.without_pendulum_events()
        plant_payload = pay
    elif pay.is_locked:
        sc = sc.locked().replace(hold_angle_rad=pay.lock_angle_rad)
        plant_payload = pay
    else:
        if payload_locked:
            sc = sc.locked()
        plant_payload = pay.locked(sc.hold_angle_rad)
    sc.check_duration()
    return Prepared(scenario=sc, apparatus=arm, payload=pay, plant_payload=plant_payload,
                    floating_frequency_hz=pay.floating_frequency(arm),
                    pendulum_free=sc.releases and pay.kind == "pendulum")


def _seed_sequence(seed: int | np.random.SeedSequence | None) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if seed is None or (isinstance(seed, int | np.integer) and not isinstance(seed, bool) and seed >= 0):
        return np.random.SeedSequence(seed)
    raise ParameterError(f"seed must be a non-negative integer, a SeedSequence or None, got {seed!r}")


def run(scenario: str | Scenario = "disturbance", *, apparatus: Apparatus | None = None,
        payload: Payload | None = None, controller: Controller, name: str | None = None,
        seed: int | np.random.SeedSequence | None = 0, duration_s: float | None = None,
        payload_locked: bool = False, vision_dropouts: tuple[tuple[float, float], ...] = (), n_modes: int = 4,
        progress: Callable[[float, float], None] | None = None) -> RunResult:
    """Run a scenario in closed loop and compute its metrics.

    Parameters
    ----------
    scenario : {'disturbance', 'drop-and-slew'} or Scenario
        A named scenario with its default timings (``flexarm.sim.scenarios``), or one built by
        ``disturbance(...)`` / ``drop_and_slew(...)``.
    apparatus : Apparatus, optional
        Default: R1 (``Apparatus.reference()``).
    payload : Payload, optional
        Default: a pendulum floating at 1.8 Hz. A free pendulum is locked and released as the scenario says;
        a pendulum passed ``.locked(angle)`` stays locked at that angle all run; a rigid payload ignores the
        scenario's release.
    controller : controller object
        Any object of the controller protocol (``flexarm.sim.engine.Controller``); a name is refused (the
        registry's ``flexarm.run`` takes names).
    name : str, optional
        The controller's name in the result and metrics (default: its ``name`` attribute, else its type).
    seed : int, SeedSequence or None
        Seed of the sensor noise (SPEC 7). None draws fresh entropy (recorded in ``RunResult.seed``).
    duration_s : float, optional
        Override the scenario's duration (s): after every event of the scenario, and at most
        ``flexarm.sim.scenarios.MAX_DURATION_S`` (one hour); ``Scenario.check_duration`` says why not.
    payload_locked : bool
        Keep the pendulum locked all run (the scenario's release is removed).
    vision_dropouts : tuple of (start s, duration s)
        Bursts of lost vision frames added to the scenario.
    n_modes : int
        Beam modes of the truth model.
    progress : callable (t_s, duration_s) -> None, optional
        Progress report, about 100 calls per run.

    Returns
    -------
    RunResult
    """
    start = time.perf_counter()
    if isinstance(controller, str):
        raise ParameterError(f"controller {controller!r} is a name: flexarm.sim.run takes controller objects; "
                             "flexarm.run (the registry, flexarm.controllers) takes names")
    prep = prepare(scenario, apparatus=apparatus, payload=payload, duration_s=duration_s,
                   payload_locked=payload_locked, vision_dropouts=vision_dropouts)
    arm, pay, sc, plant_payload = prep.apparatus, prep.payload, prep.scenario, prep.plant_payload
    f_true = prep.floating_frequency_hz
    ctrl = controller
    name = str(getattr(controller, "name", type(controller).__name__)) if name is None else str(name)

    ss = _seed_sequence(seed)
    sensor_seed = ss.spawn(1)[0]
    plant = TruthPlant(arm, plant_payload, n_modes=n_modes)
    initial = plant.state
    plant.advance(0.0)  # load the compiled integrator outside the timed loop (first call in a process)
    plant.reset(state=initial)
    sensors = SensorSuite(arm.sensors, rng=np.random.default_rng(sensor_seed))
    setup = time.perf_counter() - start
    log = simulate(plant, sensors, ctrl, duration_s=sc.duration_s, events=sc.events, progress=progress)
    metrics = run_metrics(
        log.signals, log.events, scenario=sc.name, controller=name,
        pendulum_frequency_hz=f_true, pendulum_free=sc.releases and pay.kind == "pendulum",
        excitation_time_s=sc.excitation_time_s, slew_duration_s=sc.slew_duration_s,
        wall_time_s=log.wall_time_s, torque_limit_n_m=arm.hub.torque_limit_n_m,
    )
    entropy = ss.entropy if isinstance(ss.entropy, int) else [int(e) for e in np.atleast_1d(ss.entropy)]
    metrics = dataclasses.replace(metrics, **jsonable({
        "seed": entropy,
        "payload": pay.kind,
        "payload_locked": not (sc.releases and pay.kind == "pendulum"),
        "pendulum_length_m": pay.length(arm) if pay.kind == "pendulum" else None,
        "setup_time_s": setup,
        "real_time_factor": sc.duration_s / log.wall_time_s if log.wall_time_s > 0 else None,
    }))
    events = [RunEvent.from_dict(jsonable(e.to_dict()), event=e.event) for e in log.events]  # JSON values
    return RunResult(signals=log.signals, events=events, metrics=metrics, scenario=sc,
                     controller=name, controller_object=ctrl, apparatus=arm, payload=pay, seed=entropy)
