"""Synthesis on a family of plausible arms (issue 19, item 5): can each be designed at 60 Hz, how much faster
does its bank damp the swing than its nominal, and how long does the design take.

The arms: ``flexarm.control.synthesis.plausible_arms`` (seeded draws of beam length 0.6-1.2 m, first pinned mode
12-35 Hz, pad 1-4 kg, hub 0.03-0.15 kg·m², bob 0.1-0.5 kg; an aluminium beam of R1's depth, its thickness set by
the mode). Per arm, on its own default ±20 % set: the nominal (``synthesize``), then the bank's knots
(``synthesize_bank``); the ratio is the linear loop's swing decay rate under the bank design over that under the
nominal (``swing_decay_rate``), and the same ratio simulated (a 0.05 N·s tip impulse, noise-free sensors, the
envelope's decay rate of the true pendulum angle, as ``bank_damping.py``: on R1 the tuned designs' simulated
ratio is 5-29 % below the linear one, their swing poles coalescing at one decay rate). An arm whose synthesis
is refused is reported with the reason ``SynthesisError`` gives.

Run: python benchmarks/synthesis_family.py [--arms 12] [--first 0] [--knots 1.2 1.85 2.5] [--max-iter 250]
[--jobs 1]   (minutes per arm and knot on a shared 2-core machine; --first/--arms select a slice of the draws)
"""

from __future__ import annotations

import argparse
import time

import flexarm as fa
from flexarm.control import LQGController
from flexarm.control.robustness import UncertaintySet
from flexarm.control.synthesis import (
    SynthesisError,
    SynthesisSettings,
    first_pinned_mode_hz,
    plausible_arms,
    structural_limits,
    swing_decay_rate,
    synthesize,
    synthesize_bank,
)
from flexarm.params import Payload
from flexarm.sim import disturbance


def simulated_decay(arm, design, f: float) -> float:
    quiet = arm.replace(sensors={"vision_position_noise_m": 0.0, "vision_yaw_noise_rad": 0.0,
                                 "encoder_counts_per_rev": 2**40, "pendulum_noise_rad": 0.0})
    run = fa.sim.run(disturbance(impulse_n_s=0.05), apparatus=quiet, payload=Payload.pendulum(f),
                     controller=LQGController(design), seed=0, duration_s=14.0)
    return run.metrics.pendulum_decay_rate_per_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", type=int, default=12)
    ap.add_argument("--first", type=int, default=0, help="index of the first arm of the draws to design")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--knots", type=float, nargs="+", default=[1.2, 1.85, 2.5])
    ap.add_argument("--max-iter", type=int, default=250)
    ap.add_argument("--jobs", type=int, default=1)
    args = ap.parse_args()
    settings = SynthesisSettings(max_iter=args.max_iter)
    unc = UncertaintySet()
    print(f"knots {args.knots} Hz; ratio = swing decay under the bank design / under the nominal (linear loop); "
          f"max_iter {args.max_iter}")
    for i, (arm, drawn) in enumerate(plausible_arms(args.first + args.arms, seed=args.seed)):
        if i < args.first:
            continue
        head = (f"arm {i:2d}: L {drawn['beam_length_m']:.2f} m, t {1e3 * drawn['beam_thickness_m']:.1f} mm, "
                f"f1 {first_pinned_mode_hz(arm):5.1f} Hz, pad {drawn['pad_mass_kg']:.2f} kg, "
                f"hub {drawn['hub_inertia_kg_m2']:.3f} kg·m², bob {drawn['bob_mass_kg']:.2f} kg")
        t0 = time.perf_counter()
        try:
            arm.check_usable()
            nominal = synthesize(arm, unc, settings=settings)
            t_nom = time.perf_counter() - t0
            bank = synthesize_bank(arm, unc, args.knots, settings=settings, jobs=args.jobs)
        except (SynthesisError, ValueError) as exc:
            limits = structural_limits(arm, unc)
            why = str(exc).splitlines()[0][:300]
            print(f"{head} | REFUSED after {time.perf_counter() - t0:.0f} s: {why}"
                  + (f" [structural: {'; '.join(limits)}]" if limits and 'Nyquist' not in why else ""), flush=True)
            continue
        cells = []
        for r in bank:
            f = r.payload.floating_frequency_hz
            dn = swing_decay_rate(nominal.design, arm, Payload.pendulum(f))
            sim = simulated_decay(arm, r.design, f) / simulated_decay(arm, nominal.design, f)
            cells.append(f"{f:g} Hz {r.objective / dn:4.1f}x lin, {sim:4.1f}x sim (LQG {r.start_objective / dn:4.1f}x, "
                         f"{r.seconds:.0f} s)")
        print(f"{head} | nominal {t_nom:.0f} s | " + ", ".join(cells), flush=True)


if __name__ == "__main__":
    main()
