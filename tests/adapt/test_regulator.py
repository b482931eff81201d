"""The self-tuning regulator: protocol, no adaptation without a free excited pendulum, detection, swaps."""

import dataclasses
import math

import numpy as np
import pytest

import flexarm as fa
from flexarm.adapt import (
    Detector,
    EstimateSettings,
    FrontEndSettings,
    GateSettings,
    HandOverSettings,
    Latch,
    Mode,
    ModelFree,
    RealTime,
    RegulatorSettings,
    Reidentify,
    SaturationFallback,
    SelfTuningRegulator,
    SupervisorSettings,
    payload_locus,
)
from flexarm.control import ControllerBank, check_controller, nominal_design, pendulum_design
from flexarm.control.robustness import check_plant
from flexarm.errors import DataError, ParameterError
from flexarm.plant import SensorSuite, TruthPlant, controller_outputs
from flexarm.sim import disturbance, drop_and_slew
from flexarm.sweep import wilson_interval

R1 = fa.Apparatus.reference()


@pytest.fixture(scope="module")
def parts():
    nominal = nominal_design(R1)
    return {"locus": payload_locus(R1, design=nominal), "bank": ControllerBank(R1), "nominal": nominal}


def regulator(parts, **settings):
    """The regulator in its real-time wrapper (as the registry's 'adaptive')."""
    return RealTime(SelfTuningRegulator(R1, settings=RegulatorSettings(**settings), **parts))


def test_regulator_passes_the_controller_conformance_check(parts):
    check_controller(regulator(parts))


def test_no_adaptation_with_the_pendulum_locked(parts):
    # The paper's central claim against other adaptive schemes: unmodelled disturbances, however large (up
    # to what the 10 N·m motor rejects), cause no adaptation when the payload is rigid. 30 runs (two
    # frequencies of the locked pendulum, three impulse sizes, five seeds). Required: the Wilson 95 % upper
    # bound of the false-swap rate below 12 % (0 of 30 gives 11.4 %, 1 of 30 gives 16.7 %).
    runs = swapped = 0
    for f in (1.3, 2.2):
        for impulse in (0.1, 0.5, 1.0):
            for seed in range(5):
                run = fa.run(disturbance(impulse_n_s=impulse), payload=fa.Payload.pendulum(f),
                                 payload_locked=True, controller=regulator(parts), seed=seed, duration_s=14.0)
                runs += 1
                swapped += bool(run.metrics.swaps)
                assert abs(run.metrics.payload_final_error_m) < 3e-3
    assert wilson_interval(swapped, runs)[1] < 0.12, f"{swapped} of {runs} locked runs swapped"


def test_no_adaptation_on_a_saturated_transient_with_model_errors(parts):
    # The controllers are designed for R1; the truth has pad mass -7.5 %, beam stiffness +8.5 %, hub inertia
    # -7.8 % (about case 51 of campaigns/default.toml), and a 0.56 N·s impulse saturates the motor. ESPRIT fits
    # the saturated transient as a growing mode (when ESPRIT alone decided, that was a swap with the pendulum
    # locked, and a gate withheld the saturated samples); the payload estimate, conditioned on the applied
    # torque, saturated or not, does not confirm it. 12 runs (two locked frequencies, six seeds), no gate for
    # saturation: required, the Wilson 95 % upper bound of the false-swap rate below 25 % (0 of 12: 24.3 %).
    truth = R1.replace(pad={"mass_kg": R1.pad.mass_kg * (1 - 0.075)},
                       beam={"youngs_modulus_pa": R1.beam.youngs_modulus_pa * (1 + 0.085)},
                       hub={"inertia_kg_m2": R1.hub.inertia_kg_m2 * (1 - 0.078)})
    scenario = disturbance(impulse_n_s=0.56, second_impulse_s=7.9, duration_s=14.0)
    runs = swapped = saturated = 0
    for f in (1.2, 2.0):
        for seed in range(6):
            run = fa.run(scenario, apparatus=truth, payload=fa.Payload.pendulum(f), payload_locked=True,
                             controller=regulator(parts), seed=seed)
            runs += 1
            saturated += run.metrics.saturated_fraction > 0
            swapped += bool(run.metrics.swaps)
    assert saturated == runs  # every transient did saturate the motor
    assert wilson_interval(swapped, runs)[1] < 0.25, f"{swapped} of {runs} locked runs swapped"


