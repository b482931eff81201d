"""How much faster the bank designs damp the pendulum than the nominal loop (issue 12's acceptance).

For each grid frequency: the decay rate of the true pendulum angle's envelope after a 0.05 N·s tip impulse
with noise-free sensors (the loops stay linear and unsaturated; ``flexarm.sim`` metrics
``pendulum_decay_rate_per_s``), under the nominal controller and under the bank design of the true frequency
(the oracle), for the robust designs (the defaults) and for the previous ones (the physics.md nominal, the
rate-weighted bank); beside them the linear prediction: -Re s of the payload branch under each loop
(``flexarm.control.robustness.check_plant`` on R1). The issue asks for 5x from 1.2 to 2.3 Hz and 4x at 2.4-2.5 Hz.

Run: python benchmarks/bank_damping.py   (about a minute)
"""

from __future__ import annotations

import flexarm as fa
from flexarm.control import LQGController, nominal_design, pendulum_design
from flexarm.control.robustness import check_plant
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
    sets = {"robust": (nominal_design(R1), "robust"), "previous": (nominal_design(R1, recipe="physics-md"),
                                                                  "rate-weighted")}
    print("decay rates (1/s) after a 0.05 N·s impulse, noise-free; ratio = bank / nominal (needed: 5x to 2.3 Hz, "
          "4x above); lin = the linear closed loop's payload branch")
    print(f"{'f Hz':>5} | {'robust: nominal':>15} {'bank':>6} {'ratio':>6} {'lin':>6} | "
          f"{'previous: nominal':>17} {'bank':>6} {'ratio':>6} {'lin':>6}")
    for f in GRID:
        cells = []
        for name, (nominal, recipe) in sets.items():
            bank = pendulum_design(R1, f, recipe=recipe)
            dn, db = decay(nominal, f), decay(bank, f)
            ln = -check_plant(nominal, R1, fa.Payload.pendulum(f)).branch.real
            lb = -check_plant(bank, R1, fa.Payload.pendulum(f)).branch.real
            width = 15 if name == "robust" else 17
            cells.append(f"{dn:>{width}.3f} {db:6.2f} {db / dn:6.1f} {lb / ln:6.1f}")
        print(f"{f:5.1f} | {cells[0]} | {cells[1]}", flush=True)


if __name__ == "__main__":
    main()
