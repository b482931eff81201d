"""Closed-loop speed: wall time per simulated second of the engine, against the truth plant alone.

Scenario: the 30 s drop-and-slew of physics.md §9 (R1, free 1.8 Hz pendulum held at 45° for 2 s, then
released as a 0.4 rad / 3 s slew starts), at 60 Hz, under the nominal LQG and under the oracle LQG
(``pendulum_design`` at the true frequency). Target (issue 4): under 0.3 s wall on one core with the
nominal controller (100 times real time).

Side by side, in the same process, on one core (the process is pinned to CPU 0 and BLAS to one thread):

- ``run()``: ``flexarm.sim.run`` end to end (plant assembly, cached design, engine, metrics);
- engine: the sample loop alone (``RunResult.metrics.wall_time_s``);
- parts of one sample, replayed from the logged run: the plant (``TruthPlant.advance`` with the logged
  torques), its outputs, the sensors, ``controller_outputs`` and ``LQGController.step``;
  the rest (events, logging) is the engine's own overhead;
- the time to design one bank controller (``pendulum_design``, uncached) and the nominal one, and the
  same design in a process with the default multi-threaded BLAS (its threads fight over small matrices).

Run: python benchmarks/closed_loop_speed.py
"""

# ruff: noqa: E402  (BLAS threading is set before numpy is imported)
from __future__ import annotations

import os

_ORIGINAL_ENV = dict(os.environ)
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import math
import platform
import subprocess
import sys
import time

import numpy as np

import flexarm as fa
from flexarm.control import nominal_design, pendulum_design
from flexarm.controllers import make_controller
from flexarm.plant import SensorSuite, TruthPlant, controller_outputs

DURATION = 30.0
REPEATS = 5


def best_of(fn, repeats=REPEATS):
    best = math.inf
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def parts(arm, result, controller_kind):
    """Replay the logged run piece by piece; returns seconds per piece for the whole run."""
    s = result.signals
    n = len(s)
    sc = result.scenario
    u = np.asarray(s["torque_applied_n_m"])
    pend = fa.Payload.pendulum(1.8)

    def plant_only():
        plant = TruthPlant(arm, pend.locked(sc.hold_angle_rad))
        k_release = round(2.0 / plant.dt)
        for k in range(n - 1):
            if k == k_release:
                plant.release()
            plant.advance(u[k])
        return plant

    plant = plant_only()
    out = plant.outputs()

    def outputs_only():
        for _ in range(n):
            plant.outputs()

    sensors = SensorSuite(arm.sensors, rng=0)

    def sensors_only():
        for _ in range(n):
            sensors.read(out)

    reading = sensors.read(out)
    radius = plant.model.pad_radius_m

    def couts_only():
        for _ in range(n):
            controller_outputs(reading, radius)

    y = np.column_stack([s["y_hub_angle_rad"], s["y_payload_position_m"], s["y_payload_yaw_rad"]])
    r = np.asarray(s["setpoint_rad"])
    ctrl = make_controller(controller_kind, arm, floating_frequency_hz=1.8)

    def controller_only():
        ctrl.reset()
        for k in range(n):
            ctrl.step(y[k], r[k])

    return {name: best_of(fn)[0] for name, fn in [("plant advance", plant_only), ("plant outputs", outputs_only),
                                                    ("sensors", sensors_only), ("controller_outputs", couts_only),
                                                    ("controller step", controller_only)]}


_DESIGN_SNIPPET = """
import os
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, range(os.cpu_count()))  # undo the parent's pinning before BLAS starts
import time, flexarm as fa
from flexarm.control import pendulum_design
arm = fa.Apparatus.reference()
pendulum_design(arm, 1.8)
best = min((lambda t0: (pendulum_design(arm, f), time.perf_counter() - t0)[1])(time.perf_counter())
           for f in (1.71, 1.82, 1.93, 2.04, 2.15))
print(best)
"""


def design_time_default_threads() -> float:
    """pendulum_design in a fresh process with the caller's BLAS threading (not forced to one thread)."""
    out = subprocess.run([sys.executable, "-c", _DESIGN_SNIPPET], env=_ORIGINAL_ENV, capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {0})
    arm = fa.Apparatus.reference()
    pend = fa.Payload.pendulum(1.8)
    fa.run("drop-and-slew", apparatus=arm, payload=pend, controller="oracle", duration_s=2.5)  # warm up
    rows = []
    for kind in ("nominal", "oracle"):
        t_run, res = best_of(lambda kind=kind: fa.run("drop-and-slew", apparatus=arm, payload=pend,
                                                          controller=kind, seed=0, duration_s=DURATION))
        engine = min(fa.run("drop-and-slew", apparatus=arm, payload=pend, controller=kind, seed=0,
                                duration_s=DURATION).metrics.wall_time_s for _ in range(REPEATS))
        rows.append((kind, t_run, engine, parts(arm, res, kind)))

    freqs = iter(np.linspace(1.21, 2.49, 2 * REPEATS))  # a new frequency each time: no cache anywhere
    t_design, _ = best_of(lambda: pendulum_design(arm, float(next(freqs))))
    t_nominal, _ = best_of(lambda: nominal_design(arm))
    t_design_threads = design_time_default_threads()

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores (process pinned to one), "
          f"Python {platform.python_version()}, numpy {np.__version__}, flexarm {fa.__version__}")
    print(f"scenario: drop-and-slew, {DURATION:g} s simulated at {arm.timing.control_rate_hz:g} Hz "
          f"({round(DURATION * arm.timing.control_rate_hz) + 1} samples), R1, pendulum 1.8 Hz; best of {REPEATS}")
    print()
    print(f"{'':24s}" + "".join(f"{k:>22s}" for k, *_ in rows))
    print(f"{'run() wall, s':24s}" + "".join(f"{t:22.3f}" for _, t, _, _ in rows))
    print(f"{'engine loop wall, s':24s}" + "".join(f"{e:22.3f}" for _, _, e, _ in rows))
    print(f"{'  per simulated s, ms':24s}" + "".join(f"{1e3 * e / DURATION:22.2f}" for _, _, e, _ in rows))
    print(f"{'  x real time':24s}" + "".join(f"{DURATION / e:22.0f}" for _, _, e, _ in rows))
    for name in rows[0][3]:
        print(f"{'  ' + name + ', s':24s}" + "".join(f"{p[name]:22.3f}" for *_, p in rows))
    print(f"{'  engine overhead, s':24s}" + "".join(f"{e - sum(p.values()):22.3f}" for _, _, e, p in rows))
    print()
    target = rows[0][2]
    print(f"target: 30 s drop-and-slew, nominal LQG, < 0.3 s on one core -> engine {target:.3f} s, "
          f"run() {rows[0][1]:.3f} s: {'met' if rows[0][1] < 0.3 else 'NOT met'}")
    print(f"design of one bank controller (pendulum_design, a new frequency each time): {1e3 * t_design:.1f} ms; "
          f"nominal_design: {1e3 * t_nominal:.1f} ms (run() caches both per apparatus and frequency)")
    print(f"  the same design with the default (multi-threaded) BLAS, all cores: {1e3 * t_design_threads:.1f} ms")


if __name__ == "__main__":
    main()
