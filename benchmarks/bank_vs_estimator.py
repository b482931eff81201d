"""The likelihood bank against today's known-arm estimate on records of arms in the ±20 % set (issue 21 item 4,
offline: the estimates on a fixed record, not the regulator's swap).

Each case draws (seeded) the four model errors of ``campaigns/robust.toml`` (EI, pad mass, hub inertia, bob
mass uniform in ±20 %), hub friction uniform in 0–0.05 N·m·s, a frequency from 1.2–2.4 Hz and an impulse of
0.4–1.5 N·s; runs R1's disturbance test on that truth with the nominal LQG; and gives both estimators the
1.5 s record from the first sample after the second impulse. Printed per case: the frequency error, σ, reduced
χ² and ``ready(0.03)`` of each; then a summary. Vision latency 1 frame (the bank's model); ``--latency2`` runs
the truth with 2 frames (not in the bank's model).

``--latencies`` adds the bank that also chooses the vision latency (``BankEstimator(latencies=(1, 2))``).

Run: python benchmarks/bank_vs_estimator.py [--cases N] [--latency2] [--latencies]
"""

from __future__ import annotations

import argparse
import os

import numpy as np

import flexarm as fa
from flexarm._threads import one_blas_thread
from flexarm.adapt import PayloadEstimator
from flexarm.adapt.likelihood_bank import BankEstimator, LikelihoodBank
from flexarm.sweep.cases import truth_apparatus


def record(run, t0: float, duration_s: float):
    s = run.signals
    k0 = int(np.searchsorted(s.t, t0 + 1e-9))
    k1 = k0 + round(duration_s / s.dt)
    y = np.column_stack([s["y_hub_angle_rad"], s["y_payload_position_m"], s["y_payload_yaw_rad"]])[k0:k1]
    return y, np.array(s["torque_applied_n_m"][k0:k1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=10)
    ap.add_argument("--latency2", action="store_true")
    ap.add_argument("--latencies", action="store_true")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f}")
    arm = fa.Apparatus.reference()
    bank = LikelihoodBank(arm)
    known = PayloadEstimator(arm, fa.control.nominal_design(arm))
    if args.latencies:
        BankEstimator(arm, latencies=(1, 2))                # build both banks once
    chosen = []
    rng = np.random.default_rng(2112)
    rows = []
    for case in range(args.cases):
        p = {k: float(rng.uniform(-0.2, 0.2)) for k in ("beam_stiffness_error", "pad_mass_error",
                                                        "hub_inertia_error", "bob_mass_error")}
        p["hub_friction_n_m_s"] = float(rng.uniform(0.0, 0.05))
        if args.latency2:
            p["vision_latency_frames"] = 2
        f = float(rng.uniform(1.2, 2.4))
        impulse = float(rng.uniform(0.4, 1.5))
        truth = truth_apparatus(arm, p)
        sc = fa.sim.disturbance(impulse_n_s=impulse)
        run = fa.run(sc, apparatus=truth, controller="nominal", payload=fa.Payload.pendulum(f), seed=case,
                         duration_s=9.6)
        t2 = 8.0
        y, u = record(run, t2 + 0.01, 1.5)
        eb = bank.estimate(y, u)
        ek = known.estimate(y, u)
        if args.latencies:                                # a fresh estimator: no warm start between cases
            with one_blas_thread():
                el = BankEstimator(arm, latencies=(1, 2)).start(y, u).run()
            chosen.append((el.frequency_hz / f - 1, el.reduced_chi2, el.ready(0.03)))
            print(f"   bank choosing the latency: {100 * chosen[-1][0]:+.2f} % (sigma {100 * el.relative_sigma:.2f} %, "
                  f"chi2 {el.reduced_chi2:.2f}, ready {el.ready(0.03)})")
        rows.append((f, eb.frequency_hz / f - 1, eb.relative_sigma, eb.reduced_chi2, eb.ready(0.03),
                     ek.frequency_hz / f - 1, ek.relative_sigma, ek.reduced_chi2, ek.ready(0.03)))
        print(f"case {case}: f {f:.3f} Hz, impulse {impulse:.2f} N s, EI {p['beam_stiffness_error']:+.2f} pad "
              f"{p['pad_mass_error']:+.2f} hub {p['hub_inertia_error']:+.2f} bob {p['bob_mass_error']:+.2f} friction "
              f"{p['hub_friction_n_m_s']:.3f} | bank {100 * rows[-1][1]:+.2f} % "
              f"(sigma {100 * eb.relative_sigma:.2f} %, "
              f"chi2 {eb.reduced_chi2:.2f}, ready {eb.ready(0.03)}, arm {np.round(eb.arm, 3).tolist()}) | known arm "
              f"{100 * rows[-1][5]:+.2f} % (sigma {100 * ek.relative_sigma:.2f} %, chi2 {ek.reduced_chi2:.2f}, "
              f"ready {ek.ready(0.03)})")
    r = np.array(rows, dtype=float)
    for name, off in (("bank", 1), ("known arm", 5)):
        err = np.abs(r[:, off])
        ready = r[:, off + 3] > 0.5
        believed = r[:, off + 2] <= 2.0
        print(f"{name}: median |error| {100 * np.median(err):.2f} %, largest {100 * err.max():.2f} %, within 3 % "
              f"{int(np.sum(err <= 0.03))}/{len(err)}, ready {int(ready.sum())}/{len(err)}, believed (chi2 <= 2) "
              f"{int(believed.sum())}/{len(err)}, ready and believed but > 3 % off "
              f"{int(np.sum(ready & believed & (err > 0.03)))}")
    if chosen:
        c = np.array(chosen, dtype=float)
        err = np.abs(c[:, 0])
        print(f"bank choosing the latency: median |error| {100 * np.median(err):.2f} %, "
              f"largest {100 * err.max():.2f} %, "
              f"within 3 % {int(np.sum(err <= 0.03))}/{len(err)}, believed (chi2 <= 2) {int(np.sum(c[:, 1] <= 2))}"
              f"/{len(err)}, ready {int(np.sum(c[:, 2] > 0.5))}/{len(err)}")


if __name__ == "__main__":
    main()
