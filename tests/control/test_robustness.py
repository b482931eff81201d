"""Robustness over an uncertainty set: checked against analytic poles, an independent closed loop, known
failures, and Monte Carlo; then the acceptance of the designs on the default set."""

import dataclasses
import math

import numpy as np
import pytest

import flexarm as fa
from flexarm.adapt import payload_locus
from flexarm.control import closed_loop, nominal_design, pendulum_design
from flexarm.control.robustness import (
    UncertaintySet,
    check_plant,
    controller_statespace,
    discrete_truth,
    disk_margins_at_input,
    noise_torque_rms,
    robustness,
    saturation_radius,
)
from flexarm.errors import ParameterError

R1 = fa.Apparatus.reference()
PHYSICS_MD = nominal_design(R1, recipe="physics-md")


def _single(**errors):
    """A one-plant set: the given relative errors, R1's friction (0) and latency (1)."""
    ranges = {k: (v, v) for k, v in errors.items()}
    return UncertaintySet(**{**{"beam_stiffness": (0.0, 0.0), "pad_mass": (0.0, 0.0), "hub_inertia": (0.0, 0.0),
                                "bob_mass": (0.0, 0.0)}, **ranges},
                          hub_friction_n_m_s=(0.0, 0.0), vision_latency_frames=(1, 1), n_random=0)


def test_the_set_has_its_corners_and_seeded_draws():
    unc = UncertaintySet()
    pts = unc.points(R1)
    assert len(pts) == 2**6 + 32  # six ranges, two ends each, and 32 draws
    assert {p["vision_latency_frames"] for p in pts} == {1, 2}
    assert max(p["hub_friction_n_m_s"] for p in pts) == pytest.approx(0.05)  # R1 has none: 0–0.05 N·m·s
    assert pts == UncertaintySet().points(R1)  # seeded
    assert pts[64:] != UncertaintySet(seed=1).points(R1)[64:]
    assert len(UncertaintySet.nominal(R1).points(R1)) == 1


def test_zero_gain_loop_shows_the_open_loop_arm():
    # With K = 0 and L = 0 the loop is the open-loop truth beside the controller's own model. The arm's
    # damping is stiffness-proportional (C = beta K, hub friction 0), so each hub-free mode has
    # s = -beta omega^2 / 2 ± j omega sqrt(1 - (beta omega / 2)^2) at the exact pinned-hub frequencies of
    # physics.md §3.5 (17.399, 40.674 Hz), and the rigid body is a double integrator: |z| = 1.
    n = PHYSICS_MD.model.n_states
    idle = dataclasses.replace(PHYSICS_MD, K=np.zeros((1, n)), L=np.zeros((n, 3)), label="no control")
    report = robustness(idle, R1, fa.Payload.rigid(), uncertainty=UncertaintySet.nominal(R1), margins=False)
    assert not report.passed
    assert report.worst_spectral_radius == pytest.approx(1.0, abs=1e-9)
    assert "unstable" in report.failures[0]
    _, s = check_plant(idle, R1, fa.Payload.rigid(), poles=True)
    beta = R1.beam.damping_beta_s
    for f_hz in (17.399, 40.674):
        sigma = -beta * (2 * np.pi * f_hz) ** 2 / 2
        assert np.min(np.abs(s.real - sigma)) < 1e-3 * abs(sigma)
    # 17.4 Hz is below Nyquist (30 Hz) and keeps its frequency; 40.67 Hz aliases to 60 − 40.67 = 19.33 Hz.
    w = np.sqrt(1 - (beta * 2 * np.pi * 17.399 / 2) ** 2) * 17.399
    assert np.min(np.abs(np.abs(s.imag) / (2 * np.pi) - w)) < 2e-3 * w


@pytest.mark.parametrize(("ei", "expected_sigma"), [(-0.10, +0.53), (-0.08, -0.16), (+0.10, -0.04)])
def test_the_printed_nominal_fails_at_the_stiffness_errors_found_before(ei, expected_sigma):
    # Issue 12, measured with closed_loop before this check existed: the first beam mode's sigma under the
    # physics.md nominal is +0.53/s at EI −10 %, −0.16/s at −8 % and −0.04/s at +10 % (R1: −2.5/s).
    report = robustness(PHYSICS_MD, R1, fa.Payload.rigid(), uncertainty=_single(beam_stiffness=ei), margins=False)
    assert report.least_sigma == pytest.approx(expected_sigma, abs=0.02)
    assert not report.passed
    # The same plant through the independent closed-loop builder of flexarm.control.analysis:
    truth = R1.replace(beam={"youngs_modulus_pa": R1.beam.youngs_modulus_pa * (1 + ei)})
    cl = closed_loop(PHYSICS_MD, truth, fa.Payload.rigid(), n_modes=6)
    assert report.worst_spectral_radius == pytest.approx(np.max(np.abs(cl.z)), rel=1e-9)
    assert report.least_sigma == pytest.approx(np.max(cl.s.real), rel=1e-6)


