"""Adapters both ways between flexarm controllers and Gymnasium policies.

- ``ControllerPolicy(controller)``: any flexarm controller (``flexarm.controllers.make_controller('nominal' |
  'oracle' | 'adaptive', ...)``, a bank LQG, a user's object following the protocol of
  ``flexarm.sim.engine``) as a policy of ``FlexarmEnv``: ``action = policy(obs)``.
- ``PolicyController(policy, dt=...)``: any policy callable ``obs -> action`` as a flexarm controller, for
  ``flexarm.sim.run`` (and anything else that takes a controller object); it builds the observation the
  environment would give (``flexarm.envs.observation.Observer``) and passes ``flexarm.control.check_controller``
  when the policy is deterministic.

``run_episode(env, policy, seed=...)`` runs one episode of a policy (either kind) and returns its record.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import DataError, ParameterError
from ..sim.engine import ClosedLoopLog, RunEvent, event_dict
from ..sim.metrics import Metrics
from .observation import Observer, measurement_of

__all__ = ["ControllerPolicy", "Episode", "PolicyController", "run_episode"]


class ControllerPolicy:
    """A flexarm controller as a policy: ``policy(obs) -> action`` (shape (1,), N·m).

    The observation's held vision channels (validity flag 0) are given to the controller as NaN, as the engine
    gives a lost frame, and the set point as r; so in ``FlexarmEnv`` the controller sees exactly what it sees in
    ``flexarm.sim.run``. Call ``reset()`` at the start of each episode (``run_episode`` does).

    Parameters
    ----------
    controller : object with ``dt``, ``reset()`` and ``step(y, r) -> float``

    Attributes
    ----------
    events : list of RunEvent
        The controller's own decisions (``drain_events()`` or its ``events`` list) since ``reset``, as
        ``flexarm.sim.RunEvent`` records with ``source = "controller"`` and ``sample``, the index of the step at
        which it was reported (``event``: the typed event itself, None for a dict).
    active_names : list of str
        The controller in use at each step (``active_name``, else ``name``, else the class name).
    last_events : list
        The decisions reported at the last step, as the controller reported them (typed events or dicts).
    last_reference : float or None
        The controller's ``reference`` after the last step (rad), if it has one.
    """

    def __init__(self, controller: Any) -> None:
        for attr in ("dt", "reset", "step"):
            if not hasattr(controller, attr):
                raise ParameterError(f"controller must have dt, reset() and step(y, r); "
                                     f"{type(controller).__name__} has no {attr!r}")
        self.controller = controller
        self.reset()

    def reset(self) -> None:
        self.controller.reset()
        c = self.controller
        self._name = str(getattr(c, "name", type(c).__name__))
        drain = getattr(c, "drain_events", None)
        self._drain = drain if callable(drain) else None
        listed = getattr(c, "events", None) if self._drain is None else None
        self._listed = listed if isinstance(listed, list) else None
        self._n_listed = len(self._listed) if self._listed is not None else 0
        self._has_reference = hasattr(c, "reference")
        self.last_reference: float | None = None
        self.events: list[RunEvent] = []
        self.last_events: list[Any] = []
        self.active_names: list[str] = []

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        y, r = measurement_of(obs)
        u = float(self.controller.step(y, r))
        k = len(self.active_names)
        self.active_names.append(getattr(self.controller, "active_name", None) or self._name)
        if self._drain is not None:
            new = self._drain()
        elif self._listed is not None and len(self._listed) > self._n_listed:
            new = self._listed[self._n_listed:]
            self._n_listed = len(self._listed)
        else:
            new = ()
        self.last_reference = float(self.controller.reference) if self._has_reference else None
        self.last_events = list(new)
        self.events.extend(RunEvent.from_dict({**event_dict(ev), "source": "controller", "sample": k},
                                              event=None if isinstance(ev, Mapping) else ev) for ev in new)
        return np.array([u])

    @property
    def name(self) -> str:
        """The controller's name (``name``, else the class name)."""
        return self._name