def test_disturbance_test_adapts_once_after_the_second_impulse(parts):
    # 20 runs (five frequencies, four seeds): a detection is exactly one swap, after the second impulse
    # (none after the first, locked, nor after the release, at rest), with the identified frequency within
    # 3 %. Required: the Wilson 95 % lower bound of the detection rate at least 0.75 (19 of 20 or more).
    hits = runs = 0
    for f in (1.2, 1.5, 1.8, 2.1, 2.5):
        for seed in range(4):
            run = fa.run("disturbance", payload=fa.Payload.pendulum(f), controller=regulator(parts), seed=seed)
            m = run.metrics.to_dict()
            runs += 1
            hits += (len(m["swaps"]) == 1 and m["swaps"][0]["time_s"] > 8.0 and abs(m["frequency_error_pct"]) < 3.0)
    assert wilson_interval(hits, runs)[0] >= 0.75
    # every decision carries its evidence
    run = fa.run("disturbance", payload=fa.Payload.pendulum(1.8), controller=regulator(parts), seed=0)
    kinds = [e.kind for e in run.events if e.source == "controller"]
    assert kinds.count("detect") == 1
    assert kinds.count("disturbance") == 2  # both impulses were seen, and gated out of the identification
    detect = next(e for e in run.events if e.kind == "detect")
    for key in ("pole_re", "pole_im", "damping", "snr", "window_start_s", "window_end_s", "sigma_hz", "record_s",
                "esprit_frequency_hz"):
        assert key in detect.details and hasattr(detect.event, key)
    assert 3 * detect.event.sigma_hz <= 0.03 * detect.event.identified_frequency_hz
    assert detect.event.record_s >= EstimateSettings().record_min_s


def test_drop_and_slew_detects_damps_and_tracks(parts):
    run = fa.run(drop_and_slew(), payload=fa.Payload.pendulum(1.8), controller=regulator(parts), seed=0)
    m = run.metrics.to_dict()
    assert len(m["swaps"]) == 1
    # The 45° swing lowers the observed frequency (physics.md §2 item 7: up to 4 %).
    assert abs(m["frequency_error_pct"]) < 5.0
    t = run.signals.t
    phi = run.signals["pendulum_angle_rad"]
    t_swap = m["swaps"][0]["time_s"]
    assert t_swap < 2.0 + 3.0  # detected during the slew (release and slew start at 2 s, 3 s long)
    late = t > t_swap + 3.0
    assert np.max(np.abs(phi[late])) < math.radians(3.0)  # from 45° to below 3° within 3 s of the swap
    assert abs(m["payload_final_error_m"]) < 1e-2


def test_the_candidate_controller_takes_over_during_the_slew(parts):
    # Drop and slew at 1.8-2.5 Hz: the swap comes 1.2-1.9 s after the release, during the slew, to the
    # candidate controller whose estimator has run since the first candidate (from the nominal estimate of
    # then). 16 runs (eight frequencies, two seeds): one swap, no fallback, the slew within 1 cm. Required:
    # the Wilson 95 % lower bound of that rate at least 0.7 (15 of 16 gives 0.72).
    ok = runs = 0
    for f in [1.8, 1.9, 2.0, 2.1, 2.2, 2.3, 2.4, 2.5]:
        for seed in range(2):
            run = fa.run(drop_and_slew(), payload=fa.Payload.pendulum(f), controller=regulator(parts), seed=seed)
            runs += 1
            ok += (len(run.metrics.swaps) == 1 and not any(e.kind == "fallback" for e in run.events)
                   and abs(run.metrics.slew_final_error_m) < 0.01)
    assert wilson_interval(ok, runs)[0] >= 0.7, f"{ok} of {runs}"


