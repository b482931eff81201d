"""flexarm.sim.run: named scenarios with named controllers, results and metrics."""

import json

import numpy as np
import pytest

import flexarm as fa
from flexarm.errors import ParameterError


def test_run_result_shape_and_json():
    res = fa.run("disturbance", controller="nominal", seed=1, duration_s=9.0)
    assert res.signals.data.shape == (541, len(fa.sim.SIGNALS))
    assert res.scenario.name == "disturbance" and res.controller == "nominal" and res.seed == 1
    json.dumps(res.metrics.to_dict(), allow_nan=False)
    json.dumps([e.to_dict() for e in res.events], allow_nan=False)
    for key in ("scenario", "controller", "pendulum_frequency_hz", "duration_s", "wall_time_s", "excitation_time_s",
                "swaps", "detection_delay_s", "identified_frequency_hz", "frequency_error_pct", "pendulum_peak_rad",
                "pendulum_settling_time_s", "pendulum_decay_rate_per_s", "payload_rms_error_m",
                "payload_final_error_m", "peak_torque_n_m", "pendulum_over_the_top", "pendulum_rotating_at_end",
                "pendulum_late_rms_rad", "pendulum_settled", "controlled", "detected"):
        assert key in res.metrics.to_dict()
    assert res.metrics.pendulum_frequency_hz == 1.8  # the default payload
    assert res.metrics.swaps == ()
    assert [e.kind for e in res.events] == ["impulse", "release", "impulse"]
    # ended 1 s after the excitation: too soon to judge control (the last 5 s), and no swap by the nominal LQG
    assert res.metrics.controlled is None and res.metrics.detected is False


def test_durations_that_end_before_an_event_or_are_absurd_are_refused():
    # issue 14 item 4: a 3 s disturbance test used to end silently before its excitation at 8 s
    with pytest.raises(ParameterError, match=r"duration_s = 3 s ends before the disturbance scenario's impulse of "
                                             r"0\.5 N·s \(the excitation\) at 8 s; give duration_s > 8 s"):
        fa.run("disturbance", controller="nominal", duration_s=3.0)
    with pytest.raises(ParameterError, match=r"release and slew to 0\.4 rad \(the excitation\) at 2 s"):
        fa.run("drop-and-slew", controller="nominal", duration_s=2.0)
    with pytest.raises(ParameterError, match=r"vision dropout at 30 s"):
        fa.run("disturbance", controller="nominal", vision_dropouts=((30.0, 0.5),))
    # a million seconds would have allocated a 10.6 GB log; refused before anything is built
    with pytest.raises(ParameterError, match=r"MAX_DURATION_S = 3600 s"):
        fa.run("disturbance", controller="nominal", duration_s=1e6)


@pytest.mark.determinism
def test_same_seed_same_run():
    a = fa.run("drop-and-slew", seed=5, duration_s=3.0)
    b = fa.run("drop-and-slew", seed=5, duration_s=3.0)
    np.testing.assert_array_equal(a.signals.data, b.signals.data)
    c = fa.run("drop-and-slew", seed=np.random.SeedSequence(a.seed), duration_s=3.0)
    np.testing.assert_array_equal(a.signals.data, c.signals.data)


def test_drop_and_slew_locked_payload_reaches_its_target():
    res = fa.run("drop-and-slew", controller="nominal", payload_locked=True, duration_s=8.0)
    m = res.metrics.to_dict()
    assert m["payload_locked"] is True
    assert abs(m["slew_final_error_m"]) < 0.01 and abs(m["payload_final_error_m"]) < 0.01
    assert m["slew_time_to_1cm_s"] is not None and m["slew_time_to_1cm_s"] < 4.0
    assert m["pendulum_peak_rad"] is None  # the pendulum never moved
    assert np.all(res.signals["pendulum_locked"] == 1)


def test_rigid_payload_has_no_pendulum_metrics():
    res = fa.run("drop-and-slew", payload=fa.Payload.rigid(), controller="oracle", duration_s=6.0)
    m = res.metrics.to_dict()
    assert m["pendulum_frequency_hz"] is None and m["pendulum_peak_rad"] is None
    assert m["controllers_used"] == ["nominal"]  # the oracle of a rigid payload is the nominal design
    assert abs(m["slew_final_error_m"]) < 0.01


def test_oracle_uses_the_true_pendulum_and_designs_are_cached():
    from flexarm.controllers import design_parts  # the registry's bank (R1's design file) caches its designs

    bank = design_parts(fa.Apparatus.reference())["bank"]
    f = 2.05  # between two knots of R1's design file: designed on demand, checked, then cached
    a = fa.run("drop-and-slew", payload=fa.Payload.pendulum(f), controller="oracle", duration_s=2.5)
    design = bank.design(f)
    fa.run("drop-and-slew", payload=fa.Payload.pendulum(f), controller="oracle", duration_s=2.5, seed=3)
    assert bank.design(f) is design  # not designed again
    assert a.metrics.controllers_used == ("oracle 2.05 Hz",)


