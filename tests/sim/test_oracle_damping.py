"""The nominal loop rejects a tip impulse; the bank design of the true frequency damps the pendulum.

Decay rates are fitted to the envelope of the logged (true) pendulum angle, with noise-free sensors so that
the envelope is not cut short by the noise floor (with R1's sensor noise the nominal loop keeps the pendulum
swinging at 2–12 mrad rms, which a heavily damped swing reaches within a cycle). The nonlinear plant, the
discrete controllers and the vision latency in the engine are checked against the linear analysis: the
decay rate is −Re s of the payload branch of the linear closed loop (``flexarm.control.robustness``).
"""

import pytest

import flexarm as fa
from flexarm.control import ControllerBank, LQGController, nominal_design
from flexarm.control.robustness import check_plant
from flexarm.sim import disturbance

R1 = fa.Apparatus.reference()
QUIET = R1.replace(sensors={"vision_position_noise_m": 0.0, "vision_yaw_noise_rad": 0.0,
                            "encoder_counts_per_rev": 2**40, "pendulum_noise_rad": 0.0})
GRID = [round(1.2 + 0.1 * k, 1) for k in range(14)]


def _decay(controller, f, scenario=None):
    run = fa.run(scenario or disturbance(impulse_n_s=0.05), apparatus=QUIET, payload=fa.Payload.pendulum(f),
                     controller=controller, seed=0, duration_s=None if scenario else 14.0)
    return run.metrics.pendulum_decay_rate_per_s, run.metrics.peak_torque_n_m


def _linear(design, f):
    return -check_plant(design, R1, fa.Payload.pendulum(f)).branch.real


@pytest.fixture(scope="module")
def bank():
    return ControllerBank(R1)


@pytest.mark.parametrize("f", GRID)
def test_decay_rates_are_the_linear_closed_loops(bank, f):
    nominal, _ = _decay("nominal", f)
    oracle, _ = _decay(LQGController(bank.design(f)), f)
    assert nominal == pytest.approx(_linear(nominal_design(R1), f), rel=0.15)
    assert oracle == pytest.approx(_linear(bank.design(f), f), rel=0.15)
    # The swap pays: the bank design at least doubles the decay rate everywhere in the band (2.4–5.6× on R1,
    # benchmarks/bank_damping.py; issue 12's 5× is not reached above 1.3 Hz on the uncertainty set).
    assert oracle > 2.0 * nominal


@pytest.mark.parametrize("f", [1.3, 1.7, 2.4])
def test_saturation_does_not_cost_the_bank_its_damping(bank, f):
    # A 1 N·s impulse saturates the motor; the bank's regulator is stable for any input gain in [0.1, 1]
    # (saturation_radius), so the swing still decays at the linear loop's rate.
    scenario = disturbance(second_impulse_n_s=1.0)
    oracle, peak = _decay(LQGController(bank.design(f), torque_limit=R1.hub.torque_limit_n_m), f, scenario)
    assert peak == pytest.approx(R1.hub.torque_limit_n_m)
    assert oracle == pytest.approx(_linear(bank.design(f), f), rel=0.1)
