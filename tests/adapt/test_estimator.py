"""The maximum-likelihood payload estimator: exact model, exact recovery, statistics over seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

import flexarm as fa
from flexarm.adapt import PayloadEstimator
from flexarm.errors import DataError, ParameterError
from flexarm.plant.arm_model import ArmModel
from flexarm.sweep.report import wilson_interval

ARM = fa.Apparatus.reference()


def _record(run, t0: float, duration_s: float):
    """(y, u) the controller saw and the motor applied, from the first sample after t0 for duration_s."""
    s = run.signals
    k0 = int(np.searchsorted(s.t, t0 + 1e-9))
    k1 = k0 + round(duration_s / s.dt)
    y = np.column_stack([s["y_hub_angle_rad"], s["y_payload_position_m"], s["y_payload_yaw_rad"]])[k0:k1]
    return y, np.array(s["torque_applied_n_m"][k0:k1])


@pytest.fixture(scope="module")
def estimator():
    return PayloadEstimator(ARM, fa.control.nominal_design(ARM))


@pytest.mark.parametrize("f", [1.2, 1.8, 2.5])
def test_model_is_the_linearisation(f):
    # The fixed-basis builder must equal flexarm.plant.linearize (same basis, same equations).
    lin = fa.plant.linearize(ARM, fa.Payload.pendulum(f), n_modes=4)
    a, b, _ = ArmModel(ARM).continuous(f)
    np.testing.assert_allclose(a, lin.A, rtol=0, atol=1e-12 * np.abs(lin.A).max())
    np.testing.assert_allclose(b[:, :2], lin.B, rtol=0, atol=1e-12 * np.abs(lin.B).max())


def _linear_data(f, extras, rng, n=120):
    """Noise-free data of the discrete model (1) from a random initial state under a random torque."""
    a, b, c, _, _ = ArmModel(ARM).discrete(f, extras)
    x = np.zeros(a.shape[0])
    nq = ArmModel(ARM).n_q
    x[nq - 1] = 0.05  # pendulum swing 0.05 rad
    x[2 * nq - 1] = 0.2
    x[nq] = 0.01  # hub rate
    u = rng.normal(0.0, 1.0, n)
    y = np.empty((n, 3))
    for k in range(n):
        y[k] = c @ x
        x = a @ x + b * u[k]
    return y, u


def test_noise_free_linear_record_recovers_f():
    rng = np.random.default_rng(3)
    y, u = _linear_data(1.7, (0.0, 0.0, 0.0), rng)
    est = PayloadEstimator(ARM, nonlinear=False).estimate(y, u)
    assert est.converged and not est.at_band_edge
    assert abs(est.frequency_hz / 1.7 - 1) < 1e-4


def test_noise_free_linear_record_recovers_f_with_arm_errors():
    # EI +3 %, pad mass −4 %, hub inertia +5 %: estimated with f.
    rng = np.random.default_rng(4)
    y, u = _linear_data(2.1, (0.03, -0.04, 0.05), rng)
    est = PayloadEstimator(ARM, extras=("ei", "pad_mass", "hub_inertia"), nonlinear=False).estimate(y, u)
    assert abs(est.frequency_hz / 2.1 - 1) < 1e-4
    np.testing.assert_allclose(est.values[1:], (0.03, -0.04, 0.05), atol=1e-4)


def test_simulated_disturbance_tests(estimator):
    # 1.5 s of the record after R1's second impulse (0.5 N·s, nominal LQG, sensor noise, saturated start).
    errors, sigmas, ok = [], [], 0
    freqs, seeds = (1.2, 1.8, 2.5), range(8)
    for f in freqs:
        for seed in seeds:
            run = fa.run("disturbance", controller="nominal", payload=fa.Payload.pendulum(f), seed=seed,
                             duration_s=9.6)
            y, u = _record(run, 8.01, 1.5)
            est = estimator.estimate(y, u)
            errors.append(est.frequency_hz - f)
            sigmas.append(est.sigma_hz)
            ok += abs(est.frequency_hz / f - 1) <= 0.03 and est.converged and not est.at_band_edge
    n = len(errors)
    lo, _ = wilson_interval(ok, n)
    assert lo >= 0.85, f"{ok}/{n} within 3 %"  # 24/24 gives a Wilson 95 % lower bound of 0.862
    # The observed spread matches the Cramér–Rao σ: RMS of the normalised errors within a factor 2 of 1.
    z = np.asarray(errors) / np.asarray(sigmas)
    rms = float(np.sqrt(np.mean(z**2)))
    assert 0.5 <= rms <= 2.0, f"RMS normalised error {rms:.2f}"


def test_locked_pendulum_gives_no_confident_estimate(estimator):
    for seed in range(5):
        run = fa.run("disturbance", controller="nominal", payload=fa.Payload.pendulum(1.8), seed=seed,
                         duration_s=9.6, payload_locked=True)
        y, u = _record(run, 8.01, 1.5)
        est = estimator.estimate(y, u)
        assert not est.ready(0.03), est


def test_job_in_steps_equals_the_whole_estimate(estimator):
    run = fa.run("disturbance", controller="nominal", payload=fa.Payload.pendulum(1.5), seed=11,
                     duration_s=9.2)
    y, u = _record(run, 8.01, 1.0)
    whole = estimator.estimate(y, u)
    job = estimator.start(y, u)
    steps = 0
    while (res := job.advance(1)) is None:  # one model evaluation per call
        steps += 1
        assert not job.done and job.evaluations == steps
    assert job.done and res.evaluations == job.evaluations == steps  # the last call ends the search, no evaluation
    assert res == whole
    # The estimate is the profile likelihood's maximum.
    ll = estimator.log_likelihood(y, u, res.frequency_hz)
    assert ll == pytest.approx(res.log_likelihood, abs=1e-3)  # same fixed point of the nonlinear terms
    for df in (-0.01, 0.01):
        assert estimator.log_likelihood(y, u, res.frequency_hz * (1 + df)) < ll


def test_warm_start_from_a_nearby_frequency(estimator):
    run = fa.run("disturbance", controller="nominal", payload=fa.Payload.pendulum(2.0), seed=5,
                     duration_s=9.6)
    y, u = _record(run, 8.01, 1.5)
    cold = estimator.estimate(y, u)
    warm = estimator.estimate(y, u, start_hz=cold.frequency_hz * 1.01)
    assert warm.frequency_hz == pytest.approx(cold.frequency_hz, rel=1e-5)
    assert warm.evaluations < cold.evaluations


def test_dropped_frames_are_skipped(estimator):
    run = fa.run("disturbance", controller="nominal", payload=fa.Payload.pendulum(1.8), seed=2,
                     duration_s=9.6)
    y, u = _record(run, 8.01, 1.5)
    full = estimator.estimate(y, u)
    y2 = y.copy()
    y2[10:25, 1:] = math.nan
    part = estimator.estimate(y2, u)
    assert part.n_residuals == full.n_residuals - 30
    assert abs(part.frequency_hz - full.frequency_hz) < 3 * part.sigma_hz
    assert part.sigma_hz >= full.sigma_hz * (1 - 1e-6)


def test_bad_input_names_the_argument(estimator):
    y = np.zeros((60, 3))
    u = np.zeros(60)
    with pytest.raises(DataError, match="y must have shape"):
        estimator.estimate(np.zeros((60, 2)), u)
    with pytest.raises(DataError, match=r"u must have shape \(60,\)"):
        estimator.estimate(y, np.zeros(59))
    bad = y.copy()
    bad[3, 0] = math.nan
    with pytest.raises(DataError, match="hub angle"):
        estimator.estimate(bad, u)
    with pytest.raises(DataError, match="too short"):
        estimator.estimate(y[:4], u[:4])
    with pytest.raises(ParameterError, match="band_hz"):
        PayloadEstimator(ARM, band_hz=(2.0, 1.0))
    with pytest.raises(ParameterError, match="extras"):
        PayloadEstimator(ARM, extras=("beam",))
    with pytest.raises(ParameterError, match="start_hz"):
        estimator.start(y, u, start_hz=-1.0)
    other = ARM.replace(timing={"control_rate_hz": 100.0})
    with pytest.raises(ParameterError, match=r"design\.model\.dt"):
        PayloadEstimator(ARM, fa.control.nominal_design(other))


def test_drop_and_slew_release_at_45_degrees(estimator):
    # The pendulum dropped from 45° as a 0.4 rad slew starts: large swing (sin φ, cos φ coupling) and slew torque.
    ok, n = 0, 0
    for f in (1.2, 1.8, 2.5):
        for seed in range(4):
            run = fa.run("drop-and-slew", controller="nominal", payload=fa.Payload.pendulum(f), seed=seed,
                             duration_s=3.6)
            y, u = _record(run, 2.0, 1.5)
            est = estimator.estimate(y, u)
            n += 1
            ok += abs(est.frequency_hz / f - 1) <= 0.03 and est.converged and not est.at_band_edge
    lo, _ = wilson_interval(ok, n)
    assert lo >= 0.75, f"{ok}/{n} within 3 %"  # 12/12 gives a Wilson 95 % lower bound of 0.757