def test_dropped_frames_neither_crash_nor_cause_a_swap(parts):
    run = fa.run("disturbance", payload=fa.Payload.pendulum(2.0), payload_locked=True,
                     controller=regulator(parts), seed=1, duration_s=12.0,
                     vision_dropouts=((2.0, 0.05), (6.0, 0.3), (9.0, 0.02)))
    assert run.metrics.swaps == ()
    reg = regulator(parts)
    for k in range(400):
        y = np.array([1e-4, np.nan if k % 7 == 0 else 1e-4, np.nan if k % 7 == 0 else 0.0])
        assert math.isfinite(reg.step(y, 0.0))
    assert reg.events == [] or all(e.kind == "disturbance" for e in reg.events)


def test_lost_vision_frames_do_not_blind_the_detectors(parts):
    # 1 % of the vision frames lost at random (gaps of up to two frames bridged, FrontEndSettings.bridge_frames):
    # a lost frame left on an identification sample costs the long detector (25 block rows) 25 Hankel columns,
    # but the payload estimate skips a lost frame's vision entries and the fast detector's candidate suffices.
    # 8 runs (two frequencies, four seeds): a detection is exactly one swap, within 3 s of the second impulse,
    # with the identified frequency within 3 %. Required: the Wilson 95 % lower bound at least 0.6.
    lossy = R1.replace(sensors={"vision_dropout_probability": 0.01})
    hits = runs = lost = 0
    for f in (1.4, 2.0):
        for seed in range(4):
            run = fa.run("disturbance", apparatus=lossy, payload=fa.Payload.pendulum(f),
                             controller=regulator(parts), seed=seed)
            m = run.metrics.to_dict()
            runs += 1
            lost += int(np.count_nonzero(~run.signals["vision_valid"].astype(bool)))
            delay = m["detection_delay_s"]
            hits += (len(m["swaps"]) == 1 and delay is not None and 0 < delay < 3.0
                     and abs(m["frequency_error_pct"]) < 3.0)
    assert lost >= 10 * runs  # about 15 frames lost in each 25 s run
    assert wilson_interval(hits, runs)[0] >= 0.6, f"{hits} of {runs}"


def test_a_large_impulse_after_the_swap_saturates_the_motor_briefly(parts):
    # After a correct swap (1.8 Hz), a 1.5 N·s tip impulse at 16 s saturates the motor. The robust bank's
    # regulator is stable under any input gain in [0.1, 1] (saturation_radius), so it recovers: no fallback
    # (off by default), off the torque limit from 17 s, the swing below 90° and damped by the end.
    from flexarm.sim.engine import Impulse

    sc = disturbance(duration_s=26.0)
    sc = sc.replace(events=(*sc.events, Impulse(16.0, 1.5, 0.01)))
    reg = regulator(parts)
    run = fa.run(sc, payload=fa.Payload.pendulum(1.8), controller=reg, seed=0)
    t, torque = run.signals.t, run.signals["torque_applied_n_m"]
    at_limit = np.abs(torque) >= 10.0 * (1 - 1e-9)
    kinds = [e.kind for e in reg.events]
    assert reg.events[kinds.index("swap")].time_s < 16.0 and "fallback" not in kinds
    assert at_limit[(t > 16.0) & (t < 16.3)].any() and not at_limit[t > 17.0].any()
    assert np.max(np.abs(run.signals["pendulum_angle_rad"])) < np.pi / 2
    assert run.metrics.controlled is True


