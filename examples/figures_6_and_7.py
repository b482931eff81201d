"""Reproduce Figures 6 and 7 of Alder & Rock (ACC 1993) with the self-tuning regulator.

Figure 6, the disturbance test: a tip impulse with the pendulum locked (rejected, no adaptation), the release
at rest (no adaptation), a second impulse (detect, identify, swap, damp). Figure 7, drop and slew: the
pendulum held at 45° is released as a 0.4 rad slew starts; the regulator identifies the payload during the
slew and swaps in the controller designed for it.

    python examples/figures_6_and_7.py [--quick] [--out DIR] [--pendulum-hz F] [--seed N]

``--quick`` shortens the runs (the disturbance test to 12 s, drop and slew to 8 s: both still past the swap).
The figures are written to DIR (default ``out/examples``); the script fails if either run does not swap.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import flexarm as fa
from flexarm.figures import figure6, figure7


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shortened runs (for the tests)")
    parser.add_argument("--out", type=Path, default=Path("out/examples"))
    parser.add_argument("--pendulum-hz", type=float, default=1.8)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    payload = fa.Payload.pendulum(args.pendulum_hz)
    ok = True
    for scenario, draw, quick_s in (("disturbance", figure6, 12.0), ("drop-and-slew", figure7, 8.0)):
        run = fa.run(scenario, payload=payload, controller="adaptive", seed=args.seed,
                         duration_s=quick_s if args.quick else None)
        path = draw(run, out=args.out / f"{run.scenario.figure}_{scenario.replace('-', '_')}.png")
        m = run.metrics.to_dict()
        if m["n_swaps"]:
            print(f"{scenario}: swap {m['swap_delay_s']:.2f} s after the excitation to the design for "
                  f"{m['identified_frequency_hz']:.3f} Hz (truth {args.pendulum_hz:.3f} Hz, "
                  f"{m['frequency_error_pct']:+.1f} %); pendulum peak {m['pendulum_peak_rad']:.3f} rad -> {path}")
        else:
            print(f"{scenario}: NO swap in {m['duration_s']:.0f} s -> {path}")
            ok = False
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
