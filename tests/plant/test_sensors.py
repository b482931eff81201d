"""Sensors: quantisation, latency, noise statistics, bias, dropped frames, determinism."""

import math

import numpy as np
import pytest

import flexarm as fa
from flexarm.plant import SensorSuite, TruthPlant, controller_outputs


def _truth(theta=0.1, x=1.0, y=0.2, yaw=0.05, phi=0.3):
    return {"theta": theta, "pad_x": x, "pad_y": y, "pad_yaw": yaw, "phi": phi}


def test_encoder_quantisation():
    s = SensorSuite(fa.Sensors(), rng=0)
    q = 2 * math.pi / 16384
    r = s.read(_truth(theta=0.123456))
    assert r.hub_angle / q == pytest.approx(round(r.hub_angle / q), abs=1e-9)
    assert abs(r.hub_angle - 0.123456) <= q / 2


def test_vision_latency_one_frame():
    s = SensorSuite(fa.Sensors(vision_position_noise_m=0.0, vision_yaw_noise_rad=0.0), rng=0)
    first = s.read(_truth(x=1.0))
    second = s.read(_truth(x=2.0))
    third = s.read(_truth(x=3.0))
    assert (first.pad_x, second.pad_x, third.pad_x) == (1.0, 1.0, 2.0)


def test_noise_statistics_and_bias():
    sens = fa.Sensors(vision_bias_x_m=0.003, vision_bias_yaw_rad=-0.002)
    s = SensorSuite(sens, rng=np.random.default_rng(7))
    xs = np.array([[r.pad_x, r.pad_yaw] for r in (s.read(_truth()) for _ in range(20000))])
    # mean = truth + bias within 4 standard errors; standard deviation within 2 %.
    assert xs[:, 0].mean() == pytest.approx(1.003, abs=4 * 5e-4 / math.sqrt(20000))
    assert xs[:, 1].mean() == pytest.approx(0.048, abs=4 * 5e-3 / math.sqrt(20000))
    assert xs[:, 0].std() == pytest.approx(5e-4, rel=0.02)
    assert xs[:, 1].std() == pytest.approx(5e-3, rel=0.02)


@pytest.mark.determinism
def test_dropped_frames_are_nan_and_deterministic():
    sens = fa.Sensors(vision_dropout_probability=0.3)
    a = [SensorSuite(sens, rng=3).read(_truth()) for _ in range(1)]
    s1, s2 = SensorSuite(sens, rng=3), SensorSuite(sens, rng=3)
    r1 = [s1.read(_truth()) for _ in range(500)]
    r2 = [s2.read(_truth()) for _ in range(500)]
    assert r1 == r2 and a[0] == r1[0]
    dropped = [not r.vision_valid for r in r1]
    assert 0.22 < np.mean(dropped) < 0.38
    bad = next(r for r in r1 if not r.vision_valid)
    assert math.isnan(bad.pad_x) and math.isfinite(bad.hub_angle)
    y = controller_outputs(bad, 1.0)
    assert math.isfinite(y[0]) and np.isnan(y[1:]).all()


def test_controller_outputs_linearise_to_y_pad(r1):
    # R_c·atan2(y, x) ≈ R_c θ + deflection = the y_pad output of the linear model, at any hub angle.
    plant = TruthPlant(r1, fa.Payload.rigid())
    plant.reset(theta=2.5)
    plant.apply_impulse(0.3)
    plant.advance(0.0)
    plant.advance(0.0)
    truth = plant.outputs()
    s = SensorSuite(fa.Sensors(vision_position_noise_m=0.0, vision_yaw_noise_rad=0.0, vision_latency_frames=0,
                               encoder_counts_per_rev=2**30), rng=0)
    y = controller_outputs(s.read(truth), plant.model.pad_radius_m)
    lin = fa.plant.linearize(r1, fa.Payload.rigid())
    y_lin = lin.C[:3] @ np.concatenate([plant.state.q[:-1], plant.state.qd[:-1]])
    np.testing.assert_allclose(y, y_lin, atol=1e-8)


def test_pendulum_angle_is_not_a_controller_output():
    r = SensorSuite(fa.Sensors(), rng=0).read(_truth(phi=0.7))
    assert r.pendulum_angle == pytest.approx(0.7, abs=0.02)
    y = controller_outputs(r, 1.0)
    assert y.shape == (3,) and not np.any(np.isclose(y, r.pendulum_angle))
