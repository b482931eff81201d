"""RealTime (the real-time wrapper) against the regulator alone: the same decisions over seeds. In its own file
so that the suite's two processes (pytest-xdist, a file each at a time) share the adaptive runs evenly."""

import pytest

import flexarm as fa
from flexarm.adapt import RealTime, SelfTuningRegulator, payload_locus
from flexarm.control import ControllerBank, nominal_design
from flexarm.sweep import wilson_interval

R1 = fa.Apparatus.reference()


@pytest.fixture(scope="module")
def parts():
    nominal = nominal_design(R1)
    return {"locus": payload_locus(R1, design=nominal), "bank": ControllerBank(R1), "nominal": nominal}


def test_the_algorithm_alone_makes_the_decisions_of_the_real_time_loop(parts):
    # RealTime spreads each fit over two periods and the payload estimate over several; alone, the regulator
    # does all of it in the period it is due. Over 2 frequencies x 2 scenarios x 3 seeds both make the same
    # decisions: the same number of swaps, to the same bank design, the identified frequencies within 3 % of each
    # other (the swap's own accuracy: it waits for 3 sigma <= 3 %, and the two estimates end on records of other
    # lengths), and the real-time swap later than the algorithm's, by less than 1 s (the latency of the spread
    # work: fits half a period later, estimates at 1-3 model evaluations a period).
    same = runs = 0
    for f in (1.5, 2.2):
        for scenario in ("disturbance", "drop-and-slew"):
            for seed in range(3):
                swaps = {}
                for wrapped in (False, True):
                    alone = SelfTuningRegulator(R1, **parts)
                    reg = RealTime(alone) if wrapped else alone
                    fa.run(scenario, payload=fa.Payload.pendulum(f), controller=reg, seed=seed)
                    swaps[wrapped] = [e for e in alone.events if e.kind == "swap"]
                a, w = swaps[False], swaps[True]
                runs += 1
                same += (len(a) == len(w) == 1 and a[0].controller == w[0].controller
                         and abs(a[0].identified_frequency_hz / w[0].identified_frequency_hz - 1) < 0.03
                         and 0.0 <= w[0].time_s - a[0].time_s < 1.0)
    assert wilson_interval(same, runs)[0] >= 0.7, f"{same} of {runs}"
