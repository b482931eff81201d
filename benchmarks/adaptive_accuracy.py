"""Self-tuning regulator accuracy over the payload band: issue 5's acceptance figures, measured.

For every grid floating frequency (1.2–2.5 Hz) and seeds 0–4 (R1, sensor noise on):

- disturbance test (0.5 N·s impulses at 1 s, locked; release at 5 s; 0.5 N·s at 8 s): swaps before the
  second impulse, swaps after it, identified frequency error, detection delay (s and pendulum periods),
  pendulum decay rate after the swap against the nominal controller's (median, and how many runs reach
  5×; when the swing left at the swap is within a few times the noise-driven floor the rate is not
  measurable), 10 % settling time from the excitation against the nominal controller's;
- the same test with the pendulum never released (false swaps);
- drop and slew (45° hold, release and 0.4 rad slew at 2 s): swaps, frequency error, slew-end error;
- the decay after the swap without sensor noise: each detected run replayed on R1 with noise-free sensors,
  the bank controller the regulator chose swapped in at the regulator's swap time (its estimator run since
  t = 0, ``slew_end.LateSwap``), against the nominal controller on the same noise-free apparatus. This is
  what the swap does to the swing, where the noisy run's swing is often too close to its noise floor
  at the swap for its decay rate to be measured.

Run: python benchmarks/adaptive_accuracy.py   (about 9 minutes on one core)

``--acceptance`` prints issue 13's acceptance figures instead, per run: the swap delay after the excitation
in pendulum periods (delay × f), the identified frequency's error, the 10 % settling time against the
nominal loop's, and swaps in the locked run, for the grid bank and the on-demand designs
(``SupervisorSettings(bank=Bank.GRID)``, ``Bank.ON_DEMAND``), plus drop and slew (swap after the release,
slew-end error); then the
summary: median and largest delay in periods, the share of errors within 3 % and 5 %, runs settling
sooner than the nominal loop, false swaps (about 8 minutes on a shared 2-core VM).
"""

from __future__ import annotations

import math
import statistics

import numpy as np

import flexarm as fa
from flexarm.adapt import Bank, RealTime, RegulatorSettings, SelfTuningRegulator, SupervisorSettings, payload_locus
from flexarm.control import ControllerBank, LQGController, nominal_design
from flexarm.sim.metrics import envelope_fit
from slew_end import LateSwap

GRID = [round(1.2 + 0.1 * k, 1) for k in range(14)]
SEEDS = range(5)


def adaptive(arm, parts, settings: RegulatorSettings | None = None) -> RealTime:
    """The regulator as the registry's 'adaptive' makes it: in its real-time wrapper."""
    return RealTime(SelfTuningRegulator(arm, settings=settings, **parts))


