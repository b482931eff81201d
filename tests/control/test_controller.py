"""The LQG controller as a real-time object: conformance, dropped frames, slew profile, bumpless state."""

import math

import numpy as np
import pytest

import flexarm as fa
from flexarm.control import LQGController, QuinticProfile, check_controller, nominal_design, pendulum_design
from flexarm.control.conformance import ConformanceError
from flexarm.errors import DataError, ParameterError

R1 = fa.Apparatus.reference()


@pytest.mark.parametrize("design", [nominal_design(R1), pendulum_design(R1, 1.6)], ids=lambda d: d.label)
def test_lqg_controllers_pass_conformance(design):
    check_controller(LQGController(design))


def test_conformance_check_catches_a_stateful_controller_without_reset():
    class Leaky:
        dt = 1 / 60

        def __init__(self):
            self.n = 0

        def reset(self):
            pass

        def step(self, y, r):
            self.n += 1
            return float(self.n)

    with pytest.raises(ConformanceError, match="reset"):
        check_controller(Leaky())


def test_dropped_frame_predicts_without_vision():
    # With the vision channels NaN, the update equals the one with those innovations set to zero.
    c1, c2 = LQGController(nominal_design(R1)), LQGController(nominal_design(R1))
    rng = np.random.default_rng(3)
    for _ in range(20):
        y = rng.normal(scale=1e-3, size=3)
        c1.step(y)
        c2.step(y)
    y = np.array([1e-3, np.nan, np.nan])
    u1 = c1.step(y)
    x_pred = c2.estimate
    m = c2.design.model
    u2 = c2.step(np.array([1e-3, *(m.C @ x_pred)[1:]]))
    assert u1 == pytest.approx(u2, rel=1e-12)
    np.testing.assert_allclose(c1.estimate, c2.estimate, rtol=1e-12, atol=1e-15)
    with pytest.raises(DataError, match=r"y must have shape \(3,\)"):
        c1.step(np.zeros(4))


def test_quintic_profile_boundary_conditions():
    p = QuinticProfile(t0=2.0, duration=3.0, p0=0.1, p1=0.5)
    assert p.evaluate(1.0) == (0.1, 0.0, 0.0)
    assert p.evaluate(5.0) == (0.5, 0.0, 0.0)
    mid = p.evaluate(3.5)
    assert mid[0] == pytest.approx(0.3)  # symmetric minimum-jerk profile
    assert mid[1] == pytest.approx(1.875 * 0.4 / 3.0)  # peak rate 15/8 Δ/T
    # Peak acceleration 10/sqrt(3) Δ/T² at τ = 1/2 − sqrt(3)/6.
    tau = 0.5 - math.sqrt(3) / 6
    assert p.evaluate(2.0 + 3.0 * tau)[2] == pytest.approx(10 / math.sqrt(3) * 0.4 / 9.0, rel=1e-9)
    # Re-targeting mid-slew keeps position, rate and acceleration continuous.
    q = QuinticProfile(t0=3.5, duration=2.0, p0=mid[0], p1=-0.2, v0=mid[1], a0=mid[2])
    np.testing.assert_allclose(q.evaluate(3.5 + 1e-9), mid, atol=1e-7)
    with pytest.raises(ParameterError, match="duration must be a positive"):
        QuinticProfile(0.0, 0.0, 0.0, 1.0)


def test_setpoint_change_starts_a_slew_with_rigid_body_feedforward():
    ctl = LQGController(nominal_design(R1), slew_duration_s=3.0)
    m = ctl.design.model
    torques, refs = [], []
    x = np.zeros(m.n_states)
    # Closed loop on the design model itself: the tracking error stays zero, so u = u_ff = J θ̈_ref.
    for _ in range(240):
        y = m.C @ x
        u = ctl.step(y, 0.3)
        torques.append(u)
        refs.append(ctl.reference)
        x = m.A @ x + m.B[:, 0] * u
    assert refs[-1] == pytest.approx(0.3)
    peak = 10 / math.sqrt(3) * 0.3 / 9.0 * m.rigid_inertia  # J · peak θ̈ of the quintic
    assert max(np.abs(torques)) == pytest.approx(peak, rel=0.05)
    assert abs((m.physical @ x)[0] - 0.3) < 1e-3


def test_estimate_can_be_read_and_set():
    ctl = LQGController(nominal_design(R1))
    x = np.arange(ctl.design.model.n_states, dtype=float) * 1e-3
    ctl.set_estimate(x)
    np.testing.assert_array_equal(ctl.estimate, x)
    with pytest.raises(ParameterError, match="estimate must be a finite array"):
        ctl.set_estimate(np.zeros(3))


@pytest.mark.parametrize("dropped", [True, False])
def test_estimate_from_replays_the_estimator_over_recorded_data(dropped):
    # A controller stepped through a closed loop (with saturated torques, and a dropped frame or none) and
    # a fresh one replayed over the same measurements and applied torques from the same starting estimate
    # hold the same estimate. Without a dropped frame the replay is the closed form F^n x0 + sum F^j [B, L] w.
    design = pendulum_design(R1, 1.6)
    live = LQGController(design, torque_limit=0.5)
    rng = np.random.default_rng(11)
    x0 = rng.normal(scale=1e-3, size=design.model.n_states)
    live.set_estimate(x0)
    ys, us = [], []
    for k in range(90):
        y = rng.normal(scale=2e-3, size=3)
        if dropped and k == 40:
            y[1:] = np.nan
        us.append(live.step(y, 0.2))
        ys.append(y)
    assert max(abs(u) for u in us) == pytest.approx(0.5)  # the replay must use the clipped torque
    replayed = LQGController(design)
    replayed.estimate_from(x0, np.array(ys), np.array(us))
    np.testing.assert_allclose(replayed.estimate, live.estimate, rtol=1e-12, atol=1e-15)
    replayed.estimate_from(x0, np.zeros((0, 3)), np.zeros(0))  # no samples: the starting estimate
    np.testing.assert_array_equal(replayed.estimate, x0)
    with pytest.raises(DataError, match="estimate_from needs"):
        replayed.estimate_from(x0, np.zeros((5, 3)), np.zeros(4))
    with pytest.raises(DataError, match="must be finite"):
        replayed.estimate_from(x0, np.zeros((2, 3)), np.array([0.0, np.nan]))