class PolicyController:
    """A policy callable as a flexarm controller (the protocol of ``flexarm.sim.engine``).

    Parameters
    ----------
    policy : callable obs -> action
        ``obs`` as ``FlexarmEnv`` gives it (shape (8,), ``flexarm.envs.OBSERVATION_NAMES``); the action is the
        hub torque (N·m): a number or an array of one element. For a model with ``predict`` (Stable-Baselines3),
        pass ``lambda obs: model.predict(obs, deterministic=True)[0]``. If the policy has ``reset()``, it is
        called by ``reset()``.
    dt : float
        The control period (s): the apparatus' ``timing.dt``.
    slew_duration_s : float
        Duration of the quintic slew of the observation's shaped reference (s; the scenario's, 3 s by default).
    name : str

    Attributes
    ----------
    reference : float
        The shaped payload-angle reference of the last step (rad), logged by the engine, as in the environment.
    """

    def __init__(self, policy: Callable[[np.ndarray], Any], *, dt: float, slew_duration_s: float = 3.0,
                 name: str = "policy") -> None:
        if not callable(policy):
            raise ParameterError(f"policy must be callable (obs -> action), got {type(policy).__name__}")
        self.policy = policy
        self.dt = float(dt)
        self.name = str(name)
        self._observer = Observer(self.dt, slew_duration_s)
        self.reset()

    @property
    def reference(self) -> float:
        return self._observer.last_reference

    def reset(self) -> None:
        self._observer.reset()
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()

    def step(self, y: np.ndarray, r: float) -> float:
        y = np.asarray(y, dtype=float)
        if y.shape != (3,):
            raise DataError(f"y must have shape (3,) [hub angle, payload position, payload yaw], got {y.shape}")
        obs = self._observer.observe(y, float(r))
        action = self.policy(obs)
        a = np.asarray(action)
        if a.dtype.kind not in "iuf":  # None (object), complex, bool, text: not a torque
            raise TypeError(f"the policy must return a real torque (N·m), got {action!r} (dtype {a.dtype})")
        if a.size != 1:
            raise DataError(f"the policy must return one torque (N·m), got an action of shape {a.shape}")
        u = float(a.reshape(-1)[0])
        if not math.isfinite(u):
            raise DataError(f"the policy returned a non-finite torque {u!r}")
        return u


@dataclass(frozen=True, eq=False)
class Episode:
    """One episode of ``run_episode``.

    Attributes
    ----------
    total_reward : float
        The return (sum of the rewards; s, see ``FlexarmEnv``).
    n_steps : int
    observations : ndarray, shape (n_steps, 8)
        The observation each action was chosen from (``OBSERVATION_NAMES``).
    actions : ndarray, shape (n_steps,)
        The torques commanded (N·m).
    rewards : ndarray, shape (n_steps,)
    reset_info, final_info : dict
        ``info`` of the reset and of the last step.
    log : ClosedLoopLog
        The engine's log of the episode (``env.unwrapped.episode_log()``).
    metrics : Metrics
        Its run metrics (``env.unwrapped.episode_metrics()``, reporting the controller's name for a
        ``ControllerPolicy``, 'policy' otherwise).
    """

    total_reward: float
    n_steps: int
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    reset_info: dict[str, Any]
    final_info: dict[str, Any]
    log: ClosedLoopLog
    metrics: Metrics


def run_episode(env: Any, policy: Callable[[np.ndarray], Any], *, seed: int | None = None,
                options: dict[str, Any] | None = None) -> Episode:
    """Run one episode of ``policy`` in ``env`` (a ``FlexarmEnv``, possibly wrapped) until it ends.

    ``policy.reset()`` is called first if it exists (a ``ControllerPolicy`` resets its controller). For a
    ``ControllerPolicy`` each step is annotated (``FlexarmEnv.annotate``) with the controller in use, its
    decisions and its reference, so that the log and the metrics are those of ``flexarm.sim.run``.
    """
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset()
    obs, reset_info = env.reset(seed=seed, options=options)
    base = env.unwrapped
    annotated = isinstance(policy, ControllerPolicy)
    observations, actions, rewards = [], [], []
    info: dict[str, Any] = {}
    done = False
    while not done:
        observations.append(obs)
        action = policy(obs)
        if annotated:
            base.annotate(controller=policy.active_names[-1], events=policy.last_events,
                          reference=policy.last_reference)
        obs, reward, terminated, truncated, info = env.step(action)
        actions.append(float(np.asarray(action, dtype=float).reshape(-1)[0]))
        rewards.append(reward)
        done = terminated or truncated
    r = np.array(rewards)
    return Episode(total_reward=float(r.sum()), n_steps=len(r), observations=np.array(observations),
                   actions=np.array(actions), rewards=r,
                   reset_info=reset_info, final_info=info, log=base.episode_log(),
                   metrics=base.episode_metrics(controller=policy.name if annotated else "policy"))