def main() -> None:
    arm = fa.Apparatus.reference()
    nominal = nominal_design(arm)
    parts = {"locus": payload_locus(arm, design=nominal), "bank": ControllerBank(arm), "nominal": nominal}
    quiet = arm.replace(sensors={"vision_position_noise_m": 0.0, "vision_yaw_noise_rad": 0.0,
                                 "encoder_counts_per_rev": 2**40, "pendulum_noise_rad": 0.0})
    print(f"{'f Hz':>5} {'det':>5} {'false':>5} {'err % (median, max)':>20} {'delay s':>8} {'periods':>8} "
          f"{'decay/nom (≥5×)':>16} {'quiet (≥5×)':>12} {'settle a/n s':>14} | {'drop det':>8} {'drop err %':>10} "
          f"{'slew-end mm':>12}")
    total = {"runs": 0, "hit": 0, "false": 0, "locked_runs": 0, "drop_hit": 0, "err_over_3": 0, "quiet_5x": 0}
    for f in GRID:
        errs, delays, ratios, settle_a, settle_n, false, hits = [], [], [], [], [], 0, 0
        quiet_ratios = []
        quiet_nom = fa.run("disturbance", apparatus=quiet, payload=fa.Payload.pendulum(f),
                               controller=LQGController(nominal, torque_limit=arm.hub.torque_limit_n_m), seed=0)
        sigma_nom = quiet_nom.metrics.pendulum_decay_rate_per_s
        d_err, d_hit, slew_end = [], 0, []
        for seed in SEEDS:
            pend = fa.Payload.pendulum(f)
            run = fa.run("disturbance", payload=pend, controller=adaptive(arm, parts), seed=seed)
            nom = fa.run("disturbance", payload=pend, controller="nominal", seed=seed)
            locked = fa.run("disturbance", payload=pend, payload_locked=True,
                                controller=adaptive(arm, parts), seed=seed)
            m, mn = run.metrics.to_dict(), nom.metrics.to_dict()
            early = [s for s in m["swaps"] if s["time_s"] < m["excitation_time_s"]]
            late = [s for s in m["swaps"] if s["time_s"] >= m["excitation_time_s"]]
            false += len(early) + len(locked.metrics.swaps)
            if len(late) == 1 and not early:
                hits += 1
                errs.append(m["frequency_error_pct"])
                delays.append(m["detection_delay_s"])
                if m["pendulum_decay_rate_per_s"] and mn["pendulum_decay_rate_per_s"]:
                    ratios.append(m["pendulum_decay_rate_per_s"] / mn["pendulum_decay_rate_per_s"])
                settle_a.append(m["pendulum_settling_time_s"] or math.inf)
                settle_n.append(mn["pendulum_settling_time_s"] or math.inf)
                t_swap = late[0]["time_s"]
                _, design = parts["bank"].nearest(late[0]["identified_frequency_hz"])
                replay = fa.run("disturbance", apparatus=quiet, payload=pend, seed=seed,
                                    controller=LateSwap(arm, nominal, design, t_swap, converged=True))
                sig = replay.signals
                fit = envelope_fit(sig.t, sig["pendulum_angle_rad"], t_start=t_swap, frequency_hz=f)
                quiet_ratios.append(fit.decay_rate_per_s / sigma_nom)
            drop = fa.run("drop-and-slew", payload=pend, controller=adaptive(arm, parts),
                              seed=seed).metrics.to_dict()
            if len(drop["swaps"]) == 1:
                d_hit += 1
                d_err.append(drop["frequency_error_pct"])
            slew_end.append(1e3 * abs(drop["slew_final_error_m"]))
        total["runs"] += len(SEEDS)
        total["hit"] += hits
        total["false"] += false
        total["drop_hit"] += d_hit
        total["err_over_3"] += sum(abs(e) > 3.0 for e in errs)
        total["quiet_5x"] += sum(r >= 5 for r in quiet_ratios)
        branch = parts["locus"].critical_poles[np.argmin(np.abs(parts["locus"].frequencies_hz - f))]
        period = 2 * math.pi / branch.imag

        def med(v):
            return statistics.median(v) if v else float("nan")

        err_txt = f"{med(errs):+.1f}, {max(errs, key=abs):+.1f}" if errs else "—"
        print(f"{f:5.1f} {hits:>3}/{len(SEEDS)} {false:>5} {err_txt:>20} {med(delays):8.2f} "
              f"{med(delays) / period:8.1f} {med(ratios):9.1f} ({sum(r >= 5 for r in ratios)}/{len(ratios)}) "
              f"{med(quiet_ratios):5.1f} ({sum(r >= 5 for r in quiet_ratios)}/{len(quiet_ratios)}) "
              f"{med(settle_a):6.1f}/{med(settle_n):6.1f} | "
              f"{d_hit:>6}/{len(SEEDS)} {med(d_err):+10.1f} {med(slew_end):12.1f}")
    n = total["runs"]
    print(f"disturbance test: {total['hit']}/{n} runs with exactly one swap after the second impulse; "
          f"false swaps (before it, or with the pendulum locked): {total['false']} in {2 * n} runs; "
          f"drop and slew: {total['drop_hit']}/{n} runs with one swap; identified frequency off by more than 3 % in "
          f"{total['err_over_3']} of {total['hit']} detections; decay after the swap >= 5x the nominal's without "
          f"sensor noise in {total['quiet_5x']} of {total['hit']}")


