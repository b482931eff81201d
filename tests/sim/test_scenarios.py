"""The two experiments as data (physics.md §9)."""

import math

import pytest

from flexarm.errors import ParameterError
from flexarm.sim.engine import Impulse, Release, SetPoint, VisionDropout
from flexarm.sim.scenarios import disturbance, drop_and_slew, get_scenario


def test_disturbance_order_of_events():
    sc = disturbance()
    kinds = [type(e) for e in sc.events]
    assert kinds == [Impulse, Release, Impulse]  # impulse (locked), release at rest, second impulse
    first, release, second = sc.events
    assert first.time_s < release.time_s < second.time_s < sc.duration_s
    assert sc.hold_angle_rad == 0.0  # locked hanging straight down (PAPER)
    assert sc.excitation_time_s == second.time_s
    assert sc.releases and sc.figure == "figure6"


def test_drop_and_slew_releases_as_the_slew_starts():
    sc = drop_and_slew()
    release = [e for e in sc.events if isinstance(e, Release)]
    slew = [e for e in sc.events if isinstance(e, SetPoint)]
    assert len(release) == len(slew) == 1
    assert release[0].time_s == slew[0].time_s == 2.0  # 2 s of regulation, then drop and slew (PAPER)
    assert sc.hold_angle_rad == pytest.approx(math.pi / 4)  # held at 45° (PAPER)
    assert 0.3 <= slew[0].setpoint_rad <= 0.5 and sc.slew_duration_s == 3.0
    assert sc.excitation_time_s == 2.0


@pytest.mark.parametrize("name", ["disturbance", "drop-and-slew"])
def test_locked_variant_never_releases(name):
    sc = get_scenario(name, payload_locked=True)
    assert not sc.releases
    assert not any(isinstance(e, Release) for e in sc.events)
    assert get_scenario(name, duration_s=7.5).duration_s == 7.5


def test_bad_parameters_are_refused():
    with pytest.raises(ParameterError, match="first_impulse_s < release_s < second_impulse_s"):
        disturbance(release_s=9.0)
    with pytest.raises(ParameterError, match="unknown scenario"):
        get_scenario("slew")
    with pytest.raises(ParameterError, match="duration_s"):
        drop_and_slew(duration_s=0.0)
    with pytest.raises(ParameterError, match="duration_s"):
        VisionDropout(1.0, 0.0)


def test_vision_dropouts_are_added_in_time_order():
    sc = disturbance().with_vision_dropouts(((6.0, 0.5), (0.2, 0.1)))
    times = [e.time_s for e in sc.events]
    assert times == sorted(times)
    assert sum(isinstance(e, VisionDropout) for e in sc.events) == 2
