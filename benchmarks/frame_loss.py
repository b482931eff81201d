"""The self-tuning regulator with lost vision frames: detections, delay and false swaps against the loss rate.

Issue 5 asks that a dropped vision frame neither crash a run nor cause a swap. This script measures what
random frame loss (``Apparatus.sensors.vision_dropout_probability``) does to detection, with and without the
regulator's bridging of short gaps (``RegulatorSettings.bridge_frames``; 0 leaves every lost frame to the
trackers as a missing sample):

- disturbance test, R1, pendulum at 1.2, 1.4, 1.6, 1.8, 2.0 and 2.3 Hz, seeds 0-2: runs with exactly one
  swap after the second impulse, median detection delay, frequencies more than 3 % off;
- with the pendulum locked (disturbance and drop-and-slew tests, 8 seeds each): runs with any swap.

Run: python benchmarks/frame_loss.py   (about 2 minutes)
"""

from __future__ import annotations

import statistics

import flexarm as fa
from flexarm.adapt import FrontEndSettings, RealTime, RegulatorSettings, SelfTuningRegulator, payload_locus
from flexarm.control import ControllerBank, nominal_design

FREQUENCIES = (1.2, 1.4, 1.6, 1.8, 2.0, 2.3)
SEEDS = range(3)
LOSS = (0.0, 0.01, 0.03, 0.1)


def main() -> None:
    r1 = fa.Apparatus.reference()
    nominal = nominal_design(r1)
    parts = {"locus": payload_locus(r1, design=nominal), "bank": ControllerBank(r1, precompute=True),
             "nominal": nominal}
    print(f"R1, disturbance test at {', '.join(map(str, FREQUENCIES))} Hz x seeds 0-{max(SEEDS)}; "
          "locked: both tests x 8 seeds")
    print(f"{'frames lost':>11} {'bridge':>6} {'one swap':>9} {'median delay s':>15} {'> 3 % off':>10} "
          f"{'locked runs swapping':>21}")
    for loss in LOSS:
        arm = r1.replace(sensors={"vision_dropout_probability": loss})
        for bridge in ((2, 0) if loss else (2,)):
            settings = RegulatorSettings(front_end=FrontEndSettings(bridge_frames=bridge))
            one, off, delays = 0, 0, []
            for f in FREQUENCIES:
                for seed in SEEDS:
                    reg = RealTime(SelfTuningRegulator(r1, settings=settings, **parts))
                    m = fa.run("disturbance", apparatus=arm, payload=fa.Payload.pendulum(f), controller=reg,
                                   seed=seed).metrics.to_dict()
                    delay = m["detection_delay_s"]
                    if len(m["swaps"]) == 1 and delay is not None and delay > 0:
                        one += 1
                        delays.append(delay)
                        off += abs(m["frequency_error_pct"]) > 3.0
            locked = 0
            for scenario in ("disturbance", "drop-and-slew"):
                for seed in range(8):
                    reg = RealTime(SelfTuningRegulator(r1, settings=settings, **parts))
                    m = fa.run(scenario, apparatus=arm, payload=fa.Payload.pendulum(1.2 + 0.2 * (seed % 7)),
                                   payload_locked=True, controller=reg, seed=seed).metrics.to_dict()
                    locked += bool(m["swaps"])
            n = len(FREQUENCIES) * len(SEEDS)
            median = statistics.median(delays) if delays else float("nan")
            print(f"{100 * loss:>10.0f}% {bridge:>6} {one:>5}/{n:<3} {median:>15.2f} {off:>10} {locked:>17}/16",
                  flush=True)


if __name__ == "__main__":
    main()
