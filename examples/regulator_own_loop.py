"""The self-tuning regulator in your own fixed-rate loop, its step time measured against the 60 Hz deadline.

``flexarm.adapt.SelfTuningRegulator`` needs nothing of ``flexarm.sim``: each period, read the sensors, call
``u = regulator.step(y, r)``, write the torque. In a loop with a deadline it runs in its real-time wrapper
(``flexarm.adapt.RealTime``: each fit spread over two periods, the payload estimate over a budget of model
evaluations per period, BLAS on one thread). Here the testbed's I/O is stood in for by the engine stepped
one period at a time (``flexarm.sim.ClosedLoop``: the truth plant, its sensors and the drop-and-slew
scenario); on the real arm those two lines are your drivers. The loop is paced by the wall clock: it sleeps to
each 1/60 s tick (``time.perf_counter`` deadlines, no drift), and counts the ticks it reached late.

    python examples/regulator_own_loop.py [--quick] [--seed N] [--pendulum-hz F]

Runs 8 s of drop and slew in real time (``--quick``: 3 s, before any swap). Prints the regulator's step time
(mean, 99th percentile, worst) against the 16.7 ms period, the late ticks (a tick the loop reached after its
time: the sleep overshot or the machine was busy) and the regulator's decisions.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import flexarm as fa
from flexarm.plant import SensorSuite, TruthPlant
from flexarm.sim import ClosedLoop, get_scenario


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 s instead of 8 s (for the tests)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pendulum-hz", type=float, default=1.8)
    args = parser.parse_args(argv)
    arm = fa.Apparatus.reference()
    scenario = get_scenario("drop-and-slew", duration_s=3.0 if args.quick else 8.0)
    # Design everything before the loop starts (about 1 s: the payload locus and the 14 bank controllers), so
    # that no step designs a controller on first use.
    bank = fa.control.ControllerBank(arm, precompute=True)
    algorithm = fa.adapt.SelfTuningRegulator(arm, bank=bank, slew_duration_s=scenario.slew_duration_s)
    regulator = fa.adapt.RealTime(algorithm)

    # The stand-in for the testbed's I/O: sensors are read at each tick, the torque is held for one period.
    payload = fa.Payload.pendulum(args.pendulum_hz).locked(scenario.hold_angle_rad)
    testbed = ClosedLoop(TruthPlant(arm, payload), SensorSuite(arm.sensors, rng=np.random.default_rng(args.seed)),
                         duration_s=scenario.duration_s, events=scenario.events)

    period = arm.timing.dt
    regulator.step(testbed.y, testbed.setpoint)  # warm up (the first step sets up its BLAS thread control, ~40 ms)
    regulator.reset()
    steps, late = [], 0
    next_tick = time.perf_counter()
    while not testbed.done:
        y, r = testbed.y, testbed.setpoint  # read the encoder and the camera (NaN for a lost frame), the set point
        t0 = time.perf_counter()
        u = regulator.step(y, r)
        steps.append(time.perf_counter() - t0)
        for event in regulator.drain_events():
            if event.kind in ("detect", "swap", "revert", "fallback"):
                hz = getattr(event, "identified_frequency_hz", None)
                print(f"  t = {testbed.time_s:5.2f} s  {event.kind}" + (f"  {hz:.3f} Hz" if hz else ""))
        testbed.step(u)  # write the motor; the stand-in's plant moves one period
        next_tick += period
        wait = next_tick - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        else:
            late += 1
    steps_ms = 1e3 * np.array(steps)
    print(f"{len(steps)} ticks of {1e3 * period:.1f} ms ({scenario.duration_s:g} s, {args.pendulum_hz:g} Hz pendulum): "
          f"regulator step mean {steps_ms.mean():.3f} ms, p99 {np.percentile(steps_ms, 99):.3f} ms, "
          f"worst {steps_ms.max():.3f} ms ({100 * steps_ms.max() / (1e3 * period):.0f} % of the period); "
          f"late ticks {late}; in use at the end: {regulator.active_name}")
    worst = np.argsort(steps_ms)[::-1][:3]
    print("slowest steps: " + ", ".join(f"{steps_ms[k]:.2f} ms at t = {k * period:.2f} s" for k in worst))
    print(deadline_line(steps_ms, 1e3 * period))
    return 0  # timings are measured and printed, not asserted: they depend on the machine


def deadline_line(steps_ms: np.ndarray, period_ms: float) -> str:
    """The verdict on the deadline: met by every step, or missed by how many of them (a step of a whole
    period or more misses it)."""
    missed = int(np.count_nonzero(np.asarray(steps_ms) >= period_ms))
    if missed == 0:
        return f"deadline ({period_ms:.1f} ms) met by every step"
    return f"deadline ({period_ms:.1f} ms) MISSED by {missed} of {len(steps_ms)} steps"


if __name__ == "__main__":
    sys.exit(main())
