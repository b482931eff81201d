"""Truth-plant speed: wall time per simulated second in a 60 Hz sample-by-sample loop, against solve_ivp.

Scenario: R1 with a free 1.8 Hz pendulum dropped from 45°, a hub torque of 1.5 sin(2 t) N·m held over each
control period (ZOH), and a 0.2 N·s tip impulse at t = 1 s; 10 simulated seconds.
Reference: scipy.integrate.solve_ivp (DOP853, rtol 1e-10, atol 1e-12) of the same equations, restarted at
every control period with the same held torque. Error: largest difference over the run in the pad's
tangential position (m), the hub angle and the pendulum angle (rad), against the sensor noise (0.5 mm,
encoder quantum 3.8e-4 rad).

Run: python benchmarks/plant_speed.py
"""

from __future__ import annotations

import math
import os
import platform
import time

import numpy as np
from scipy.integrate import solve_ivp

import flexarm as fa
from flexarm.plant import TruthPlant

DURATION = 10.0


def torque(k: int, dt: float) -> float:
    return 1.5 * math.sin(2.0 * k * dt)


def run_loop(plant: TruthPlant, n: int) -> np.ndarray:
    out = np.empty((n, 3))
    for k in range(n):
        plant.advance(torque(k, plant.dt))
        o = plant.outputs()
        out[k] = (o["pad_y"] * math.cos(o["theta"]) - o["pad_x"] * math.sin(o["theta"]), o["theta"], o["phi"])
    return out


def make_plant(arm) -> TruthPlant:
    plant = TruthPlant(arm, fa.Payload.pendulum(1.8).locked(math.pi / 4))
    plant.release()
    plant.apply_impulse(0.2, start_s=1.0)
    return plant


def main() -> None:
    arm = fa.Apparatus.reference()
    n = round(DURATION / arm.timing.dt)
    t0 = time.perf_counter()
    make_plant(arm).advance(0.0)
    first_call = time.perf_counter() - t0

    best = math.inf
    for _ in range(5):
        plant = make_plant(arm)
        t0 = time.perf_counter()
        fast = run_loop(plant, n)
        best = min(best, time.perf_counter() - t0)

    plant = make_plant(arm)
    x = plant.state
    state = np.concatenate([x.q, x.qd])
    ref = np.empty((n, 3))
    t0 = time.perf_counter()
    for k in range(n):
        tk = k * plant.dt
        u_k = torque(k, plant.dt)
        sol = solve_ivp(lambda t, y, u=u_k: plant.derivative(t, y, u), (tk, tk + plant.dt), state,
                        method="DOP853", rtol=1e-10, atol=1e-12)
        state = sol.y[:, -1]
        o = fa.plant.truth.outputs_of(plant.model, state)
        ref[k] = (o["pad_y"] * math.cos(o["theta"]) - o["pad_x"] * math.sin(o["theta"]), o["theta"], o["phi"])
    t_ref = time.perf_counter() - t0
    err = np.max(np.abs(fast - ref), axis=0)

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, numpy {np.__version__}")
    print(f"truth model: R1, 4 beam modes + pendulum (12 states), 60 Hz loop, RK4 {arm.timing.substeps} "
          f"substeps/period; first call incl. JIT load {first_call:.2f} s")
    print(f"{'integrator':<38}{'wall s / sim s':>16}{'x real time':>14}")
    print(f"{'flexarm RK4 (numba), sample by sample':<38}{best / DURATION:>16.5f}{DURATION / best:>14.0f}")
    print(f"{'solve_ivp DOP853 rtol 1e-10':<38}{t_ref / DURATION:>16.5f}{DURATION / t_ref:>14.1f}")
    print(f"speed ratio: {t_ref / best:.0f}x")
    print(f"max error vs reference: pad tangential {err[0] * 1e3:.2e} mm (vision noise 0.5 mm), "
          f"hub {err[1]:.2e} rad (encoder quantum {2 * math.pi / 16384:.1e}), pendulum {err[2]:.2e} rad")


if __name__ == "__main__":
    main()
