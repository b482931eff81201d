"""Swap delay and accuracy with the likelihood bank as the estimate's model against the known arm (issue 21 item 4:
a small measurement, not the acceptance).

The adaptive regulator (its real-time wrapper, the registry's parts) with ``EstimateSettings.estimator`` =
'known-arm' (today's default) and 'bank', on the same runs: R1's disturbance test at 1.2–2.4 Hz × 2 seeds;
arms drawn from the ±20 % set (EI, pad, hub, bob ±20 %, friction 0–0.05 N·m·s, vision latency 1; seed 2112)
at 1.2–2.4 Hz; and locked runs (R1 and drawn arms) for false swaps. Printed per run: the swap delay after the
excitation (s and payload periods), the identified frequency's error, swaps before the excitation, the run's
CPU time; then medians. ``--steps``: instead, the time of every regulator step (wall and thread CPU) on R1's
disturbance test (1.8 Hz, seed 0, 25 s, the loop of ``benchmarks/adaptive_speed.py``) with each estimator.

Run: python benchmarks/bank_swap.py [--arms N] [--steps]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

import flexarm as fa
from flexarm.adapt import EstimateSettings, RealTime, RegulatorSettings, SelfTuningRegulator, payload_locus
from flexarm.control import ControllerBank, nominal_design
from flexarm.plant import SensorSuite, TruthPlant, controller_outputs
from flexarm.sweep.cases import truth_apparatus

KINDS = ("known-arm", "bank")


def step_times(arm, reg) -> np.ndarray:
    plant = TruthPlant(arm, fa.Payload.pendulum(1.8).locked(0.0))
    sensors = SensorSuite(arm.sensors, rng=0)
    r_c = plant.model.pad_radius_m
    out = []
    for k in range(25 * 60):
        if k in (60, 480):
            plant.apply_impulse(0.5)
        if k == 300:
            plant.release()
        y = controller_outputs(sensors.read(plant.outputs()), r_c)
        t0, c0 = time.perf_counter(), time.thread_time()
        u = reg.step(y, 0.0)
        out.append((time.perf_counter() - t0, time.thread_time() - c0))
        plant.advance(u)
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--arms", type=int, default=6)
    ap.add_argument("--steps", action="store_true")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f}")
    arm = fa.Apparatus.reference()
    nominal = nominal_design(arm)
    parts = {"locus": payload_locus(arm, design=nominal), "bank": ControllerBank(arm), "nominal": nominal}

    def controller(kind):
        st = RegulatorSettings(estimate=EstimateSettings(estimator=kind))
        return RealTime(SelfTuningRegulator(arm, settings=st, **parts))

    controller("bank")                                   # build the bank once (cached per process)
    if args.steps:
        for kind in KINDS:
            t = step_times(arm, controller(kind)) * 1e3
            print(f"{kind}: regulator step mean {t[:, 0].mean():.3f} ms wall / {t[:, 1].mean():.3f} ms CPU, "
                  f"p99 {np.percentile(t[:, 0], 99):.2f} ms, worst {t[:, 0].max():.2f} ms wall / "
                  f"{t[:, 1].max():.2f} ms CPU; {1500 / 60 / (t[:, 0].sum() / 1e3):.0f}x real time (steps only)")
        return
    rng = np.random.default_rng(2112)
    cases = [("R1", arm, f, s, False) for f in (1.2, 1.5, 1.8, 2.1, 2.4) for s in (0, 1)]
    for i in range(args.arms):
        p = {k: float(rng.uniform(-0.2, 0.2)) for k in ("beam_stiffness_error", "pad_mass_error",
                                                        "hub_inertia_error", "bob_mass_error")}
        p["hub_friction_n_m_s"] = float(rng.uniform(0.0, 0.05))
        cases.append((f"arm{i}", truth_apparatus(arm, p), round(float(rng.uniform(1.2, 2.4)), 3), 10 + i, False))
    cases += [("R1", arm, 1.8, s, True) for s in (0, 1)] + [(c[0], c[1], c[2], c[3], True) for c in cases[10:13]]
    res = {k: {"free": [], "false": 0, "locked": 0} for k in KINDS}
    for name, truth, f, seed, locked in cases:
        line = f"{name:5s} {f:5.3f} Hz seed {seed:2d} {'locked' if locked else 'free  '}"
        for kind in KINDS:
            t0 = time.process_time()
            m = fa.sim.run("disturbance", apparatus=truth, payload=fa.Payload.pendulum(f), controller=controller(kind),
                           seed=seed, payload_locked=locked).metrics.to_dict()
            cpu = time.process_time() - t0
            d, err = m.get("swap_delay_s"), m.get("frequency_error_pct")
            if locked:
                res[kind]["locked"] += 1
                res[kind]["false"] += int(d is not None or (m.get("swaps_before_excitation") or 0) > 0)
                line += f" | {kind}: swap {'none' if d is None else f'{d:.2f} s'} cpu {cpu:.1f} s"
            else:
                res[kind]["free"].append((d, err, f))
                line += (f" | {kind}: " + ("no swap" if d is None else f"{d:.3f} s ({d * f:.2f} periods) {err:+.2f} %")
                         + f", before {m.get('swaps_before_excitation')}, cpu {cpu:.1f} s")
        print(line, flush=True)
    for kind in KINDS:
        free = res[kind]["free"]
        sw = [(d, e, f) for d, e, f in free if d is not None]
        print(f"{kind}: {len(sw)}/{len(free)} free runs swapped; median delay "
              f"{statistics.median(d * f for d, _, f in sw):.2f} periods, largest {max(d * f for d, _, f in sw):.2f}; "
              f"median |error| {statistics.median(abs(e) for _, e, _ in sw):.2f} %, largest "
              f"{max(abs(e) for _, e, _ in sw):.2f} %, within 3 % {sum(abs(e) <= 3 for _, e, _ in sw)}; "
              f"false swaps {res[kind]['false']}/{res[kind]['locked']} locked")


if __name__ == "__main__":
    main()
