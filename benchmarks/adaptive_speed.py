"""Self-tuning regulator speed: both experiments with the adaptive controller, and the cost of one step.

Prints, for the disturbance test and the drop-and-slew test (R1, 1.8 Hz pendulum, seed 0): the wall time
of ``flexarm.sim.run`` and its real-time factor, and the time of every step of the regulator in its real-time
wrapper (``RealTime``) in a hand-written loop (mean, 99th and 99.9th percentiles, worst), against the
real-time budget of one control period (16.7 ms at 60 Hz). Targets (issue 5): each experiment >= 50x faster
than real time; worst step < 2 ms.
Each step is timed twice: wall time (``perf_counter``, which on a shared, loaded machine includes the time
the process was preempted) and the thread's CPU time (``thread_time``: the work itself).

Run: python benchmarks/adaptive_speed.py
"""

from __future__ import annotations

import math
import os
import platform
import time

import numpy as np

import flexarm as fa
from flexarm.adapt import RealTime, SelfTuningRegulator, payload_locus
from flexarm.control import ControllerBank, nominal_design
from flexarm.plant import SensorSuite, TruthPlant, controller_outputs


def step_times(arm, parts, scenario: str) -> np.ndarray:
    reg = RealTime(SelfTuningRegulator(arm, **parts))
    payload = fa.Payload.pendulum(1.8).locked(math.pi / 4 if scenario == "drop-and-slew" else 0.0)
    plant = TruthPlant(arm, payload)
    sensors = SensorSuite(arm.sensors, rng=0)
    r_c = plant.model.pad_radius_m
    out = []
    n = round((20.0 if scenario == "drop-and-slew" else 25.0) * 60)
    for k in range(n):
        r = 0.0
        if scenario == "drop-and-slew":
            if k == 120:
                plant.release()
            r = 0.4 if k >= 120 else 0.0
        else:
            if k in (60, 480):
                plant.apply_impulse(0.5)
            if k == 300:
                plant.release()
        y = controller_outputs(sensors.read(plant.outputs()), r_c)
        t0, c0 = time.perf_counter(), time.thread_time()
        u = reg.step(y, r)
        out.append((time.perf_counter() - t0, time.thread_time() - c0))
        plant.advance(u)
    return np.array(out)


def main() -> None:
    arm = fa.Apparatus.reference()
    t0 = time.perf_counter()
    nominal = nominal_design(arm)
    parts = {"locus": payload_locus(arm, design=nominal), "bank": ControllerBank(arm, precompute=True),
             "nominal": nominal}
    setup = time.perf_counter() - t0
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}, "
          f"numpy {np.__version__}")
    print(f"set-up (nominal design, Figure 4 locus, 14 bank designs): {setup:.2f} s, once per process")
    warm_up = RealTime(SelfTuningRegulator(arm, **parts))
    fa.run("disturbance", controller=warm_up, seed=0, duration_s=8.5)
    print(f"{'experiment':<16}{'sim s':>7}{'wall s':>9}{'x real time':>13}{'swaps':>7}"
          f"{'step mean ms':>14}{'step p99 ms':>13}{'p99.9 ms':>10}{'step max ms':>13}{'cpu mean':>10}"
          f"{'cpu p99':>9}{'cpu max':>9}")
    for scenario in ("disturbance", "drop-and-slew"):
        best = math.inf
        for _ in range(3):
            reg = RealTime(SelfTuningRegulator(arm, **parts))
            t0 = time.perf_counter()
            run = fa.run(scenario, payload=fa.Payload.pendulum(1.8), controller=reg, seed=0)
            best = min(best, time.perf_counter() - t0)
        both = step_times(arm, parts, scenario) * 1e3
        steps, cpu = both[:, 0], both[:, 1]
        dur = run.metrics.duration_s
        print(f"{scenario:<16}{dur:>7.1f}{best:>9.3f}{dur / best:>13.0f}{len(run.metrics.to_dict()['swaps']):>7}"
              f"{steps.mean():>14.3f}{np.percentile(steps, 99):>13.3f}{np.percentile(steps, 99.9):>10.3f}"
              f"{steps.max():>13.3f}{cpu.mean():>10.3f}{np.percentile(cpu, 99):>9.3f}{cpu.max():>9.3f}")
    print("real-time budget of one step: 16.7 ms (60 Hz); targets: >= 50x real time, worst step < 2 ms")


if __name__ == "__main__":
    main()
