"""``FlexarmEnv``: the closed-loop engine (``flexarm.sim.ClosedLoop``) as a Gymnasium environment.

A thin stateful wrapper in Gymnasium's manner: ``reset(seed=, options=)`` draws an episode's payload and
model errors from the environment's own generator (``np_random``) and builds the plant, its sensors and the
scenario; ``step(action)`` hands the torque to the engine, which logs the sample, integrates one control
period and reads the sensors. There is no second simulation loop: the engine is stepped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..errors import ParameterError, SimulationError
from ..params import Apparatus, Payload
from ..plant.sensors import SensorSuite
from ..plant.truth import TruthPlant
from ..sim.engine import SIGNALS, ClosedLoop, ClosedLoopLog
from ..sim.metrics import Metrics, run_metrics
from ..sim.scenarios import Scenario, as_scenario
from ..sweep.cases import truth_apparatus
from .observation import OBSERVATION_NAMES, Observer

__all__ = ["MAX_TRUTH_MODES", "MODEL_ERRORS", "OPTIONS", "FlexarmEnv"]

MODEL_ERRORS = ("pad_mass_error", "beam_stiffness_error", "hub_inertia_error")
"""The relative errors of the simulated arm against the design apparatus: truth = design × (1 + e), applied to
the pad mass, the beam's Young's modulus and the hub inertia (as in ``flexarm sweep`` campaigns)."""

OPTIONS = ("floating_frequency_hz", *MODEL_ERRORS, "payload_locked")
"""The keys ``reset(options=...)`` accepts."""

_COL = {name: i for i, (name, _, _) in enumerate(SIGNALS)}
_I_ERROR, _I_POSITION, _I_TORQUE, _I_TIME, _I_PHI = (
    _COL[c] for c in ("payload_error_m", "payload_position_m", "torque_applied_n_m", "time_s", "pendulum_angle_rad"))
_NO_ANNOTATION = ("policy", (), None)
MAX_TRUTH_MODES = 10
"""Most beam modes ``n_modes`` may ask of the truth model (R1's default 4 reach 153 Hz; 10 are far past the
control rate's Nyquist frequency)."""
_OBS_BOUND = 1.0e3  # finite bounds far beyond any run (rad, m): Gymnasium's checker warns on infinite ones


class FlexarmEnv(gym.Env[np.ndarray, np.ndarray]):
    """The flexible arm carrying a pendulum of unknown length, in one of the paper's two experiments.

    Registered as ``flexarm/Disturbance-v0`` (Figure 6: impulses, a release at rest, the exciting impulse;
    25 s) and ``flexarm/DropAndSlew-v0`` (Figure 7: held at 45°, released as a 0.4 rad slew starts; 20 s)
    when ``flexarm.envs`` is imported; make them with ``gymnasium.make``.

    Observation, shape (8,) float64 (``OBSERVATION_NAMES``): the three sensors as the flexarm controllers see
    them, [hub angle (rad, encoder), payload tangential position (m, vision), payload yaw (rad, vision)], a
    lost vision frame held at its last received value (0 before the first); a validity flag per channel (1.0
    if this sample's value arrived, 0.0 if it is held); the payload-angle set point r (rad); the shaped
    reference (rad): the quintic slew of ``scenario.slew_duration_s`` from where the reference is to each new
    set point, as flexarm's LQG controllers shape it. The pendulum is never observed.

    Action, shape (1,) float64 (a real number: None, complex or bool raise ``TypeError``): the hub torque
    command, N·m, within ±``apparatus.hub.torque_limit_n_m`` (10 N·m
    for R1). A command beyond the limit is applied clipped by the motor (and costed clipped).

    Reward of the step at sample k (period T_s = 1/60 s for R1):

        r_k = −T_s · [ (e_k / error_scale_m)² + torque_weight · (u_k / u_max)² ]

    with e_k the TRUE payload tangential position minus R_c times the shaped reference (m; the engine's
    ``payload_error_m``), u_k the applied torque (N·m) and u_max the motor's limit (N·m). Defaults:
    ``error_scale_m = 0.01`` m (1 cm, the slew's tolerance in the run metrics), ``torque_weight = 0.1``. The
    return is a time integral (s) of the dimensionless cost, the same at any control rate.

    Episodes: ``reset`` returns the reading at t = 0; step k applies the torque at sample k (t_k = k T_s) and
    returns the reading at k + 1. An episode has ``n_samples = round(duration_s / T_s) + 1`` steps, one per
    sample of ``flexarm.sim.run``'s log (1501 for the disturbance test); the last applies no period (the run
    ends at ``duration_s``), returns the last observation again and ``truncated = True``. Episodes never
    terminate (the truth model raising ``SimulationError`` on divergence aside).

    Parameters
    ----------
    scenario : {'disturbance', 'drop-and-slew'} or Scenario
    apparatus : Apparatus, optional
        The DESIGN apparatus (default R1): what a controller believes in. The simulated arm is it with the
        episode's model errors.
    frequency_range_hz : (float, float)
        The payload's floating frequency is drawn uniformly from it at each reset (Hz; default the paper's
        1.2–2.5 Hz).
    model_error : float
        Each of ``MODEL_ERRORS`` is drawn uniformly from [−model_error, model_error] at each reset (default
        0.1, the default campaign's ±10 %; 0 for the design apparatus itself). The nominal LQG is fragile to
        the beam's stiffness: with errors beyond about 6 % its motor may chatter at the limit (README).
    error_scale_m, torque_weight : float
        The reward's weights (see above).
    duration_s : float, optional
        Override the scenario's duration (s); as for ``flexarm.sim.run``, it must not end before one of the
        scenario's events (the excitation) nor exceed one hour (``Scenario.check_duration``).
    n_modes : int
        Beam modes of the truth model, within [1, ``MAX_TRUTH_MODES``] = [1, 10].
    render_mode : None
        No rendering (``metadata["render_modes"]`` is empty); plot ``episode_log().signals`` instead.

    Notes
    -----
    ``reset(seed=s)`` seeds ``np_random``; the payload frequency and the model errors are drawn from it (always
    all four, so that fixing one in ``options`` leaves the others as they were), and the sensor noise from its
    first spawned child, ``SeedSequence(s).spawn(1)[0]``: the noise ``flexarm.sim.run(seed=s)`` uses. So an
    episode of a flexarm controller (``ControllerPolicy``) reproduces ``flexarm.sim.run`` with the same seed,
    payload and apparatus bit for bit. ``reset()`` without a seed continues the generator (fresh draws, the
    next spawned child's noise).

    The reward's reference is the observation's. A controller's own may differ: at the sample of a swap the
    self-tuning regulator reports the next sample's reference (``LQGController.set_tracking_state`` takes the
    old controller's clock after its step), which ``flexarm.sim.run`` logs and ``annotate`` passes on to the
    log; the torques are the same.

    ``reset(options=...)`` fixes any of ``OPTIONS``: ``floating_frequency_hz`` (Hz), the three relative model
    errors, ``payload_locked`` (bool: keep the pendulum locked all episode, the false-adaptation test).

    ``info`` (fresh dicts): at reset ``floating_frequency_hz``, the model errors, ``payload_locked``,
    ``pendulum_length_m``, ``n_samples``, ``time_s`` and ``pendulum_angle_rad``; at each step ``time_s`` (of the
    returned reading), ``pendulum_angle_rad`` (TRUE angle then, rad: in ``info`` only, never in the
    observation), ``payload_error_m`` and ``torque_applied_n_m`` (of the step's sample).

    ``episode_log()`` is the engine's log of the episode and ``episode_metrics()`` its run metrics
    (``flexarm.sim.metrics.run_metrics``; a few ms, so not computed at every episode's end: ``run_episode``
    does). Which controller is in use and its swaps are the policy's business: without ``annotate`` the log
    says ``'policy'`` and no swap.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, scenario: str | Scenario = "disturbance", *, apparatus: Apparatus | None = None,
                 frequency_range_hz: tuple[float, float] = (1.2, 2.5), model_error: float = 0.1,
                 error_scale_m: float = 0.01, torque_weight: float = 0.1, duration_s: float | None = None,
                 n_modes: int = 4, render_mode: str | None = None) -> None:
        if render_mode is not None:
            raise ParameterError(f"render_mode must be None (no rendering), got {render_mode!r}")
        self.render_mode = None
        if duration_s is not None and (isinstance(duration_s, bool) or not isinstance(duration_s, int | float)):
            raise TypeError(f"duration_s must be a number of seconds or None, got {duration_s!r}")
        sc = as_scenario(scenario, duration_s=duration_s)
        sc.check_duration()  # as flexarm.sim.run: the run may not end before one of its events (the excitation)
        self.scenario = sc
        self.apparatus = Apparatus.reference() if apparatus is None else apparatus
        if not isinstance(self.apparatus, Apparatus):
            raise ParameterError(f"apparatus must be an Apparatus, got {type(self.apparatus).__name__}")
        try:
            lo, hi = (float(f) for f in frequency_range_hz)
        except (TypeError, ValueError):
            raise ParameterError(f"frequency_range_hz must be (low, high) in Hz, got {frequency_range_hz!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ParameterError(f"frequency_range_hz must be 0 < low <= high, got {frequency_range_hz!r}")
        self.apparatus.pendulum_length_for(lo)  # both ends exist on the design apparatus (raises otherwise)
        self.apparatus.pendulum_length_for(hi)
        self.frequency_range_hz = (lo, hi)
        for name, value, ok, expected in (("model_error", model_error, lambda v: 0 <= v <= 0.5, "within [0, 0.5]"),
                                          ("error_scale_m", error_scale_m, lambda v: v > 0, "> 0"),
                                          ("torque_weight", torque_weight, lambda v: v >= 0, ">= 0")):
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
                    or not ok(value):
                raise ParameterError(f"{name} must be a finite number {expected}, got {value!r}")
        self.model_error = float(model_error)
        self.error_scale_m = float(error_scale_m)
        self.torque_weight = float(torque_weight)
        if isinstance(n_modes, bool) or not isinstance(n_modes, int | np.integer):
            raise TypeError(f"n_modes must be an integer (beam modes of the truth model), got {n_modes!r} "
                            f"({type(n_modes).__name__})")
        if not 1 <= n_modes <= MAX_TRUTH_MODES:
            raise ParameterError(f"n_modes must be within [1, {MAX_TRUTH_MODES}] (beam modes of the truth model), "
                                 f"got {n_modes!r}")
        self.n_modes = int(n_modes)
        self.dt = self.apparatus.timing.dt
        self.torque_limit_n_m = self.apparatus.hub.torque_limit_n_m
        limit = self.torque_limit_n_m
        self.action_space = spaces.Box(-limit, limit, shape=(1,), dtype=np.float64)
        low = np.array([-_OBS_BOUND, -_OBS_BOUND, -_OBS_BOUND, 0.0, 0.0, 0.0, -_OBS_BOUND, -_OBS_BOUND])
        self.observation_space = spaces.Box(low, -low + np.array([0, 0, 0, 1, 1, 1, 0, 0]), dtype=np.float64)
        self._observer = Observer(self.dt, sc.slew_duration_s)
        self._loop: ClosedLoop | None = None
        self._obs = np.zeros(len(OBSERVATION_NAMES))
        self._episode: dict[str, Any] = {}
        self._annotation: tuple[str, tuple[dict[str, Any], ...], float | None] = _NO_ANNOTATION

    # -- Gymnasium API ---------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        rng = self.np_random
        lo, hi = self.frequency_range_hz
        draw: dict[str, Any] = {"floating_frequency_hz": float(rng.uniform(lo, hi))}
        errors = rng.uniform(-self.model_error, self.model_error, size=len(MODEL_ERRORS))
        draw.update({k: float(e) for k, e in zip(MODEL_ERRORS, errors, strict=True)})
        draw["payload_locked"] = False
        if options:
            if not isinstance(options, dict):
                raise ParameterError(f"options must be a dict, got {type(options).__name__}")
            for key, value in options.items():
                if key not in OPTIONS:
                    raise ParameterError(f"unknown reset option {key!r}; options: {', '.join(OPTIONS)}")
                if key == "payload_locked":
                    if not isinstance(value, bool | np.bool_):
                        raise ParameterError(f"options['payload_locked'] must be a bool, got {value!r}")
                    draw[key] = bool(value)
                    continue
                if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer) \
                        or not math.isfinite(value):
                    raise ParameterError(f"options[{key!r}] must be a finite number, got {value!r}")
                if key in MODEL_ERRORS and not abs(value) <= 0.5:
                    raise ParameterError(f"options[{key!r}] must be within [-0.5, 0.5], got {value!r}")
                draw[key] = float(value)
        truth = truth_apparatus(self.apparatus, draw)
        f = draw["floating_frequency_hz"]
        payload = Payload.pendulum(f)
        length = truth.pendulum_length_for(f)  # raises ParameterError naming f if the arm cannot carry it
        sc = self.scenario.locked() if draw["payload_locked"] else self.scenario
        plant = TruthPlant(truth, payload.locked(sc.hold_angle_rad), n_modes=self.n_modes)
        sensors = SensorSuite(truth.sensors, rng=rng.spawn(1)[0])
        self._loop = ClosedLoop(plant, sensors, duration_s=sc.duration_s, events=sc.events)
        self._radius = plant.model.pad_radius_m
        self._episode = {**draw, "scenario": sc, "truth": truth, "pendulum_free": sc.releases}
        self._observer.reset()
        self._obs = self._observer.observe(self._loop.y, self._loop.setpoint)
        self._annotation = _NO_ANNOTATION
        info = {**draw, "pendulum_length_m": float(length), "n_samples": self._loop.n_samples, "time_s": 0.0,
                "pendulum_angle_rad": self._loop.truth["phi"]}
        return self._obs.copy(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        loop = self._loop
        if loop is None or loop.done:
            raise SimulationError("the episode is over (or was never started): call reset() first")
        a = action if isinstance(action, np.ndarray) else np.asarray(action)
        if a.dtype.kind not in "iuf":  # None (object), complex, bool, text: not a torque
            raise TypeError(f"action must be a real hub torque (N·m), an array of shape (1,), got {action!r} "
                            f"(dtype {a.dtype})")
        if a.size != 1:
            raise ParameterError(f"action must be one hub torque (N·m), shape (1,), got shape {a.shape}")
        u = float(a.reshape(-1)[0])
        if not math.isfinite(u):
            raise ParameterError(f"action must be a finite torque (N·m), got {u!r} at t = {loop.time_s:.4f} s")
        name, events, logged_reference = annotation = self._annotation
        if annotation is not _NO_ANNOTATION:
            self._annotation = _NO_ANNOTATION
        ref = self._observer.last_reference
        row = loop.step(u, reference=ref if logged_reference is None else logged_reference, controller=name,
                        events=events)
        e = row[_I_ERROR] if logged_reference is None else row[_I_POSITION] - self._radius * ref
        u_applied = row[_I_TORQUE]
        reward = -self.dt * ((e / self.error_scale_m) ** 2
                             + self.torque_weight * (u_applied / self.torque_limit_n_m) ** 2)
        if loop.done:
            info = {"payload_error_m": e, "torque_applied_n_m": u_applied, "time_s": row[_I_TIME],
                    "pendulum_angle_rad": row[_I_PHI]}
            return self._obs.copy(), reward, False, True, info
        obs = self._obs = self._observer.observe(loop.y, loop.setpoint)
        info = {"payload_error_m": e, "torque_applied_n_m": u_applied, "time_s": loop.time_s,
                "pendulum_angle_rad": loop.truth["phi"]}
        return obs, reward, False, False, info

    # -- the episode as flexarm sees it ------------------------------------------------------------------------
    def episode_log(self) -> ClosedLoopLog:
        """The engine's log of the samples stepped so far (``flexarm.sim.engine.SIGNALS``; the true pendulum
        angle and the reference included)."""
        if self._loop is None:
            raise SimulationError("no episode yet: call reset() first")
        return self._loop.log()

    def annotate(self, *, controller: str, events: Sequence[Any] = (), reference: float | None = None
                 ) -> None:
        """Label the next step's sample in the episode's log as ``flexarm.sim.run`` labels a controller's: the name of
        the controller in use, its decisions (typed events of ``flexarm.adapt.events`` or dicts, with ``kind``; a
        ``"swap"`` with ``identified_frequency_hz``: the run metrics' swaps and detection delay read them) and the
        reference it tracks (rad; default the observation's). Changes neither the dynamics nor the reward (which
        uses the observation's reference). ``run_episode`` calls it for a ``ControllerPolicy``."""
        self._annotation = (str(controller), tuple(events), None if reference is None else float(reference))

    def episode_metrics(self, *, controller: str = "policy") -> Metrics:
        """``flexarm.sim.metrics.run_metrics`` of the episode so far (``controller``: the name it reports)."""
        log = self.episode_log()
        ep = self._episode
        sc: Scenario = ep["scenario"]
        return run_metrics(log.signals, log.events, scenario=sc.name, controller=controller,
                           pendulum_frequency_hz=ep["floating_frequency_hz"], pendulum_free=ep["pendulum_free"],
                           excitation_time_s=sc.excitation_time_s, slew_duration_s=sc.slew_duration_s,
                           torque_limit_n_m=self.torque_limit_n_m)

    @property
    def episode_apparatus(self) -> Apparatus:
        """The simulated (truth) apparatus of the current episode: the design one with its model errors."""
        if not self._episode:
            raise SimulationError("no episode yet: call reset() first")
        return self._episode["truth"]
