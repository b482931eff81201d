"""The Gymnasium environments: Gymnasium's checker, seeding, the engine's log, and both adapters."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import flexarm as fa
import flexarm.envs as fe
from flexarm.adapt import SelfTuningRegulator
from flexarm.control import check_controller
from flexarm.controllers import make_controller
from flexarm.errors import ParameterError, SimulationError

R1 = fa.Apparatus.reference()
EXACT = {"floating_frequency_hz": 1.8, "pad_mass_error": 0.0, "beam_stiffness_error": 0.0, "hub_inertia_error": 0.0}
# The torque is in N·m within the motor's limit, as issue 15 asks; Gymnasium recommends [-1, 1] (RescaleAction).
ACTION_NOT_NORMALISED = "ignore:.*For Box action spaces, we recommend using a symmetric and normalized space"


class Linear:
    """A deterministic policy: PD on the hub angle towards the shaped reference (N·m)."""

    def __init__(self):
        self.previous = None

    def reset(self):
        self.previous = None

    def __call__(self, obs):
        err = obs[0] - obs[7]
        rate = 0.0 if self.previous is None else (err - self.previous) * 60.0
        self.previous = err
        return np.array([-40.0 * err - 8.0 * rate])


@pytest.mark.filterwarnings(ACTION_NOT_NORMALISED)
@pytest.mark.parametrize("env_id", sorted(fe.ENV_IDS))
def test_gymnasium_check_env_passes(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped)
    assert env.spec.id == env_id and env.unwrapped.scenario.name == fe.ENV_IDS[env_id]


def test_an_episode_is_its_samples_and_ends_by_truncation():
    # a 1 s drop-and-slew released at 0.5 s (an episode may not end before its events, as flexarm run's)
    env = gym.make("flexarm/DropAndSlew-v0", scenario=fa.sim.scenarios.drop_and_slew(release_s=0.5, duration_s=1.0))
    obs, info = env.reset(seed=0)
    assert obs.shape == (8,) and obs.dtype == np.float64 and obs in env.observation_space
    assert info["n_samples"] == 61  # round(1.0 s * 60 Hz) + 1: one step per sample of flexarm.sim.run's log
    flags = []
    for _ in range(61):
        obs, reward, terminated, truncated, info = env.step(np.array([0.0]))
        flags.append((terminated, truncated))
        assert obs in env.observation_space and isinstance(reward, float) and reward <= 0.0
    assert flags[:-1] == [(False, False)] * 60 and flags[-1] == (False, True)
    assert info["time_s"] == pytest.approx(1.0)
    with pytest.raises(SimulationError, match="call reset"):
        env.step(np.array([0.0]))


@pytest.mark.determinism
def test_seeded_episodes_repeat_bit_for_bit_and_seeds_differ():
    short = fa.sim.scenarios.disturbance(first_impulse_s=0.5, release_s=1.0, second_impulse_s=2.0, duration_s=3.0)
    env = gym.make("flexarm/Disturbance-v0", scenario=short)
    policy = Linear()

    def episode(seed):
        policy.reset()
        obs, info = env.reset(seed=seed)
        out, rewards, infos = [obs], [], [info]
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(policy(obs))
            out.append(obs)
            rewards.append(r)
            infos.append(info)
            done = term or trunc
        return np.array(out), np.array(rewards), infos

    a, b, c = episode(7), episode(7), episode(8)
    assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()
    assert a[2] == b[2]
    assert c[2][0]["floating_frequency_hz"] != a[2][0]["floating_frequency_hz"]
    assert not np.array_equal(a[0][:, 1], c[0][:, 1])  # other vision noise
    # reset() without a seed continues the generator: the same sequence of episodes after the same seed
    env.reset(seed=3)
    first = [env.reset()[1]["floating_frequency_hz"] for _ in range(3)]
    env.reset(seed=3)
    assert [env.reset()[1]["floating_frequency_hz"] for _ in range(3)] == first
    assert len(set(first)) == 3


def test_reset_draws_from_the_documented_ranges_and_options_fix_them():
    env = fe.FlexarmEnv("disturbance", model_error=0.05)
    draws = np.array([[env.reset(seed=s)[1][k] for k in ("floating_frequency_hz", *fe.MODEL_ERRORS)]
                      for s in range(40)])
    assert np.all((draws[:, 0] >= 1.2) & (draws[:, 0] <= 2.5)) and np.all(np.abs(draws[:, 1:]) <= 0.05)
    # 40 uniform draws: the chance that all of them miss the lower or the upper quarter of the range is 2 * 0.75^40
    assert draws[:, 0].min() < 1.2 + 0.325 and draws[:, 0].max() > 2.5 - 0.325
    _, other = env.reset(seed=1)
    _, info = env.reset(seed=1, options={"floating_frequency_hz": 2.2, "hub_inertia_error": -0.02})
    assert info["floating_frequency_hz"] == 2.2 and info["hub_inertia_error"] == -0.02
    assert info["pad_mass_error"] == other["pad_mass_error"]  # the other draws are as they were
    assert env.episode_apparatus.hub.inertia_kg_m2 == pytest.approx(R1.hub.inertia_kg_m2 * 0.98, rel=1e-15)
    assert info["pendulum_length_m"] == pytest.approx(env.episode_apparatus.pendulum_length_for(2.2), rel=1e-15)
    with pytest.raises(ParameterError, match="unknown reset option 'frequency'"):
        env.reset(options={"frequency": 2.0})
    with pytest.raises(ParameterError, match=r"options\['beam_stiffness_error'\] must be within"):
        env.reset(options={"beam_stiffness_error": 0.7})
    with pytest.raises(ParameterError, match="frequency_range_hz"):
        fe.FlexarmEnv(frequency_range_hz=(2.5, 1.2))
    with pytest.raises(ParameterError, match="model_error"):
        fe.FlexarmEnv(model_error=-0.1)
    env.reset(seed=0)
    with pytest.raises(ParameterError, match="action must be one hub torque"):
        env.step(np.zeros(2))
    with pytest.raises(ParameterError, match="finite torque"):
        env.step(np.array([math.nan]))


def test_observation_holds_lost_frames_and_the_reward_is_as_documented():
    lossy = R1.replace(sensors={"vision_dropout_probability": 0.2})
    env = fe.FlexarmEnv("drop-and-slew", apparatus=lossy, duration_s=4.0)
    obs, info = env.reset(seed=2)
    observations, rewards, phis = [obs], [], [info["pendulum_angle_rad"]]
    while True:
        obs, r, _, trunc, info = env.step(np.array([0.5 * math.sin(len(rewards) / 9.0)]))
        rewards.append(r)
        if trunc:
            break
        observations.append(obs)
        phis.append(info["pendulum_angle_rad"])
    o = np.array(observations)
    s = env.episode_log().signals
    y = np.column_stack([s["y_hub_angle_rad"], s["y_payload_position_m"], s["y_payload_yaw_rad"]])
    lost = o[:, 4] == 0.0
    assert 0.1 < lost.mean() < 0.3 and np.array_equal(lost, o[:, 5] == 0.0) and np.all(o[:, 3] == 1.0)
    np.testing.assert_array_equal(lost, s["vision_valid"] == 0.0)
    np.testing.assert_array_equal(o[~lost, :3], y[~lost])  # what arrived, as the engine measured it
    for k in np.nonzero(lost)[0]:
        if k > 0:
            np.testing.assert_array_equal(o[k, 1:3], o[k - 1, 1:3])  # held at the last value
    np.testing.assert_array_equal(o[:, 6], s["setpoint_rad"])
    np.testing.assert_array_equal(o[:, 7], s["reference_rad"])
    np.testing.assert_array_equal(phis, s["pendulum_angle_rad"])  # the true angle: in info, never in obs
    # r_k = -T_s [(e_k / 1 cm)^2 + 0.1 (u_k / 10 N·m)^2]
    expected = -(1 / 60) * ((s["payload_error_m"] / 0.01) ** 2 + 0.1 * (s["torque_applied_n_m"] / 10.0) ** 2)
    np.testing.assert_allclose(rewards, expected, rtol=1e-13, atol=0)


@pytest.mark.parametrize(("scenario", "kind", "seed"), [("disturbance", "nominal", 4), ("drop-and-slew", "adaptive", 5),
                                                        ("disturbance", "adaptive", 6)])
@pytest.mark.determinism
def test_controllers_in_the_environment_are_flexarm_sim_run_bit_for_bit(scenario, kind, seed):
    # The same seed, payload and (perturbed) apparatus, the controller designed for R1: flexarm.sim.run and an
    # episode of the controller as a policy give the same log to the last bit, and so the same metrics.
    env = gym.make(f"flexarm/{'Disturbance' if scenario == 'disturbance' else 'DropAndSlew'}-v0")
    policy = fe.ControllerPolicy(make_controller(kind, R1))
    ep = fe.run_episode(env, policy, seed=seed, options={"floating_frequency_hz": 1.9 if kind == "adaptive" else 1.4})
    info = ep.reset_info
    assert max(abs(info[k]) for k in fe.MODEL_ERRORS) > 0.01  # the truth differs from the design
    run = fa.run(scenario, apparatus=env.unwrapped.episode_apparatus,
                     payload=fa.Payload.pendulum(info["floating_frequency_hz"]), controller=make_controller(kind, R1),
                     seed=seed)
    assert ep.log.signals.data.tobytes() == run.signals.data.tobytes()
    assert ep.log.signals.controller_names == run.signals.controller_names
    np.testing.assert_array_equal(ep.actions, run.signals["torque_command_n_m"])
    run_level = {"seed", "payload", "payload_locked", "pendulum_length_m", "setup_time_s", "real_time_factor"}
    episode, ran = ep.metrics.to_dict(), run.metrics.to_dict()
    assert all(episode[k] is None for k in run_level)  # flexarm.sim.run's own fields, not an episode's
    differ = {k for k in episode if episode[k] != ran[k]} - run_level
    assert differ == {"wall_time_s"}  # the episode's is not timed
    # The reward uses the observation's reference, which is the LQG's own except at a swap: there the
    # regulator reports the reference of the next sample (LQGController.set_tracking_state takes the old
    # controller's clock after its step), and sim.run logs that.
    obs_ref = ep.observations[:, 7]
    swaps = [e.sample for e in run.events if e.kind == "swap"]
    assert (len(swaps) >= 1) == (kind == "adaptive")
    off = np.nonzero(obs_ref != run.signals["reference_rad"])[0]
    assert set(off) <= set(swaps)
    np.testing.assert_array_equal(run.signals["reference_rad"][off], obs_ref[off + 1])
    # r_k = -T_s [(e_k / 1 cm)^2 + 0.1 (u_k / 10 N·m)^2], e_k the true payload position minus R_c x the
    # observation's reference
    s = run.signals
    radius = fa.plant.TruthPlant(run.apparatus, run.payload).model.pad_radius_m
    e = s["payload_position_m"] - radius * obs_ref
    expected = -(1 / 60) * ((e / 0.01) ** 2 + 0.1 * (s["torque_applied_n_m"] / 10.0) ** 2)
    np.testing.assert_allclose(ep.rewards, expected, rtol=1e-12, atol=0)
    if not swaps:
        # the return is the time integral of the cost whose rms values the metrics report (to rounding):
        # -T_s * n * [rms(e)^2 / (1 cm)^2 + 0.1 rms(u)^2 / (10 N·m)^2]
        n, m = len(s), run.metrics.to_dict()
        expected = -(n / 60) * ((m["payload_rms_error_m"] / 0.01) ** 2 + 0.1 * (m["torque_rms_n_m"] / 10.0) ** 2)
        assert ep.total_reward == pytest.approx(expected, rel=1e-12)


def test_a_policy_runs_as_a_flexarm_controller():
    # Round trip: the nominal LQG as a policy, as a controller again, in flexarm.sim.run: the same torques.
    nominal = make_controller("nominal", R1)
    direct = fa.run("drop-and-slew", controller=make_controller("nominal", R1), seed=1, duration_s=6.0)
    wrapped = fe.PolicyController(fe.ControllerPolicy(nominal), dt=R1.timing.dt, name="nominal")
    again = fa.run("drop-and-slew", controller=wrapped, seed=1, duration_s=6.0)
    assert again.signals.data.tobytes() == direct.signals.data.tobytes()
    # And the engine logs the observation's shaped reference: the LQG's own
    np.testing.assert_array_equal(again.signals["reference_rad"], direct.signals["reference_rad"])
    check_controller(wrapped)
    linear = fe.PolicyController(Linear(), dt=R1.timing.dt)
    check_controller(linear)
    run = fa.run("disturbance", controller=linear, seed=0, duration_s=9.0)  # past the excitation at 8 s
    assert run.metrics.controller == "policy" and np.isfinite(run.metrics.torque_rms_n_m)
    with pytest.raises(ParameterError, match="policy must be callable"):
        fe.PolicyController(3.0, dt=R1.timing.dt)


def test_adaptive_as_a_policy_reports_its_decisions():
    policy = fe.ControllerPolicy(SelfTuningRegulator(R1))
    env = fe.FlexarmEnv("drop-and-slew")
    ep = fe.run_episode(env, policy, seed=0, options=EXACT)
    swaps = [e for e in policy.events if e.kind == "swap"]
    assert len(swaps) >= 1 and ep.metrics.n_swaps == len(swaps)
    assert ep.metrics.identified_frequency_hz == swaps[-1].event.identified_frequency_hz
    assert policy.active_names[0] == "nominal" and policy.active_names[-1] != "nominal"
    # Without the annotation (a plain callable), the log knows only 'policy'
    plain = fe.run_episode(env, lambda obs: policy(obs), seed=0, options=EXACT)
    assert plain.metrics.n_swaps == 0 and plain.metrics.controllers_used == ("policy",)