def test_a_longer_truth_latency_is_a_different_loop():
    # The truth's latency sets its own delay chain: with 2 frames the loop has 2 more states than the design's
    # 1, and at the design's own latency it is the closed_loop of the design point.
    a1, *_ = discrete_truth(R1, fa.Payload.rigid(), R1.timing.dt)
    a2, *_ = discrete_truth(R1.replace(sensors={"vision_latency_frames": 2}), fa.Payload.rigid(), R1.timing.dt)
    assert a2.shape[0] == a1.shape[0] + 2
    c = check_plant(PHYSICS_MD, R1, fa.Payload.pendulum(1.8))
    cl = closed_loop(PHYSICS_MD, R1, fa.Payload.pendulum(1.8), n_modes=6)
    assert c.spectral_radius == pytest.approx(np.max(np.abs(cl.z)), rel=1e-9)
    # The payload branch is physics.md §5.2's pole at 1.8 Hz, −0.2703 + 10.4916j, computed there with the pivot
    # damper sized for a fixed pivot, 2 J_o / tau, which on the recoiling arm decays at 1/27.94 s. Sized for the
    # assembled decay (plant.pivot_damper, 1/30 s) the pendulum has 1/27.94 − 1/30 = 0.0025/s less damping of its
    # own, and the branch, a pendulum-dominated mode, moves right by about as much.
    recoil_shift = 1 / 27.94 - 1 / 30.0
    assert c.branch == pytest.approx(-0.2703 + recoil_shift + 10.4916j, abs=2e-3)


def _direct_loop_gain(design, omega):
    """L(e^{jwT}) = −C_c (zI − A_c)⁻¹ B_c C_p (zI − A_p)⁻¹ B_p, by direct solves (no python-control)."""
    a_p, b_p, c_p, _ = discrete_truth(R1, fa.Payload.rigid(), design.model.dt)
    a_c, b_c, c_c = controller_statespace(design)
    out = []
    for w in omega:
        z = np.exp(1j * w * design.model.dt)
        p = c_p @ np.linalg.solve(z * np.eye(a_p.shape[0]) - a_p, b_p)
        k = c_c @ np.linalg.solve(z * np.eye(a_c.shape[0]) - a_c, b_c)
        out.append(-(k @ p)[0])
    return np.array(out)