def test_the_fallback_hands_a_pumping_bank_controller_back_to_the_nominal(parts):
    # The previous ('rate-weighted') bank is unstable under saturation: after a 1.5 N·s impulse its 1.8 Hz
    # controller pumps the swing and chatters at the torque limit. With the fallback on, the nominal controller
    # takes the loop back within 0.2 s, each further fallback doubles the hold, and the motor is at its limit
    # far less often than without it.
    from flexarm.sim.engine import Impulse

    sc = disturbance(duration_s=20.0)
    sc = sc.replace(events=(*sc.events, Impulse(16.0, 1.5, 0.01)))
    pumping = {**parts, "bank": ControllerBank(R1, recipe="rate-weighted")}
    late = {}
    for window in (None, 0.2):
        fallback = None if window is None else SaturationFallback(window_s=window)
        reg = RealTime(SelfTuningRegulator(R1, settings=RegulatorSettings(supervisor=SupervisorSettings(
            fallback=fallback)), **pumping))
        run = fa.run(sc, payload=fa.Payload.pendulum(1.8), controller=reg, seed=0)
        t, torque = run.signals.t, run.signals["torque_applied_n_m"]
        late[window] = float(np.mean(np.abs(torque[t > 17.0]) >= 10.0 * (1 - 1e-9)))
        fallbacks = [e for e in reg.events if e.kind == "fallback"]
        if window is None:
            assert not fallbacks
        else:
            assert 16.0 < fallbacks[0].time_s < 16.3 and fallbacks[0].saturated_fraction >= 0.5
            assert [e.hold_s for e in fallbacks] == [2.0 * 2**i for i in range(len(fallbacks))]  # doubling
    assert late[None] > 0.5 and late[0.2] < late[None] / 3


def test_regulator_runs_in_a_users_own_loop(parts):
    # No flexarm.sim: a plant, sensors and the regulator stepped by hand.
    reg = regulator(parts)
    plant = TruthPlant(R1, fa.Payload.pendulum(1.8).locked(math.pi / 4))
    sensors = SensorSuite(R1.sensors, rng=2)
    r_c = plant.model.pad_radius_m
    for k in range(12 * 60):
        if k == 120:
            plant.release()
        y = controller_outputs(sensors.read(plant.outputs()), r_c)
        plant.advance(reg.step(y, 0.3 if k >= 120 else 0.0))
    assert reg.active_name.startswith("bank") and reg.mode is Mode.ADAPTED
    assert any(e.kind == "swap" for e in reg.events)
    assert reg.drain_events()  # returns the decisions once ...
    assert reg.drain_events() == []  # ... and then nothing new


def test_bad_settings_and_inputs(parts):
    with pytest.raises(ParameterError, match="policy must be a Latch or a Reidentify"):
        SupervisorSettings(policy="latch")
    with pytest.raises(ParameterError, match="bank must be a Bank"):
        SupervisorSettings(bank="grid")
    with pytest.raises(ParameterError, match="policy must be one of"):
        fa.adapt.policy_named("forget")
    with pytest.raises(ParameterError, match="confirmations must be a positive integer"):
        Detector(window_s=4.0, block_rows=8, min_snr=5.0, confirmations=0, confirm_tolerance=0.03)
    with pytest.raises(ParameterError, match="first_fit_s must be in"):
        Detector(window_s=4.0, block_rows=8, min_snr=5.0, confirmations=4, confirm_tolerance=0.03, first_fit_s=5.0)
    with pytest.raises(ParameterError, match="rel_3sigma must be in"):
        EstimateSettings(rel_3sigma=0.0)
    with pytest.raises(ParameterError, match=r"record_min_s = 4\.0 exceeds record_max_s = 3\.0"):
        EstimateSettings(record_min_s=4.0)
    with pytest.raises(ParameterError, match="max_chi2 must be a number > 1"):
        EstimateSettings(max_chi2=0.5)
    with pytest.raises(ParameterError, match="gate must be a GateSettings"):
        RegulatorSettings(gate=6.0)
    with pytest.raises(ParameterError, match="supervisor must be a SupervisorSettings"):
        RegulatorSettings(supervisor=Latch())
    with pytest.raises(ParameterError, match="warmup_s must be >= 0"):
        GateSettings(warmup_s=-1.0)
    with pytest.raises(ParameterError, match="detectors must be a non-empty tuple"):
        RegulatorSettings(detectors=())
    short = Detector(window_s=0.5, block_rows=8, min_snr=5.0, confirmations=6, confirm_tolerance=0.03)
    with pytest.raises(ParameterError, match="fewer than the"):
        SelfTuningRegulator(R1, settings=RegulatorSettings(detectors=(short,)), **parts)
    with pytest.raises(ParameterError, match="every must be a positive integer"):
        Detector(window_s=4.0, block_rows=8, min_snr=5.0, confirmations=4, confirm_tolerance=0.03, every=0)
    with pytest.raises(ParameterError, match="blend_samples must be a positive integer"):
        HandOverSettings(blend_samples=0)
    with pytest.raises(ParameterError, match="blas_threads must be a positive integer"):
        RealTime(regulator(parts).regulator, blas_threads=0)
    with pytest.raises(ParameterError, match="budget_units must be a positive integer"):
        RealTime(regulator(parts).regulator, budget_units=0)
    with pytest.raises(ParameterError, match="regulator must be a SelfTuningRegulator"):
        RealTime(regulator(parts))
    with pytest.raises(ParameterError, match="bridge_frames must be a non-negative integer"):
        FrontEndSettings(bridge_frames=-1)
    with pytest.raises(ParameterError, match=r"SaturationFallback\.window_s must be > 0"):
        SaturationFallback(window_s=0.0)
    with pytest.raises(ParameterError, match=r"SaturationFallback\.fraction must be in"):
        SaturationFallback(fraction=1.5)
    with pytest.raises(ParameterError, match=r"SaturationFallback\.hold_s must be >= 0"):
        SaturationFallback(hold_s=-1.0)
    with pytest.raises(ParameterError, match=r"ModelFree\.patience_s must be > 0"):
        ModelFree(patience_s=0.0)
    for bad in (0.0, float("nan")):
        with pytest.raises(ParameterError, match=r"Reidentify\.min_snr must be > 0"):
            Reidentify(min_snr=bad)
    with pytest.raises(DataError, match=r"y must have shape \(3,\)"):
        regulator(parts).step(np.zeros(2))


