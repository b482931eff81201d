"""Evaluate (and tune) policies in the Gymnasium environment ``flexarm/DropAndSlew-v0``.

Three policies over the same seeded episodes (each episode: its own payload frequency in 1.2–2.5 Hz and ±10 %
model errors, drawn by ``reset(seed=...)``):

- zero torque (the arm left alone);
- the nominal LQG and the self-tuning regulator, run as policies (``flexarm.envs.ControllerPolicy``);
- a policy trained here: the nominal LQG plus a feedback of the measured payload yaw ψ (obs[2], held over a
  lost frame), ``u = u_LQG + k ψ``, with the gain k (N·m/rad) tuned by the cross-entropy method on the
  environment's return (a small stand-in for an RL library: any agent that acts on the observation plugs in
  the same way).

The return (s, see ``flexarm.envs.FlexarmEnv``: payload tracking error and torque cost) and the run metrics
(pendulum settling, payload rms error) are printed per policy. Finally the trained policy runs as a flexarm
controller in ``flexarm.sim.run`` (``flexarm.envs.PolicyController``), with the same return as in the
environment.

    python examples/gym_policy.py [--quick]

``--quick``: 8 s episodes, 2 seeds, 2 tuning iterations of 4 candidates (instead of the full 20 s, 5 seeds,
5 × 8).
"""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym
import numpy as np

import flexarm as fa
import flexarm.envs as fe


class YawAssist:
    """The nominal LQG plus k times the measured payload yaw (N·m per rad)."""

    def __init__(self, apparatus: fa.Apparatus, gain: float) -> None:
        self.gain = float(gain)
        self.lqg = fe.ControllerPolicy(fe.make_controller("nominal", apparatus))

    def reset(self) -> None:
        self.lqg.reset()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.lqg(obs) + self.gain * obs[2]


def evaluate(env, policy, seeds) -> tuple[float, list[fe.Episode]]:
    episodes = [fe.run_episode(env, policy, seed=s) for s in seeds]
    return float(np.mean([e.total_reward for e in episodes])), episodes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short episodes, few seeds (for the tests)")
    args = parser.parse_args(argv)
    duration, seeds, iterations, population = (8.0, [0, 1], 2, 4) if args.quick else (None, range(5), 5, 8)
    env = gym.make("flexarm/DropAndSlew-v0", duration_s=duration)
    arm = env.unwrapped.apparatus

    # Cross-entropy method on the one gain, on training seeds distinct from the evaluation's.
    rng = np.random.default_rng(0)
    mean, sd = 0.0, 2.0
    train = [100 + s for s in seeds]
    for it in range(iterations):
        gains = rng.normal(mean, sd, size=population)
        scores = [evaluate(env, YawAssist(arm, g), train)[0] for g in gains]
        elite = gains[np.argsort(scores)[-max(2, population // 4):]]
        mean, sd = float(elite.mean()), float(elite.std() + 0.05)
        print(f"tuning {it + 1}/{iterations}: best return {max(scores):.4f} at k = {gains[int(np.argmax(scores))]:+.3f}"
              f" N·m/rad; elite mean k = {mean:+.3f}")

    policies = {"zero torque": lambda obs: np.zeros(1),
                "nominal LQG": fe.ControllerPolicy(fe.make_controller("nominal", arm)),
                "self-tuning regulator": fe.ControllerPolicy(fe.make_controller("adaptive", arm)),
                f"LQG + yaw assist (k = {mean:+.2f})": YawAssist(arm, mean)}
    print(f"\n{'policy':34s}{'mean return':>12s}{'payload rms mm':>16s}{'swing settled':>15s}")
    for name, policy in policies.items():
        ret, episodes = evaluate(env, policy, seeds)
        rms = np.mean([e.metrics.payload_rms_error_m for e in episodes])
        settled = sum(e.metrics.pendulum_settling_time_s is not None for e in episodes)
        print(f"{name:34s}{ret:12.4f}{1e3 * rms:16.2f}{settled:>10d}/{len(episodes)}")

    # The trained policy as a flexarm controller: flexarm.sim.run with the episode's payload and apparatus.
    trained = YawAssist(arm, mean)
    episode = fe.run_episode(env, trained, seed=seeds[0])
    run = fa.run("drop-and-slew", apparatus=env.unwrapped.episode_apparatus,
                     payload=fa.Payload.pendulum(episode.reset_info["floating_frequency_hz"]),
                     controller=fe.PolicyController(trained, dt=arm.timing.dt), seed=seeds[0], duration_s=duration)
    same = np.array_equal(run.signals["torque_command_n_m"], episode.actions)
    print(f"\nthe trained policy in flexarm.sim.run (seed {seeds[0]}): the same torques as in the environment: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
