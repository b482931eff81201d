"""How much faster the bank designs damp the pendulum than the nominal loop (issues 12 and 19's acceptance).

For each grid frequency: the decay rate of the true pendulum angle's envelope after a 0.05 N·s tip impulse
with noise-free sensors (the loops stay linear and unsaturated; ``flexarm.sim`` metrics
``pendulum_decay_rate_per_s``), under the nominal controller and under the bank design of the true frequency
(the oracle), for the synthesised designs (R1's design file, ``flexarm.control.designfile.find_designs``: tuned
knots, interpolated and checked between them) and for the 'robust' LQG recipe they start from; beside them the
linear prediction: the decay rate of the slowest closed-loop pole that carries the swing
(``flexarm.control.synthesis.swing_decay_rate`` on R1). Issue 19 asks for 5x from 1.2 to 2.3 Hz and 4x at
2.4-2.5 Hz.

Run: python benchmarks/bank_damping.py   (a few minutes)
"""

from __future__ import annotations

import flexarm as fa
from flexarm.control import LQGController, nominal_design, pendulum_design
from flexarm.control.bank import ON_DEMAND_SET
from flexarm.control.designfile import find_designs
from flexarm.control.synthesis import swing_decay_rate
from flexarm.sim import disturbance

R1 = fa.Apparatus.reference()
QUIET = R1.replace(sensors={"vision_position_noise_m": 0.0, "vision_yaw_noise_rad": 0.0,
                            "encoder_counts_per_rev": 2**40, "pendulum_noise_rad": 0.0})
GRID = [round(1.2 + 0.1 * k, 1) for k in range(14)]


def decay(design, f: float) -> float:
    run = fa.run(disturbance(impulse_n_s=0.05), apparatus=QUIET, payload=fa.Payload.pendulum(f),
                     controller=LQGController(design), seed=0, duration_s=14.0)
    return run.metrics.pendulum_decay_rate_per_s


def main() -> None:
    found = find_designs(R1)
    if found is None:
        raise SystemExit("no design file for R1 (run: flexarm design --out DIR; FLEXARM_DESIGN_DIR=DIR)")
    print(f"synthesised designs: {found.path.name}; knots {', '.join(f'{f:g}' for f in found.knots_hz)} Hz")
    print("decay rates (1/s) after a 0.05 N·s impulse, noise-free; ratio = bank / nominal (needed: 5x to 2.3 Hz, "
          "4x above); lin = the same ratio of the linear loop's slowest swing pole")
    print(f"{'f Hz':>5} | {'nominal':>7} | {'synth bank':>10} {'ratio':>6} {'lin':>6} | {'LQG bank':>8} {'ratio':>6} "
          f"{'lin':>6} | design")
    nominal = found.nominal
    assert nominal_design(R1).K.shape == nominal.K.shape
    for f in GRID:
        p = fa.Payload.pendulum(f)
        synth, report = found.checked(f, ON_DEMAND_SET)
        lqg = pendulum_design(R1, f)
        dn, ds, dl = decay(nominal, f), decay(synth, f), decay(lqg, f)
        ln = swing_decay_rate(nominal, R1, p)
        print(f"{f:5.1f} | {dn:7.3f} | {ds:10.2f} {ds / dn:6.1f} {swing_decay_rate(synth, R1, p) / ln:6.1f} | "
              f"{dl:8.2f} {dl / dn:6.1f} {swing_decay_rate(lqg, R1, p) / ln:6.1f} | {synth.label}"
              f"{'' if report.passed else ' (check FAILED)'}", flush=True)


if __name__ == "__main__":
    main()