@pytest.mark.parametrize("revert_min_snr", [1e-6, 50.0])
def test_reidentify_keeps_a_correct_swap(parts, revert_min_snr):
    # After a correct swap (1.8 Hz, identified 2.0 % low) the bank loop regulates quietly, and its own
    # well-damped poles, driven by sensor noise, are fitted inside the critical region: with only the
    # detectors' thresholds (revert_min_snr below them) this run reverted 2.5 s after the swap, on a pole
    # confirmed at SNR 6.4. The default asks for the SNR of a pendulum escaping control.
    reg = regulator(parts, supervisor=SupervisorSettings(policy=Reidentify(min_snr=revert_min_snr)))
    fa.run("disturbance", payload=fa.Payload.pendulum(1.8), controller=reg, seed=0)
    kinds = [e.kind for e in reg.events]
    assert "swap" in kinds
    reverted = "revert" in kinds
    assert reverted == (revert_min_snr < 1.0)
    if not reverted:
        assert kinds.count("swap") == 1 and reg.active_name.startswith("bank")


@pytest.mark.parametrize("policy", [Latch(), Reidentify()])
def test_policy_after_a_wrong_swap(parts, policy):
    # A bank that only holds a 2.5 Hz design of the previous recipe, on a 1.5 Hz pendulum: the swap is wrong,
    # and that design leaves the pendulum mode unstable (σ +0.19/s at 1.17 Hz, inside the critical region).
    # 'latch' keeps the controller; 'reidentify' sees the critical pole again and reverts to the nominal.
    assert check_plant(pendulum_design(R1, 2.5, recipe="rate-weighted"), R1, fa.Payload.pendulum(1.5)).branch.real > 0
    wrong = {**parts, "bank": ControllerBank(R1, [2.5], recipe="rate-weighted")}
    reg = RealTime(SelfTuningRegulator(R1, settings=RegulatorSettings(supervisor=SupervisorSettings(policy=policy)),
                                       **wrong))
    run = fa.run(drop_and_slew(duration_s=25.0), payload=fa.Payload.pendulum(1.5), controller=reg, seed=0)
    kinds = [e.kind for e in reg.events]
    assert kinds.count("swap") >= 1
    if isinstance(policy, Latch):
        assert "revert" not in kinds
        assert reg.active_name == "bank 2.5 Hz"
    else:
        assert "revert" in kinds
        first_revert = kinds.index("revert")
        assert kinds.index("swap") < first_revert  # a revert follows a swap
    assert np.all(np.isfinite(run.signals["torque_applied_n_m"]))


