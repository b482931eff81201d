"""Large tip impulses: the nominal LQG, the bank controllers, and the self-tuning regulator after its swap.

The disturbance test uses 0.5 N·s. This script asks what larger impulses do, on R1 with the pendulum free
(seed 0):

1. For each grid frequency and impulse (the disturbance test's second impulse, 0.5–3 N·s), under the
   nominal LQG and under the bank controller of the true frequency from the start (the oracle): seconds
   from the impulse to the last sample at the torque limit, or LC when the motor is still at its limit
   in the run's last 5 s (a limit cycle: the swing has gone over the top and the loop chatters); then the
   issue-12 acceptance counts: runs with a saturated sample in the last 5 s, runs whose swing is not damped
   by the end (rms over the last 5 s ≥ 0.05 rad), and runs whose swing passes 90° after an impulse of at
   most 1 N·s.
2. The self-tuning regulator with its defaults, after its swap in the disturbance test: a third impulse at
   16 s (0.5–3 N·s, every grid frequency, 30 s runs): the largest pendulum angle after it, the rms over the
   last 5 s, a sample at the torque limit in the last 5 s; the same counts as in 1.

Run: python benchmarks/large_disturbance.py [--part1]   (about 2 minutes; --part1: the first table only)
"""

from __future__ import annotations

import numpy as np

import flexarm as fa
from flexarm.adapt import RealTime, SelfTuningRegulator
from flexarm.controllers import design_parts
from flexarm.sim.engine import Impulse

GRID = [round(1.2 + 0.1 * k, 1) for k in range(14)]
IMPULSES = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0)


def at_limit(run: fa.sim.RunResult, limit: float) -> np.ndarray:
    return np.abs(run.signals["torque_applied_n_m"]) >= limit * (1.0 - 1e-9)


def main(part2: bool = True) -> None:
    arm = fa.Apparatus.reference()
    limit = arm.hub.torque_limit_n_m
    print("1. seconds from the impulse (at 8 s) to the last sample at the torque limit; LC: still at it at 25 s")
    print(f"{'f Hz':>5} | {'nominal':^{7 * len(IMPULSES)}} | {'bank controller of the true f':^{7 * len(IMPULSES)}}")
    print(f"{'N·s':>5} | " + "".join(f"{j:>7g}" for j in IMPULSES) + " | " + "".join(f"{j:>7g}" for j in IMPULSES))
    counts = {c: {"limit at the end": 0, "swing left >= 0.05 rad": 0, "past 90 deg (<= 1 N·s)": 0}
              for c in ("nominal", "oracle")}
    for f in GRID:
        cells = {}
        for controller in ("nominal", "oracle"):
            row = []
            for j in IMPULSES:
                run = fa.run(fa.sim.disturbance(second_impulse_n_s=j), payload=fa.Payload.pendulum(f),
                                 controller=controller, seed=0)
                sat = at_limit(run, limit)
                t = run.signals.t
                phi = run.signals["pendulum_angle_rad"]
                late = t > t[-1] - 5.0
                if sat[late].any():
                    row.append("LC")
                    counts[controller]["limit at the end"] += 1
                else:
                    row.append(f"{(t[sat][-1] if sat.any() else 8.0) - 8.0:.1f}")
                if np.sqrt(np.mean(phi[late] ** 2)) >= 0.05:
                    counts[controller]["swing left >= 0.05 rad"] += 1
                if j <= 1.0 and np.max(np.abs(phi[t > 8.0])) > np.pi / 2:
                    counts[controller]["past 90 deg (<= 1 N·s)"] += 1
            cells[controller] = row
        print(f"{f:>5.1f} | " + "".join(f"{c:>7}" for c in cells["nominal"]) + " | "
              + "".join(f"{c:>7}" for c in cells["oracle"]), flush=True)
    n = len(GRID) * len(IMPULSES)
    for controller, label in (("nominal", "nominal LQG"), ("oracle", "bank controllers")):
        print(f"{label}: " + ", ".join(f"{k} {v}/{n}" for k, v in counts[controller].items()))

    if not part2:
        return
    print("\n2. the self-tuning regulator (defaults), swapped after the disturbance test; a third impulse at 16 s "
          "(0.5-3 N·s, 30 s runs): the largest angle after it (deg) / rms over the last 5 s (rad); * a sample at "
          "the torque limit in the last 5 s")
    parts = design_parts(arm)
    print(f"{'f Hz':>5} | " + "".join(f"{j:>14g}" for j in IMPULSES))
    counts = {"limit at the end": 0, "swing left >= 0.05 rad": 0, "past 90 deg (<= 1 N·s)": 0, "no swap before": 0}
    for f in GRID:
        row = []
        for j in IMPULSES:
            sc = fa.sim.disturbance(duration_s=30.0)
            sc = sc.replace(events=(*sc.events, Impulse(16.0, j, 0.01)))
            reg = RealTime(SelfTuningRegulator(arm, **parts))
            run = fa.run(sc, payload=fa.Payload.pendulum(f), controller=reg, seed=0)
            t = run.signals.t
            phi = run.signals["pendulum_angle_rad"]
            late = t > t[-1] - 5.0
            swing = float(np.degrees(np.max(np.abs(phi[t > 16.0]))))
            left = float(np.sqrt(np.mean(phi[late] ** 2)))
            sat = bool(at_limit(run, limit)[late].any())
            swapped = any(e.kind == "swap" and e.time_s < 16.0 for e in run.events)
            counts["limit at the end"] += sat
            counts["swing left >= 0.05 rad"] += left >= 0.05
            counts["past 90 deg (<= 1 N·s)"] += j <= 1.0 and swing > 90.0
            counts["no swap before"] += not swapped
            row.append(f"{swing:5.0f}/{left:5.3f}{'*' if sat else ' '}")
        print(f"{f:>5.1f} | " + "".join(f"{c:>14}" for c in row), flush=True)
    n = len(GRID) * len(IMPULSES)
    print("self-tuning regulator after its swap: " + ", ".join(f"{k} {v}/{n}" for k, v in counts.items()))


if __name__ == "__main__":
    import sys

    main(part2="--part1" not in sys.argv)
