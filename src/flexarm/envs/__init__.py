"""Gymnasium environments over the closed-loop engine (the optional extra ``gym``: ``pip install
'flexarm[gym]'``).

Importing this module registers

- ``flexarm/Disturbance-v0``: the disturbance-response test (Figure 6), 25 s;
- ``flexarm/DropAndSlew-v0``: the drop-and-slew test (Figure 7), 20 s;

made with ``gymnasium.make("flexarm/Disturbance-v0", **kwargs)`` (keyword arguments of ``FlexarmEnv``).
Observation, action, reward, the reset options and the seeding are documented in ``FlexarmEnv``.

    >>> import gymnasium as gym
    >>> import flexarm.envs as fe
    >>> env = gym.make("flexarm/DropAndSlew-v0")
    >>> policy = fe.ControllerPolicy(fe.make_controller("nominal", env.unwrapped.apparatus))
    >>> episode = fe.run_episode(env, policy, seed=0)

``ControllerPolicy`` runs any flexarm controller as a policy; ``PolicyController`` runs any policy as a flexarm
controller (``flexarm.sim.run``, campaigns of your own).
"""

try:
    import gymnasium
except ImportError as exc:  # pragma: no cover - the optional extra is missing
    raise ImportError("flexarm.envs needs gymnasium >= 1.0: pip install 'flexarm[gym]'") from exc

from ..sim.runner import make_controller
from .adapters import ControllerPolicy, Episode, PolicyController, run_episode
from .arm import MODEL_ERRORS, OPTIONS, FlexarmEnv
from .observation import OBSERVATION_NAMES, OBSERVATION_UNITS, Observer, SlewReference, measurement_of

__all__ = [
    "ENV_IDS",
    "MODEL_ERRORS",
    "OBSERVATION_NAMES",
    "OBSERVATION_UNITS",
    "OPTIONS",
    "ControllerPolicy",
    "Episode",
    "FlexarmEnv",
    "Observer",
    "PolicyController",
    "SlewReference",
    "make_controller",
    "measurement_of",
    "run_episode",
]

ENV_IDS = {"flexarm/Disturbance-v0": "disturbance", "flexarm/DropAndSlew-v0": "drop-and-slew"}
"""The registered environments: id -> scenario."""

for _id, _scenario in ENV_IDS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point="flexarm.envs.arm:FlexarmEnv", kwargs={"scenario": _scenario},
                           nondeterministic=False)
