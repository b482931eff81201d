"""Cost of the likelihood bank (issue 21 item 4 target: <= 50 us per control period mean, no period over 0.3 ms).

Prints, on a record of R1's disturbance test (1.8 Hz pendulum, nominal LQG, seed 0, 3 s from the second
impulse): the bank's build time; the time of one ``BankRun.push`` (one control period of the bank: every
active node's innovation, log-likelihood and predictor update) for the whole grid (41 frequencies x 7 arm
nodes) and for the frequency axis at the nominal arm alone (41 nodes); the refinement (``BankRun.estimate``:
grid, then Gauss-Newton with its own Riccati gains per evaluation) on 1.0 and 1.5 s records, its evaluations
and time per evaluation (a unit of work that a real-time loop would spread over periods).

Each push is timed twice: wall time (``perf_counter``, which on a shared, loaded machine includes preemption)
and the thread's CPU time (``thread_time``). Best of ``REPEATS`` passes for the means; the worst over all
passes for the maxima. The load average is printed: the machine is shared.

Run: python benchmarks/likelihood_bank_cost.py
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

import flexarm as fa
from flexarm.adapt.likelihood_bank import LikelihoodBank

REPEATS = 5


def record(duration_s: float):
    run = fa.run("disturbance", controller="nominal", payload=fa.Payload.pendulum(1.8), seed=0,
                     duration_s=8.0 + duration_s + 0.2)
    s = run.signals
    k0 = int(np.searchsorted(s.t, 8.01 + 1e-9))
    k1 = k0 + round(duration_s / s.dt)
    y = np.column_stack([s["y_hub_angle_rad"], s["y_payload_position_m"], s["y_payload_yaw_rad"]])[k0:k1]
    return y, np.array(s["torque_applied_n_m"][k0:k1])


def push_times(bank, nodes, y, u):
    wall, cpu = [], []
    for _ in range(REPEATS):
        run = bank.start(nodes)
        w = np.empty(len(u))
        c = np.empty(len(u))
        for k in range(len(u)):
            t0, c0 = time.perf_counter(), time.thread_time()
            run.push(y[k], float(u[k]))
            w[k], c[k] = time.perf_counter() - t0, time.thread_time() - c0
        wall.append(w)
        cpu.append(c)
    return np.array(wall), np.array(cpu)


def main() -> None:
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f} at start")
    arm = fa.Apparatus.reference()
    t0, c0 = time.perf_counter(), time.process_time()
    bank = LikelihoodBank(arm)
    print(f"build: {bank.n_nodes} nodes, n_transient {bank.n_transient}: {time.perf_counter() - t0:.2f} s wall, "
          f"{time.process_time() - c0:.2f} s CPU (includes compiling on a first run)")
    y, u = record(3.0)
    bank.start().extend(y[:5], u[:5])                       # compile
    axis = [bank.node(i, 0) for i in range(bank.frequencies_hz.size)]
    for name, nodes in (("whole grid", None), ("f axis, nominal arm", axis)):
        wall, cpu = push_times(bank, nodes, y, u)
        n = bank.n_nodes if nodes is None else len(nodes)
        print(f"push, {name} ({n} nodes), {y.shape[0]} periods x {REPEATS}: mean wall "
              f"{1e6 * wall.mean(axis=1).min():.1f} us (best pass), mean CPU {1e6 * cpu.mean(axis=1).min():.1f} us; "
              f"p99 wall {1e6 * np.percentile(wall, 99):.1f} us; worst wall {1e6 * wall.max():.1f} us, "
              f"worst CPU {1e6 * cpu.max():.1f} us")
    for dur in (1.0, 1.5):
        n = round(dur / bank.model.dt)
        best = None
        for _ in range(3):
            run = bank.start()
            run.extend(y[:n], u[:n])
            t0, c0 = time.perf_counter(), time.thread_time()
            est = run.estimate()
            w, c = time.perf_counter() - t0, time.thread_time() - c0
            best = (w, c) if best is None or c < best[1] else best
        w, c = best
        print(f"estimate on {dur:.1f} s ({n} periods): f = {est.frequency_hz:.4f} Hz, "
              f"sigma {100 * est.relative_sigma:.2f} %, "
              f"reduced chi2 {est.reduced_chi2:.2f}, converged {est.converged}; {run.evaluations} evaluations, "
              f"{1e3 * w:.1f} ms wall, {1e3 * c:.1f} ms CPU ({1e3 * c / run.evaluations:.2f} ms CPU per evaluation)")
    print(f"load average {os.getloadavg()[0]:.1f} at end")


if __name__ == "__main__":
    main()
