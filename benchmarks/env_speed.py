"""Gymnasium environment speed: steps per second of ``flexarm/Disturbance-v0`` beside the bare engine.

Side by side, in one process pinned to one core (BLAS held to one thread), over the 25 s disturbance test
(R1, free pendulum at 1.8 Hz, no model errors; 1501 steps per episode), each the best of a few episodes:

- the truth plant alone (``TruthPlant.advance`` with the same torques), the floor of everything below;
- engine, open loop: ``flexarm.sim.ClosedLoop`` stepped with a fixed torque sequence (the plant, sensors,
  events and logging; no controller);
- environment: ``env.step`` with the same torques, through ``gymnasium.make``'s wrappers (order enforcing,
  passive checker) and on ``env.unwrapped``; steps/s exclude ``reset`` (timed on its own: plant assembly);
- closed loop with the nominal LQG: ``flexarm.sim.simulate`` against a ``ControllerPolicy`` stepping the
  environment (the same controller as a policy; the same torques bit for bit);
- ``reset`` and ``episode_metrics`` (per episode, not per step).

Goal (issue 15): at least 10,000 environment steps per second on this machine.

Run: python benchmarks/env_speed.py
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import math
import platform
import time

import gymnasium as gym
import numpy as np

import flexarm as fa
import flexarm.envs as fe
from flexarm.plant import SensorSuite, TruthPlant
from flexarm.sim import ClosedLoop, get_scenario, simulate

REPEATS = 7
OPTIONS = {"floating_frequency_hz": 1.8, "pad_mass_error": 0.0, "beam_stiffness_error": 0.0,
           "hub_inertia_error": 0.0}


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {0})
    arm = fa.Apparatus.reference()
    sc = get_scenario("disturbance")
    pend = fa.Payload.pendulum(1.8).locked(sc.hold_angle_rad)
    n = round(sc.duration_s / arm.timing.dt) + 1
    torques = np.random.default_rng(0).uniform(-2.0, 2.0, size=n)  # a fixed open-loop torque sequence, N·m
    actions = [np.array([u]) for u in torques]
    wrapped = gym.make("flexarm/Disturbance-v0")
    bare = wrapped.unwrapped
    nominal = fe.make_controller("nominal", arm)
    policy = fe.ControllerPolicy(nominal)

    def plant_only():
        plant = TruthPlant(arm, pend)
        t0 = time.perf_counter()
        for u in torques[:-1]:
            plant.advance(u)
        return time.perf_counter() - t0

    def engine():
        loop = ClosedLoop(TruthPlant(arm, pend), SensorSuite(arm.sensors, rng=0), duration_s=sc.duration_s,
                          events=sc.events)
        t0 = time.perf_counter()
        for u in torques:
            loop.step(u)
        return time.perf_counter() - t0

    def env_steps(env):
        env.reset(seed=0, options=OPTIONS)
        t0 = time.perf_counter()
        for a in actions:
            env.step(a)
        return time.perf_counter() - t0

    def reset():
        t0 = time.perf_counter()
        bare.reset(seed=0, options=OPTIONS)
        return time.perf_counter() - t0

    def metrics():
        t0 = time.perf_counter()
        bare.episode_metrics()
        return time.perf_counter() - t0

    def simulated():
        return simulate(TruthPlant(arm, pend), SensorSuite(arm.sensors, rng=0), nominal, duration_s=sc.duration_s,
                        events=sc.events).wall_time_s

    def episode():
        policy.reset()
        obs, _ = wrapped.reset(seed=0, options=OPTIONS)
        t0 = time.perf_counter()
        for _ in range(n):
            obs, *_ = wrapped.step(policy(obs))
        return time.perf_counter() - t0

    cases = {"truth plant alone (TruthPlant.advance)": plant_only,
             "engine, open loop (ClosedLoop.step)": engine,
             "environment, gymnasium.make (wrappers)": lambda: env_steps(wrapped),
             "environment, env.unwrapped": lambda: env_steps(bare),
             "nominal LQG: simulate (engine loop)": simulated,
             "nominal LQG: ControllerPolicy in gymnasium.make": episode}
    for fn in cases.values():
        fn()  # warm up (compiled integrator, the wrappers' first checks)
    best = dict.fromkeys(cases, math.inf)
    for _ in range(REPEATS):  # interleaved, best of REPEATS each: the machine is shared
        for name, fn in cases.items():
            best[name] = min(best[name], fn())
    t_reset = min(reset() for _ in range(REPEATS))
    env_steps(bare)
    t_metrics = min(metrics() for _ in range(REPEATS))

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores (process pinned to one), "
          f"Python {platform.python_version()}, numpy {np.__version__}, gymnasium {gym.__version__}")
    print(f"scenario: disturbance, {sc.duration_s:g} s at {arm.timing.control_rate_hz:g} Hz ({n} steps), R1, "
          f"pendulum 1.8 Hz; best of {REPEATS}, interleaved")
    print()
    print(f"{'':52s}{'steps/s':>10s}{'us/step':>10s}")
    for name, t in best.items():
        print(f"{name:52s}{n / t:10.0f}{1e6 * t / n:10.1f}")
    print(f"reset (plant assembly, sensors, first reading): {1e3 * t_reset:.2f} ms; episode_metrics(): "
          f"{1e3 * t_metrics:.1f} ms (not per step)")
    rate = n / best["environment, gymnasium.make (wrappers)"]
    print(f"goal: >= 10,000 environment steps/s -> {rate:,.0f} through gymnasium.make: "
          f"{'met' if rate >= 10_000 else 'NOT met'}")


if __name__ == "__main__":
    main()