@pytest.mark.parametrize("design", [PHYSICS_MD, nominal_design(R1)], ids=["physics-md", "robust"])
def test_disk_margin_is_the_balanced_sensitivity_peak(design):
    # skew 0: alpha = 1 / max_w |S − 1/2| with S = 1 / (1 + L); the gain margin is (1 + alpha/2)/(1 − alpha/2).
    dm, dgm, _ = disk_margins_at_input(design, R1, fa.Payload.rigid())
    omega = np.linspace(1e-3, np.pi / design.model.dt, 2000) * (1 - 1e-9)
    s = 1 / (1 + _direct_loop_gain(design, omega))
    alpha = 1 / np.max(np.abs(s - 0.5))
    assert dm == pytest.approx(alpha, rel=1e-6)
    assert dgm == pytest.approx(20 * np.log10((1 + alpha / 2) / (1 - alpha / 2)), rel=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noise_torque_rms_matches_a_monte_carlo_run(seed):
    # The stationary covariance against a seeded simulation of the same linear loop: 40,000 samples of a
    # loop whose slowest noise-driven pole decays in a few hundred samples give the rms to a few per cent.
    design = nominal_design(R1)
    rms = noise_torque_rms(design, R1, fa.Payload.rigid())
    a_p, b_p, c_p, _ = discrete_truth(R1, fa.Payload.rigid(), design.model.dt)
    a_c, b_c, c_c = controller_statespace(design)
    sen = R1.sensors
    sig = np.array([2 * np.pi / sen.encoder_counts_per_rev / math.sqrt(12), sen.vision_position_noise_m,
                    sen.vision_yaw_noise_rad])
    rng = np.random.default_rng(seed)
    n = 40_000
    v = rng.normal(size=(n, 3)) * sig
    x, xc = np.zeros(a_p.shape[0]), np.zeros(a_c.shape[0])
    u = np.empty(n)
    for k in range(n):
        u[k] = (c_c @ xc)[0]
        y = c_p @ x + v[k]
        x, xc = a_p @ x + b_p * u[k], a_c @ xc + b_c @ y
    assert np.sqrt(np.mean(u[2000:] ** 2)) == pytest.approx(rms, rel=0.08)


def test_bad_arguments_are_named():
    with pytest.raises(ParameterError, match="beam_stiffness"):
        UncertaintySet(beam_stiffness=(0.2, -0.2))
    with pytest.raises(ParameterError, match="vision_latency_frames"):
        UncertaintySet(vision_latency_frames=(2, 1))
    with pytest.raises(ParameterError, match="n_random"):
        UncertaintySet(n_random=-1)
    with pytest.raises(ParameterError, match="sample period"):
        robustness(PHYSICS_MD, R1.replace(timing={"control_rate_hz": 100.0}), fa.Payload.rigid())
    with pytest.raises(ParameterError, match="payload"):
        robustness(PHYSICS_MD, R1, "rigid")


@pytest.fixture(scope="module")
def region():
    return payload_locus(R1).region


def test_the_robust_nominal_passes_on_the_default_set(region):
    payloads = (fa.Payload.rigid(), *(fa.Payload.pendulum(f) for f in (1.2, 1.5, 1.85, 2.2, 2.5)))
    report = robustness(nominal_design(R1), R1, payloads, region=region)
    assert report.passed, report.failures
    assert report.worst_spectral_radius < 1.0
    assert report.least_sigma <= -1.0
    # And the check can fail: the printed recipe on the same set.
    assert not robustness(PHYSICS_MD, R1, payloads, region=region, margins=False).passed


def test_saturation_radius_of_a_scalar_loop():
    # x+ = a x + b κ u, u = −k x: the loop's pole is a − κ b k, so over κ in [0.1, 1] the largest |pole| is
    # max(|a − 0.1 b k|, |a − b k|) = |1.2 − 0.09| = 1.11 for a = 1.2, b = 1, k = 0.9 (unstable below κ = 2/9).
    one = np.ones(1)
    model = fa.control.DesignModel(A=np.array([[1.2]]), B=np.array([[1.0]]), G=np.array([[1.0, 0.0]]),
                                   C=np.array([[1.0], [1.0], [1.0]]), C_pad=one, C_phi=np.zeros(1),
                                   physical=np.zeros((6, 1)), dt=1.0, n_modal=1, rigid_gain=1.0,
                                   modal_frequencies_hz=np.zeros(1), payload=fa.Payload.rigid(), state_names=("x",),
                                   noise_names=("torque", "force"))
    design = fa.control.design_lqg(model)
    design = dataclasses.replace(design, K=np.array([[0.9]]))
    assert saturation_radius(design) == pytest.approx(1.11, rel=1e-12)
    assert saturation_radius(design, gains=(0.5, 1.0)) == pytest.approx(0.75, rel=1e-12)


def test_the_previous_bank_is_the_one_that_pumps_the_swing_at_the_torque_limit():
    # The rate-weighted bank (the default before) ended in limit cycles at the torque limit after 1.5 N·s
    # impulses (benchmarks/large_disturbance.py, 19 of 84 runs). Its regulator is unstable once saturation
    # scales its command down; the robust bank's is not.
    for f in (1.3, 1.8, 2.3):
        assert saturation_radius(pendulum_design(R1, f, recipe="rate-weighted")) > 1.0
        assert saturation_radius(pendulum_design(R1, f)) < 1.0


GRID = [round(1.2 + 0.1 * k, 1) for k in range(14)]


@pytest.fixture(scope="module")
def synthesised_bank():
    from flexarm.controllers import design_parts

    bank = design_parts(R1)["bank"]
    assert bank.synthesised is not None  # R1's design file is shipped
    return bank


@pytest.mark.parametrize("f", GRID)
def test_every_bank_design_passes_on_the_default_set(f, synthesised_bank):
    report = robustness(pendulum_design(R1, f), R1, fa.Payload.pendulum(f), margins=False)
    assert report.passed, report.failures
    # the synthesised design in use (a tuned knot, or interpolated between knots) passes the whole set too
    design = synthesised_bank.design(f)
    report = robustness(design, R1, fa.Payload.pendulum(f), margins=False)
    assert report.passed, (design.label, report.failures)
    # and the previous recipe does not, on the same set
    assert not robustness(pendulum_design(R1, f, recipe="rate-weighted"), R1, fa.Payload.pendulum(f),
                          margins=False).passed


@pytest.mark.parametrize(("design", "payload"), [
    (pendulum_design(R1, 1.8), fa.Payload.pendulum(1.8)),
    (pendulum_design(R1, 1.3, recipe="rate-weighted"), fa.Payload.pendulum(1.3)),  # fails the set
    (PHYSICS_MD, fa.Payload.rigid()),  # unstable on part of the set
], ids=["bank-1.8", "rate-weighted-1.3", "physics-md-rigid"])
def test_the_batched_check_is_the_plant_by_plant_check(design, payload):
    # robustness() solves the loops of the set as one batch and finds the payload branch from the exact
    # eigenvectors; check_plant solves one loop and finds it by inverse iteration: the same poles and branch
    from flexarm.control.robustness import perturbed_apparatus

    report = robustness(design, R1, payload, margins=False)
    assert len(report.checks) == 96
    for c in report.checks:
        ref = check_plant(design, perturbed_apparatus(R1, c.point), payload)
        assert c.spectral_radius == pytest.approx(ref.spectral_radius, rel=1e-9)
        assert c.least_sigma == pytest.approx(ref.least_sigma, abs=1e-7)
        assert c.least_sigma_hz == pytest.approx(ref.least_sigma_hz, abs=1e-7)
        if ref.branch is None:
            assert c.branch is None
        else:
            assert abs(c.branch - ref.branch) < 1e-7
