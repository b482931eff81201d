"""The baselines: conformance, the RLS identifier on a known system, and the event conventions in closed loop."""

import math

import numpy as np
import pytest

import flexarm as fa
from flexarm.adapt.baselines import ArxTracker
from flexarm.adapt.events import ControllerEvent
from flexarm.control import check_controller, nominal_design
from flexarm.sweep import make_trial_controller


@pytest.fixture(scope="module")
def r1():
    return fa.Apparatus.reference()


@pytest.mark.parametrize("kind", ["rls-str", "multiple-model"])
def test_conformance(r1, kind):
    check_controller(make_trial_controller(kind, r1, floating_frequency_hz=1.8, pendulum_free=True))


def test_arx_tracker_finds_the_pole_of_a_known_resonance():
    # y_k = 2 ρ cos(ω dt) y_{k−1} − ρ² y_{k−2} + e_k: poles z = ρ exp(±i ω dt), here 1.8 Hz, ζ ≈ 0.02 at 20 Hz
    dt, f, zeta = 0.05, 1.8, 0.02
    w = 2 * math.pi * f
    s_true = complex(-zeta * w, w * math.sqrt(1 - zeta**2))
    z = np.exp(s_true * dt)
    a1, a2 = -2 * z.real, abs(z) ** 2
    rng = np.random.default_rng(0)
    y = np.zeros(600)
    for k in range(2, y.size):
        y[k] = -a1 * y[k - 1] - a2 * y[k - 2] + rng.normal()
    tracker = ArxTracker(dt=dt, na=2, nb=0, channel=0, forgetting=0.99, every=1)
    fits = [fit for v in y if (fit := tracker.update(np.array([v, 0.0, 0.0]))) is not None]
    last = fits[-1]
    i = int(np.argmax(last.snr))
    assert abs(last.s[i].imag - s_true.imag) / s_true.imag < 0.02
    assert last.snr[i] > 20 and last.confident[i]
    # a gap (NaN) stops the updates until the regressor is refilled
    assert tracker.update(np.array([np.nan, 0.0, 0.0])) is None
    assert tracker.update(np.array([0.1, 0.0, 0.0])) is None


@pytest.mark.parametrize(("kind", "f"), [("rls-str", 2.3), ("multiple-model", 2.2)])
def test_detects_and_swaps_with_the_regulator_events(r1, kind, f):
    # (Under the robust nominal the multiple-model baseline detects the 45° drop at 1.5 and 2.2 Hz in 4 of 4
    # seeds, at 1.8 Hz in 1 of 4: its filters see the more damped payload mode less well; the campaign has
    # its rates.)
    ctrl = make_trial_controller(kind, r1, floating_frequency_hz=f, pendulum_free=True)
    run = fa.run("drop-and-slew", apparatus=r1, payload=fa.Payload.pendulum(f), controller=ctrl, seed=1)
    kinds = [e.kind for e in run.events if e.source == "controller" and e.kind in ("detect", "swap")]
    assert kinds[:2] == ["detect", "swap"]
    # the baseline's own log holds typed events, and the run's log their dicts
    assert ctrl.events and all(isinstance(e, ControllerEvent) for e in ctrl.events)
    logged = [e for e in run.events if e.source == "controller"]
    assert [e.event for e in logged] == ctrl.events
    assert [{k: v for k, v in e.to_dict().items() if k not in ("source", "sample")} for e in logged] == [
        e.to_dict() for e in ctrl.events]
    swap = next(e for e in run.events if e.kind == "swap")
    assert swap.time_s >= 2.0  # not before the release
    assert abs(swap.event.identified_frequency_hz - f) / f < 0.1
    assert run.metrics.detection_delay_s is not None
    assert any(name.startswith("bank") for name in run.metrics.controllers_used)
    # the multiple-model scheme may go back to the rigid model once the swing is damped: then it says so
    if not run.metrics.final_controller.startswith("bank"):
        assert any(e.kind == "revert" for e in run.events)


@pytest.mark.parametrize("kind", ["rls-str", "multiple-model"])
def test_no_swap_with_the_pendulum_locked(r1, kind):
    ctrl = make_trial_controller(kind, r1, floating_frequency_hz=1.8, pendulum_free=False)
    run = fa.run("disturbance", apparatus=r1, payload=fa.Payload.pendulum(1.8), controller=ctrl, seed=0,
                     payload_locked=True, duration_s=12.0)
    assert run.metrics.n_swaps == 0


def test_rls_baseline_gates_a_saturating_loop_like_the_regulator(r1):
    # Case 57 of campaigns/default.toml (pendulum locked; pad mass -8.5 %, beam stiffness +9.0 %, hub
    # inertia -5.8 %, 0.43 N·s impulses) under the physics.md nominal, which that stiffness error leaves
    # chattering at its torque limit (38 % of the samples): the RLS baseline with the regulator's innovation
    # gate but not its saturation gate swapped at 20.3 s. (The robust nominal holds this plant.)
    # (The case's parameters to full precision: rounded ones give another noise path, without the swap.)
    from flexarm.adapt.baselines import RLSSelfTuningRegulator, RLSSettings
    from flexarm.sim import disturbance

    truth = r1.replace(pad={"mass_kg": r1.pad.mass_kg * (1 - 0.08485141299631103)},
                       beam={"youngs_modulus_pa": r1.beam.youngs_modulus_pa * (1 + 0.09027370791956776)},
                       hub={"inertia_kg_m2": r1.hub.inertia_kg_m2 * (1 - 0.05766954268386251)},
                       sensors={"vision_position_noise_m": 0.0005634908850859475})
    scenario = disturbance(impulse_n_s=0.43121007945571715, second_impulse_s=7.686017340197794, duration_s=22.0)
    printed = nominal_design(r1, recipe="physics-md")
    swaps = {}
    for saturation in (True, False):
        rls = RLSSelfTuningRegulator(r1, settings=RLSSettings(saturation_gate=saturation), nominal=printed)
        run = fa.run(scenario, apparatus=truth, payload=fa.Payload.pendulum(1.2), payload_locked=True,
                         controller=rls, seed=np.random.SeedSequence(6, spawn_key=(57, 1)))
        assert run.metrics.saturated_fraction > 0.1
        swaps[saturation] = len(run.metrics.swaps)
    assert swaps == {True: 0, False: 1}