def test_a_wrong_robust_design_still_holds_the_pendulum():
    # The robust 2.5 Hz design on a 1.5 Hz pendulum keeps the loop stable and the pendulum mode decaying
    # (σ −0.17/s), so a wrong swap costs damping, not stability.
    check = check_plant(pendulum_design(R1, 2.5), R1, fa.Payload.pendulum(1.5))
    assert check.spectral_radius < 1.0 and check.branch.real < -0.1


def _gate_trace(gate, nu):
    return np.array([gate(row, k * gate.dt)[0] for k, row in enumerate(nu)])


def test_innovation_gate_shuts_for_an_impulse_and_is_capped_for_a_persistent_mode():
    from flexarm.adapt import DisturbanceGate

    dt = 1 / 60
    rng = np.random.default_rng(11)
    n = 600
    t = np.arange(n) * dt
    quiet = rng.standard_normal((n, 3))
    kick = quiet.copy()
    kick[120:123] += 40.0  # an impulse: three samples at 40 sigma
    swing = quiet.copy()
    swing[120:] += (30.0 * np.sin(2 * np.pi * 1.5 * t[120:]))[:, None]  # an unmodelled mode, 30 sigma

    def fresh(max_s=None):
        return DisturbanceGate(R1, GateSettings(threshold=6.0, hold_s=0.15, time_constant_s=3.0, max_s=max_s,
                                                warmup_s=0.5))

    assert not _gate_trace(fresh(), quiet).any()  # white noise at 1 sigma never reaches 6 sigma
    shut = _gate_trace(fresh(), kick)
    assert shut[120:123].all() and not shut[:120].any()
    assert np.count_nonzero(shut) == 3 + round(0.15 / dt) - 1  # the burst, and the hold after its last sample
    unlimited = _gate_trace(fresh(), swing)
    assert unlimited[120:].mean() > 0.8  # without a cap the swinging mode keeps the identifier blind
    capped = _gate_trace(fresh(max_s=0.3), swing)
    k0 = int(np.argmax(capped))  # the first exceedance (the sine starts at zero)
    assert 120 <= k0 < 125
    assert capped[k0:k0 + round(0.3 / dt)].all()
    assert not capped[k0 + round(0.3 / dt) + 1:].any()  # then open while the mode keeps exceeding
    with pytest.raises(ParameterError, match="max_s"):
        fresh(max_s=0.0)
    # check(): the same decisions, with each disturbance's start logged once.
    gate, events = fresh(), []
    checked = np.array([gate.check(row, k * dt, events) for k, row in enumerate(kick)])
    np.testing.assert_array_equal(checked, shut)
    assert [e.kind for e in events] == ["disturbance"] and events[0].time_s == pytest.approx(120 * dt)


def _leaf_settings(obj, *, strict: bool) -> int:
    """Leaf settings of a settings object: the fields of nested settings objects, a sequence of detectors once;
    a strategy (policy, model-free route, fallback) as one leaf, or, ``strict``, by the fields of its classes."""
    strategies = {"policy": (Latch, Reidentify), "model_free": (ModelFree,), "fallback": (SaturationFallback,)}
    n = 0
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if f.name in strategies:
            n += sum(len(dataclasses.fields(cls)) for cls in strategies[f.name]) if strict else 1
        elif isinstance(v, tuple) and v and dataclasses.is_dataclass(v[0]):
            n += _leaf_settings(v[0], strict=strict)
        elif dataclasses.is_dataclass(v):
            n += _leaf_settings(v, strict=strict)
        else:
            n += 1
    return n


def test_the_regulator_has_at_most_30_leaf_settings():
    # Issue 20: 40 before it (policy and bank were strings, the real-time constraints and four dead patches
    # were settings); 29 after it, 33 when the strategy objects' own fields are counted too; issue 21 adds
    # EstimateSettings.estimator (the known arm or the likelihood bank): 30 and 34.
    assert _leaf_settings(RegulatorSettings(), strict=False) == 30
    assert _leaf_settings(RegulatorSettings(), strict=True) == 34
