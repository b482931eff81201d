"""Bad arguments and actions of the Gymnasium environments: one TypeError or ValueError naming the argument."""

import numpy as np
import pytest

import flexarm.envs as fe
from flexarm.errors import ParameterError


@pytest.mark.parametrize(("n_modes", "error", "match"), [
    (2.5, TypeError, r"n_modes must be an integer .* got 2\.5 \(float\)"),  # was truncated to 2 silently
    (True, TypeError, r"n_modes must be an integer"),
    ("4", TypeError, r"n_modes must be an integer"),
    (0, ValueError, r"n_modes must be within \[1, 10\] .* got 0"),
    (11, ValueError, r"n_modes must be within \[1, 10\] .* got 11"),
])
def test_n_modes_must_be_a_whole_number_of_modes(n_modes, error, match):
    with pytest.raises(error, match=match):
        fe.FlexarmEnv("disturbance", n_modes=n_modes)


def test_integer_n_modes_of_any_integer_type_are_taken():
    assert fe.FlexarmEnv("disturbance", n_modes=np.int64(3)).n_modes == 3


@pytest.mark.parametrize(("scenario", "duration", "match"), [
    ("disturbance", 3.0, r"duration_s = 3 s ends before the disturbance scenario's .* \(the excitation\) at 8 s"),
    ("drop-and-slew", 0.5, r"duration_s = 0\.5 s ends before the drop-and-slew scenario's"),
    ("disturbance", 7200.0, r"duration_s = 7200 s is longer than .* MAX_DURATION_S"),
])
def test_a_duration_flexarm_run_refuses_is_refused(scenario, duration, match):
    # flexarm.sim.run refuses the same durations with the same message (Scenario.check_duration).
    with pytest.raises(ParameterError, match=match):
        fe.FlexarmEnv(scenario, duration_s=duration)
    with pytest.raises(TypeError, match=r"duration_s must be a number of seconds or None, got '9'"):
        fe.FlexarmEnv(scenario, duration_s="9")


@pytest.mark.parametrize("action", [None, np.array([1.0 + 2.0j]), 1.0 + 0.5j, np.array([True]), "1.0",
                                    np.array([None])])
def test_an_action_that_is_not_a_real_torque_is_a_type_error(action):
    env = fe.FlexarmEnv("disturbance", duration_s=9.0)
    env.reset(seed=0)
    # a complex action lost its imaginary part; None was reported as a NaN torque
    with pytest.raises(TypeError, match=r"action must be a real hub torque \(N·m\), an array of shape \(1,\)"):
        env.step(action)
    # the episode is untouched: a good action still steps from t = 0
    *_, info = env.step(np.array([0.0]))
    assert info["time_s"] == pytest.approx(env.dt)


def test_real_actions_of_any_real_dtype_are_taken():
    env = fe.FlexarmEnv("disturbance", duration_s=9.0)
    env.reset(seed=0)
    for action in (np.array([0.5], dtype=np.float32), np.array([1]), 0.25, [0.0]):
        env.step(action)


def test_a_policy_returning_a_complex_torque_is_a_type_error():
    ctrl = fe.PolicyController(lambda obs: np.array([1j]), dt=1 / 60)
    with pytest.raises(TypeError, match=r"the policy must return a real torque"):
        ctrl.step(np.zeros(3), 0.0)
