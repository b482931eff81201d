"""Large tip impulses: the nominal LQG, the bank controllers, and the self-tuning regulator's fallback.

The disturbance test uses 0.5 N·s. This script asks what larger impulses do, on R1 with the pendulum free
(seed 0):

1. For each grid frequency and impulse (the disturbance test's second impulse, 0.5–3 N·s), under the
   nominal LQG and under the bank controller of the true frequency from the start (the oracle): seconds
   from the impulse to the last sample at the torque limit, or LC when the motor is still at its limit
   at the end of the run (a limit cycle: the swing has gone over the top and the loop chatters).
2. The self-tuning regulator after a correct swap: a third impulse at 16 s (0.5–2.0 N·s, 40 s runs), with
   its saturation fallback (``RegulatorSettings.fallback_window_s``) and without: the largest pendulum
   angle after the impulse, the rms pendulum angle from 18 s to the end (the swing left), and the seconds
   at the torque limit in the last 10 s.

Run: python benchmarks/large_disturbance.py   (about 2 minutes)
"""

from __future__ import annotations

import numpy as np

import flexarm as fa
from flexarm.adapt import RegulatorSettings, SelfTuningRegulator, payload_locus
from flexarm.control import ControllerBank, nominal_design
from flexarm.sim.engine import Impulse

GRID = [round(1.2 + 0.1 * k, 1) for k in range(14)]
IMPULSES = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
THIRD = (0.5, 1.0, 1.5, 2.0)
THIRD_FREQUENCIES = (1.3, 1.6, 1.8, 2.0, 2.3)


def at_limit(run: fa.sim.RunResult, limit: float) -> np.ndarray:
    return np.abs(run.signals["torque_applied_n_m"]) >= limit * (1.0 - 1e-9)


def main() -> None:
    arm = fa.Apparatus.reference()
    limit = arm.hub.torque_limit_n_m
    print("1. seconds from the impulse (at 8 s) to the last sample at the torque limit; LC: still at it at 25 s")
    print(f"{'f Hz':>5} | {'nominal':^{7 * len(IMPULSES)}} | {'bank controller of the true f':^{7 * len(IMPULSES)}}")
    print(f"{'N·s':>5} | " + "".join(f"{j:>7g}" for j in IMPULSES) + " | " + "".join(f"{j:>7g}" for j in IMPULSES))
    cycles = {"nominal": 0, "oracle": 0}
    for f in GRID:
        cells = {}
        for controller in ("nominal", "oracle"):
            row = []
            for j in IMPULSES:
                run = fa.sim.run(fa.sim.disturbance(second_impulse_n_s=j), payload=fa.Payload.pendulum(f),
                                 controller=controller, seed=0)
                sat = at_limit(run, limit)
                t = run.signals.t
                if sat[t > t[-1] - 1.0].any():
                    row.append("LC")
                    cycles[controller] += 1
                else:
                    row.append(f"{(t[sat][-1] if sat.any() else 8.0) - 8.0:.1f}")
            cells[controller] = row
        print(f"{f:>5.1f} | " + "".join(f"{c:>7}" for c in cells["nominal"]) + " | "
              + "".join(f"{c:>7}" for c in cells["oracle"]), flush=True)
    n = len(GRID) * len(IMPULSES)
    print(f"limit cycles: nominal {cycles['nominal']}/{n}, bank controllers {cycles['oracle']}/{n}")

    print("\n2. the self-tuning regulator, swapped; a third impulse at 16 s (40 s runs): the largest pendulum "
          "angle after it (deg) / rms angle from 18 s (deg) / seconds at the torque limit in the last 10 s")
    nominal = nominal_design(arm)
    parts = {"locus": payload_locus(arm, design=nominal), "bank": ControllerBank(arm, precompute=True),
             "nominal": nominal}
    print(f"{'f Hz':>5} {'N·s':>5} {'with the fallback':>26} {'without':>26}")
    for f in THIRD_FREQUENCIES:
        for j in THIRD:
            sc = fa.sim.disturbance(duration_s=40.0)
            sc = sc.replace(events=(*sc.events, Impulse(16.0, j, 0.01)))
            cells = []
            for window in (0.2, None):
                reg = SelfTuningRegulator(arm, settings=RegulatorSettings(fallback_window_s=window), **parts)
                run = fa.sim.run(sc, payload=fa.Payload.pendulum(f), controller=reg, seed=0)
                t = run.signals.t
                after = t > 16.0
                phi = np.degrees(run.signals["pendulum_angle_rad"])
                swing = np.max(np.abs(phi[after]))
                left = float(np.sqrt(np.mean(phi[t > 18.0] ** 2)))
                late = float(np.count_nonzero(at_limit(run, limit)[t > 30.0])) * run.signals.dt
                cells.append(f"{swing:>8.0f} / {left:>6.1f} / {late:>4.1f} s")
            print(f"{f:>5.1f} {j:>5g} {cells[0]:>26} {cells[1]:>26}", flush=True)


if __name__ == "__main__":
    main()
