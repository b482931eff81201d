"""Drop and slew at low payload frequency: how far off its target the slew ends, against the time of the swap.

Issue 5 asks the slew to end within 1 cm of its target. At 1.2–1.4 Hz the self-tuning regulator swaps
about 1 s before the slew ends (3 s quintic from 2 s), and the bank controller then damps a swing of about
30° by moving the pad. This script separates the two possible causes: the hand-over (the new estimator
still learning the swing) and the time of the swap itself.

For R1 at 1.2 and 1.4 Hz, seed 0, it prints the slew-end error (payload position minus target when the
profile ends, ``slew_final_error_m``) of

- the nominal controller, the oracle (the bank controller of the true frequency from the start) and the
  self-tuning regulator (with its swap time);
- a controller that runs the nominal LQG until a chosen time T and then the bank controller of the true
  frequency, handed over in two ways: *converged*, whose estimator has run in the background on the
  loop's measurements and torques since t = 0 (the best any identifier could hand over), and *mapped*,
  whose estimate is the nominal one mapped through the physical coordinates at T, pendulum states zero.

If the converged hand-over at the regulator's swap time is still off by more than 1 cm, the swap time
is what decides.

It then prints why, from the regulator's runs at 1.2, 1.4 and 1.8 Hz: the bank controller damps the swing
by moving the pad, and in the pendulum period after the swap the payload's excursion is proportional to
the swing (mm per radian of swing amplitude; for a pivot moved to add damping ratio zeta to a pendulum of
length l, the excursion is 2 zeta l per radian, and l goes as 1/f^2). The slew ends within 1 cm only if
the swing has been damped enough by then.

Run: python benchmarks/slew_end.py   (about 10 s)
"""

from __future__ import annotations

import numpy as np

import flexarm as fa
from flexarm.adapt.handover import transfer_estimate as _transfer_estimate
from flexarm.control import ControllerBank, LQGController, nominal_design
from flexarm.control.controller import TorqueBlend

SWAP_TIMES = (2.0, 3.0, 3.5, 4.0, 4.5)


class LateSwap:
    """Nominal LQG until ``swap_s``, then the given bank design (blended over 5 samples like the regulator)."""

    def __init__(self, arm: fa.Apparatus, nominal, design, swap_s: float, converged: bool) -> None:
        self.dt = arm.timing.dt
        self.name = "late-swap"
        self._arm, self._nominal, self._design = arm, nominal, design
        self._swap_s, self._converged = swap_s, converged
        self.reset()

    def reset(self) -> None:
        limit = self._arm.hub.torque_limit_n_m
        self._old = LQGController(self._nominal, torque_limit=limit, name="nominal")
        self._new = LQGController(self._design, torque_limit=limit, name="bank")
        self._blend = TorqueBlend()
        self._k, self._swapped = 0, False

    def step(self, y, r: float = 0.0) -> float:
        if not self._swapped and self._k * self.dt >= self._swap_s - 1e-9:
            self._swapped = True
            if not self._converged:
                self._new.set_tracking_state(self._old.tracking_state())
                self._new.set_estimate(_transfer_estimate(self._old, self._new))
            self._blend.start(self._old, 5)
        self._k += 1
        if self._swapped:
            return self._blend.apply(self._new, self._new.step(y, r), y, r)
        u = self._old.step(y, r)
        if self._converged:
            self._new.step(y, r)
            self._new.correct_last_input(u)  # its estimator sees the torque really applied
        return u


def main() -> None:
    arm = fa.Apparatus.reference()
    nominal, bank = nominal_design(arm), ControllerBank(arm)

    def end_mm(controller, f: float) -> tuple[float, dict]:
        m = fa.run("drop-and-slew", payload=fa.Payload.pendulum(f), controller=controller, seed=0).metrics.to_dict()
        return 1e3 * m["slew_final_error_m"], m

    print("slew-end error (mm), drop and slew, R1, seed 0; the slew ends at 5.0 s")
    for f in (1.2, 1.4):
        row = []
        for name in ("nominal", "oracle", "adaptive"):
            e, m = end_mm(name, f)
            swap = f" (swap at {m['swaps'][0]['time_s']:.2f} s)" if m["swaps"] else ""
            row.append(f"{name} {e:+.1f}{swap}")
        print(f"{f:.1f} Hz: " + ", ".join(row))
        _, design = bank.nearest(f)
        print(f"{'swap at T s':>14}" + "".join(f"{t:>9.2f}" for t in SWAP_TIMES))
        for converged in (True, False):
            errs = [end_mm(LateSwap(arm, nominal, design, t, converged), f)[0] for t in SWAP_TIMES]
            print(f"{'converged' if converged else 'mapped':>14}" + "".join(f"{e:>+9.1f}" for e in errs))

    print("\nthe pad's excursion while the bank controller damps the swing (regulator, seed 0)")
    print(f"{'f Hz':>5} {'swap s':>7} {'swing rad':>10} {'payload mm':>11} {'mm/rad':>7} {'swing at slew end':>18}")
    for f in (1.2, 1.4, 1.8):
        run = fa.run("drop-and-slew", payload=fa.Payload.pendulum(f), controller="adaptive", seed=0)
        t, sig = run.signals.t, run.signals
        t_swap = run.metrics.swaps[0]["time_s"]
        after = (t >= t_swap) & (t < t_swap + 1.0 / f)  # one pendulum period after the swap
        swing = np.ptp(sig["pendulum_angle_rad"][after]) / 2
        excursion = np.ptp(sig["payload_error_m"][after]) / 2
        end = (t >= 5.0 - 0.5 / f) & (t < 5.0 + 0.5 / f)  # the period around the slew's end
        swing_end = np.ptp(sig["pendulum_angle_rad"][end]) / 2
        print(f"{f:>5.1f} {t_swap:>7.2f} {swing:>10.3f} {1e3 * excursion:>11.1f} {1e3 * excursion / swing:>7.0f}"
              f" {swing_end:>18.3f}")


if __name__ == "__main__":
    main()