def test_sim_run_takes_objects_and_the_registry_takes_names():
    # sim knows no names: a name is a clear error there; the registry's run (fa.run) resolves it, then runs
    # the same engine: the same log, byte for byte, as the object the registry makes.
    ctrl = fa.controllers.make_controller("nominal", fa.Apparatus.reference())
    with pytest.raises(ParameterError, match=r"controller 'adaptive' is a name: flexarm.sim.run takes controller "
                                             r"objects; flexarm.run .* takes names"):
        fa.sim.run("disturbance", controller="adaptive", duration_s=9.0)
    by_object = fa.sim.run("disturbance", controller=ctrl, duration_s=9.0)
    by_name = fa.run("disturbance", controller="nominal", duration_s=9.0)
    assert by_object.metrics.controller == by_name.metrics.controller == "nominal"
    assert np.array_equal(by_object.signals.data, by_name.signals.data)
    # the oracle's object is named by its frequency; the run by the registry's name
    oracle = fa.run("disturbance", controller="oracle", payload=fa.Payload.pendulum(2.0), duration_s=9.0)
    assert oracle.controller == "oracle" and oracle.controller_object.name == "oracle 2.00 Hz"


def test_user_controller_object_and_bad_names():
    ctrl = fa.controllers.make_controller("nominal", fa.Apparatus.reference())
    ctrl.name = "mine"
    res = fa.run("disturbance", controller=ctrl, duration_s=9.0)
    assert res.controller == "mine" and res.metrics.controller == "mine"
    with pytest.raises(ParameterError, match="controller must be one of"):
        fa.run("disturbance", controller="pid", duration_s=9.0)
    with pytest.raises(ParameterError, match="unknown scenario"):
        fa.run("slew", duration_s=1.0)


def test_vision_dropouts_in_a_run():
    res = fa.run("disturbance", duration_s=9.0, vision_dropouts=((1.2, 0.25),))
    assert res.metrics.vision_lost_samples == 15
    assert np.all(np.isfinite(res.signals["torque_applied_n_m"]))


@pytest.mark.determinism
def test_a_large_impulse_that_sends_the_pendulum_over_the_top_is_not_settled():
    # benchmarks/large_disturbance.py: 2 N·s at 2.0 Hz under the previous ('rate-weighted') bank design of the
    # true frequency pumps the swing over the top (past 90° within 0.7 s of the impulse); once over, the bob's
    # path (how often it goes round: 8 to 500 rad) depends on the last bit of every operation, so no single
    # seed's trajectory is asserted. What holds for every seed and BLAS kernel: the metrics' definition (a run
    # whose |phi| passed 90° after the excitation is over the top, never settled nor controlled; on constructed
    # trajectories in tests/sim/test_metrics.py), and the statistic over seeds that this design goes over the top.
    from flexarm.control import LQGController, pendulum_design
    from flexarm.sim.metrics import OVER_THE_TOP_RAD
    from flexarm.sweep import wilson_interval

    pumping = pendulum_design(fa.Apparatus.reference(), 2.0, recipe="rate-weighted")
    scenario = fa.sim.disturbance(second_impulse_n_s=2.0)
    seeds = range(8)
    over = 0
    for seed in seeds:
        res = fa.run(scenario, payload=fa.Payload.pendulum(2.0), controller=LQGController(pumping, name="oracle"),
                         seed=seed)
        m = res.metrics.to_dict()
        after = res.signals["time_s"] >= scenario.excitation_time_s - 1e-9
        peak = float(np.max(np.abs(res.signals["pendulum_angle_rad"][after])))
        assert m["pendulum_peak_rad"] == peak
        assert m["pendulum_over_the_top"] is (peak > OVER_THE_TOP_RAD)
        if m["pendulum_over_the_top"]:
            over += 1
            assert m["pendulum_settling_time_s"] is None and m["pendulum_settled"] is False
            assert m["controlled"] is False
    # 95 % Wilson interval of the rate of going over the top: above one half (8 of 8 gives [0.68, 1])
    assert wilson_interval(over, len(seeds))[0] > 0.5
    # the same controller after the test's 0.5 N·s: settled and controlled (a decaying swing, not chaotic)
    m = fa.run("disturbance", payload=fa.Payload.pendulum(2.0), controller="oracle", seed=0).metrics.to_dict()
    assert m["pendulum_over_the_top"] is False and m["pendulum_settled"] is True and m["controlled"] is True