def acceptance() -> None:
    arm = fa.Apparatus.reference()
    nominal = nominal_design(arm)
    parts = {"locus": payload_locus(arm, design=nominal), "bank": ControllerBank(arm), "nominal": nominal}
    rows = {"grid": [], "on-demand": []}
    locked_swaps = drop_fail = 0
    drop_rows = []
    print(f"{'f Hz':>5} {'seed':>4} | {'bank':>9} {'periods':>7} {'err %':>6} {'settle a/n s':>13} | "
          f"{'locked':>6} | {'drop periods':>12} {'drop err %':>10} {'slew-end mm':>11}")
    for f in GRID:
        pend = fa.Payload.pendulum(f)
        for seed in SEEDS:
            nom = fa.run("disturbance", payload=pend, controller="nominal", seed=seed).metrics.to_dict()
            for mode in rows:
                reg = adaptive(arm, parts, RegulatorSettings(supervisor=SupervisorSettings(bank=Bank(mode))))
                m = fa.run("disturbance", payload=pend, controller=reg, seed=seed).metrics.to_dict()
                late = [s for s in m["swaps"] if s["time_s"] >= m["excitation_time_s"]]
                ok = len(late) == 1 and len(m["swaps"]) == 1
                delay = m["detection_delay_s"] * f if ok else math.inf
                err = m["frequency_error_pct"] if ok else math.inf
                sa, sn = m["pendulum_settling_time_s"] or math.inf, nom["pendulum_settling_time_s"] or math.inf
                rows[mode].append((f, seed, delay, err, sa, sn))
                lead = f"{f:5.1f} {seed:>4} |" if mode == "grid" else ""
                print(f"{lead} {mode:>9} {delay:7.2f} {err:+6.2f} {sa:6.2f}/{sn:6.2f}", end=" |")
            locked = fa.run("disturbance", payload=pend, payload_locked=True, seed=seed,
                                controller=adaptive(arm, parts)).metrics.to_dict()
            locked_swaps += len(locked["swaps"])
            drop = fa.run("drop-and-slew", payload=pend, controller=adaptive(arm, parts),
                              seed=seed).metrics.to_dict()
            if len(drop["swaps"]) == 1:
                d_periods = (drop["swaps"][0]["time_s"] - drop["excitation_time_s"]) * f
                drop_rows.append((f, d_periods, drop["frequency_error_pct"], 1e3 * abs(drop["slew_final_error_m"])))
                print(f" {len(locked['swaps']):>6} | {d_periods:12.2f} {drop['frequency_error_pct']:+10.2f} "
                      f"{1e3 * abs(drop['slew_final_error_m']):11.1f}", flush=True)
            else:
                drop_fail += 1
                print(f" {len(locked['swaps']):>6} | {len(drop['swaps'])} swaps", flush=True)
    for mode, r in rows.items():
        delays = [x[2] for x in r]
        errs = [abs(x[3]) for x in r]
        sooner = sum(x[4] < x[5] for x in r)
        print(f"{mode}: {len(r)} runs; swap delay median {statistics.median(delays):.2f} periods, largest "
              f"{max(delays):.2f}, over 2.5: {sum(d > 2.5 for d in delays)}; |error| within 3 %: "
              f"{sum(e <= 3 for e in errs)}/{len(r)}, within 5 %: {sum(e <= 5 for e in errs)}/{len(r)}; "
              f"settled sooner than the nominal loop: {sooner}/{len(r)}")
    ends = [x[3] for x in drop_rows]
    print(f"locked runs: {locked_swaps} swaps in {len(GRID) * len(SEEDS)}; drop and slew: "
          f"{len(drop_rows)}/{len(GRID) * len(SEEDS)} with one swap, median "
          f"{statistics.median(x[1] for x in drop_rows):.2f} periods after the release, slew end within 1 cm in "
          f"{sum(e < 10 for e in ends)}/{len(drop_rows)} (the others at "
          f"{sorted({x[0] for x in drop_rows if x[3] >= 10})} Hz)")


if __name__ == "__main__":
    import sys

    acceptance() if "--acceptance" in sys.argv else main()
