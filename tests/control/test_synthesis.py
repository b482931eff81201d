"""The multi-plant synthesis: its optimiser on problems with a known optimum, its analytic gradients against
finite differences, and a refusal when a design fails the set."""

import math

import numpy as np
import pytest

import flexarm as fa
from flexarm.control import pendulum_design
from flexarm.control.robustness import UncertaintySet, controller_statespace, robustness
from flexarm.control.synthesis import (
    SynthesisError,
    SynthesisSettings,
    _Family,
    _Problem,
    bfgs_weak_wolfe,
    design_from_gains,
    structural_limits,
    synthesize,
)
from flexarm.errors import ParameterError

R1 = fa.Apparatus.reference()


def test_bfgs_finds_the_best_robust_gain_of_a_scalar_plant_set():
    # x+ = a x + b u, u = −k x, a in {0.6, 0.9, 1.3, 1.7}, b = 2: the worst closed-loop radius
    # max_a |a − b k| is least where the two extreme plants balance, k* = (a_lo + a_hi) / (2 b) = 0.575,
    # with radius (a_hi − a_lo) / 2 = 0.55 (the robust deadbeat gain of an interval plant).
    a, b = np.array([0.6, 0.9, 1.3, 1.7]), 2.0

    def radius(x):
        r = a - b * x[0]
        i = int(np.argmax(np.abs(r)))
        return float(abs(r[i])), np.array([-b * np.sign(r[i])])

    res = bfgs_weak_wolfe(radius, np.array([0.0]), max_iter=200)
    assert res.f == pytest.approx(0.55, abs=1e-7)
    assert res.x[0] == pytest.approx(0.575, abs=1e-7)


def test_bfgs_on_a_two_state_set_stops_at_the_binding_mode():
    # x+ = diag(a, c) x − K x with K = diag(k1, k2), a in [0.5, 1.5], c in [0.2, 0.6] (corners): the radius is
    # max(|a − k1|, |c − k2|) over the plants; the best is 0.5, set by the first state alone (k1 = 1.0); the
    # second is then free in [0.6 − 0.5, 0.2 + 0.5] = [0.1, 0.7].
    corners = [(a, c) for a in (0.5, 1.5) for c in (0.2, 0.6)]

    def radius(x):
        best, grad = -1.0, None
        for a, c in corners:
            for val, g in ((a - x[0], np.array([-1.0, 0.0])), (c - x[1], np.array([0.0, -1.0]))):
                if abs(val) > best:
                    best, grad = abs(val), g * np.sign(val)
        return best, grad

    res = bfgs_weak_wolfe(radius, np.array([0.0, 2.0]), max_iter=300)
    assert res.f == pytest.approx(0.5, abs=1e-6)
    assert res.x[0] == pytest.approx(1.0, abs=1e-6)
    assert 0.1 - 1e-6 <= res.x[1] <= 0.7 + 1e-6


@pytest.fixture(scope="module")
def problem():
    start = pendulum_design(R1, 2.3)
    family = _Family(start)
    points = [{"beam_stiffness": -0.2, "pad_mass": 0.2, "hub_inertia": 0.2, "bob_mass": -0.2,
               "hub_friction_n_m_s": 0.0, "vision_latency_frames": 2}]
    return _Problem(family, R1, fa.Payload.pendulum(2.3), points, SynthesisSettings(), 0.4, 0.14, 6)


@pytest.mark.parametrize("piece", ["objective", "off-branch", "controller", "saturation", "disk", "noise"])
def test_the_analytic_gradients_agree_with_finite_differences(problem, piece):
    fam = problem.family
    plant, energy, _ = problem.plants[0]
    pieces = {
        "objective": lambda c, l_: problem._loop_pieces(problem.nominal[0], problem.nominal[1], c, l_, True)[2],
        "off-branch": lambda c, l_: problem._loop_pieces(plant, energy, c, l_, False)[0],
        "controller": problem._controller_piece,
        "saturation": lambda c, l_: problem._saturation_piece(c),
        "disk": problem._disk_piece,
        "noise": problem._noise_piece,
    }
    fn = pieces[piece]
    theta = np.random.default_rng(3).normal(scale=0.02, size=fam.p0.size)  # off the LQG optimum
    _, grad = fn(*fam.unpack(theta))
    g_c, g_l = grad()
    analytic = fam.pack_grad(np.real(g_c), np.real(g_l))
    rng = np.random.default_rng(7)
    for _ in range(3):
        d = rng.standard_normal(theta.size)
        h = 1e-5  # central differences, O(h²); at h = 1e-6 the noise piece's rounding (~1e-11) showed as 2.6e-4
        fd = (fn(*fam.unpack(theta + h * d))[0] - fn(*fam.unpack(theta - h * d))[0]) / (2 * h)
        assert analytic @ d == pytest.approx(fd, rel=1e-4, abs=1e-6 * np.linalg.norm(analytic))


def test_design_from_gains_keeps_the_lqg_and_computes_its_covariances():
    start = pendulum_design(R1, 1.8)
    c_c, gain_l = controller_statespace(start)[2][0], start.L
    same = design_from_gains(start, c_c, gain_l)
    # the LQR and Kalman gains are optimal for their weights: the Lyapunov cost of the same gains is the
    # Riccati solution itself
    np.testing.assert_allclose(same.K, start.K, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(same.S, start.S, rtol=1e-6, atol=1e-9 * np.abs(start.S).max())
    np.testing.assert_allclose(same.P, start.P, rtol=1e-6, atol=1e-9 * np.abs(start.P).max())
    with pytest.raises(ParameterError, match="gain_l"):
        design_from_gains(start, c_c, gain_l[:, :2])


def test_a_design_that_fails_the_set_is_refused():
    # The 'rate-weighted' bank design is unstable on part of the set (a softer beam with a second frame of
    # latency); with no tuning allowed, the synthesis must refuse it rather than return it.
    start = pendulum_design(R1, 1.8, recipe="rate-weighted")
    assert not robustness(start, R1, fa.Payload.pendulum(1.8), margins=False).passed
    settings = SynthesisSettings(max_iter=0, worst_case_rounds=0, worst_case_starts=0)
    with pytest.raises(SynthesisError, match="unstable on"):
        synthesize(R1, payload_hz=1.8, start=start, settings=settings)


def test_a_beam_mode_the_loop_cannot_see_is_named_with_the_rate_that_would():
    # R1's first beam mode (hub free) is 17.4 Hz; at EI +20 % alone it is 17.4 · sqrt(1.2) = 19.1 Hz, and the
    # lighter pad and hub of the stiffest corner raise it further: above 0.8 × the 20 Hz Nyquist frequency of a
    # 40 Hz loop. The rate that would see it is 2 f / 0.8.
    slow = R1.replace(timing={"control_rate_hz": 40.0})
    (why,) = structural_limits(slow, UncertaintySet())
    f = float(why.split("reaches ")[1].split(" Hz")[0])
    assert 19.1 <= f < 22.0
    assert "timing.control_rate_hz = 40 Hz" in why and f"at least {math.ceil(2 * f / 0.8)} Hz" in why
    assert structural_limits(R1, UncertaintySet()) == []


def test_bad_settings_are_named():
    with pytest.raises(ParameterError, match="controller_radius"):
        SynthesisSettings(controller_radius=1.5)
    with pytest.raises(ParameterError, match="max_iter"):
        SynthesisSettings(max_iter=-1)
    with pytest.raises(ParameterError, match="payload_hz"):
        synthesize(R1, payload_hz=-1.0)


@pytest.fixture(scope="module")
def two_knots():
    """Two bank knots and the nominal, synthesised with no tuning iterations (the 'robust' LQG passes on R1):
    a cheap, verified set of results for the file's round trip."""
    from flexarm.control.synthesis import synthesize_bank

    quick = SynthesisSettings(max_iter=0, worst_case_rounds=0, worst_case_starts=0)
    nominal = synthesize(R1, settings=quick)
    bank = synthesize_bank(R1, None, (1.8, 2.0), settings=quick)
    return nominal, bank


def test_the_design_file_reads_back_the_designs_it_was_written_with(tmp_path, two_knots):
    from flexarm.control.designfile import StaleDesignsError, designs_path, read_designs, write_designs

    nominal, bank = two_knots
    path = write_designs(tmp_path, R1, None, nominal, bank)
    assert path == designs_path(tmp_path, R1)
    back = read_designs(path, R1)
    np.testing.assert_array_equal(back.nominal.K, nominal.design.K)
    assert back.knots_hz == (1.8, 2.0)
    for got, want in zip(back.knots, bank, strict=True):
        np.testing.assert_array_equal(got.L, want.design.L)
    # another apparatus, or another set, is refused by its fingerprint
    with pytest.raises(StaleDesignsError, match="fingerprint"):
        read_designs(path, R1.replace(pad={"mass_kg": 2.5}))
    with pytest.raises(StaleDesignsError, match="fingerprint"):
        read_designs(path, R1, UncertaintySet(n_random=4))


def test_a_design_between_knots_is_interpolated_and_checked(tmp_path, two_knots):
    from flexarm.control.bank import ON_DEMAND_SET
    from flexarm.control.designfile import read_designs, write_designs

    nominal, bank = two_knots
    back = read_designs(write_designs(tmp_path, R1, None, nominal, bank), R1)
    # with untuned knots the interpolated tuning is zero: the design at 1.9 Hz is the LQG of 1.9 Hz itself
    start = pendulum_design(R1, 1.9)
    design, report = back.checked(1.9, ON_DEMAND_SET)
    np.testing.assert_allclose(design.K, start.K, rtol=1e-9, atol=1e-12 * np.abs(start.K).max())
    assert report.passed and len(report.checks) == 32


def test_an_interpolated_tuning_that_fails_the_corners_is_refused_for_the_lqg(tmp_path, two_knots):
    import dataclasses

    from flexarm.control.bank import ON_DEMAND_SET
    from flexarm.control.designfile import read_designs, write_designs
    from flexarm.control.synthesis import design_from_gains

    nominal, bank = two_knots
    back = read_designs(write_designs(tmp_path, R1, None, nominal, bank), R1)
    # knots whose "tuning" halves the regulator's gains: the change, interpolated to 1.9 Hz, loses the set
    bad = tuple(design_from_gains(s, 0.5 * controller_statespace(s)[2][0], s.L, label="detuned")
                for s in back.starts)
    back = dataclasses.replace(back, knots=bad)
    interpolated = back.design(1.9)
    assert "interpolated" in interpolated.label
    assert not robustness(interpolated, R1, fa.Payload.pendulum(1.9), uncertainty=ON_DEMAND_SET,
                          margins=False).passed
    design, report = back.checked(1.9, ON_DEMAND_SET)
    assert "failed the check" in design.label and report.passed
    start = pendulum_design(R1, 1.9)
    np.testing.assert_allclose(design.K, start.K, rtol=1e-9, atol=1e-12 * np.abs(start.K).max())


def test_the_uncertainty_set_reads_from_toml_and_names_a_bad_key(tmp_path):
    from flexarm.errors import ConfigError

    good = tmp_path / "set.toml"
    good.write_text("[uncertainty]\nbeam_stiffness = [-0.1, 0.3]\nvision_latency_frames = [1, 3]\nn_random = 4\n")
    unc = UncertaintySet.from_toml(good)
    assert unc.beam_stiffness == (-0.1, 0.3) and unc.vision_latency_frames == (1, 3) and unc.n_random == 4
    assert unc.pad_mass == (-0.2, 0.2)
    bad = tmp_path / "bad.toml"
    bad.write_text("[uncertainty]\nbeam_stiffnes = [-0.1, 0.3]\n")
    with pytest.raises(ConfigError, match="beam_stiffnes"):
        UncertaintySet.from_toml(bad)
    bad.write_text("[uncertainty]\nvision_latency_frames = [2, 1]\n")
    with pytest.raises(ConfigError, match="vision_latency_frames"):
        UncertaintySet.from_toml(bad)


def test_the_registry_warns_once_for_an_arm_without_designs_and_uses_r1s_shipped_file():
    from flexarm.controllers import UnverifiedDesignWarning, design_parts

    other = R1.replace(pad={"mass_kg": 2.345})
    with pytest.warns(UnverifiedDesignWarning, match="flexarm design"):
        parts = design_parts(other)
    assert parts["bank"].synthesised is None


def test_the_plausible_arms_span_the_stated_ranges_and_hit_their_drawn_mode():
    from flexarm.control.synthesis import PLAUSIBLE_RANGES, first_pinned_mode_hz, plausible_arms

    # R1's first pinned mode (hub free to rotate, rigid payload) is its 17.4 Hz first flexible mode
    assert first_pinned_mode_hz(R1) == pytest.approx(17.4, abs=0.05)
    arms = plausible_arms(12, seed=0)
    assert len(arms) == 12
    for arm, drawn in arms:
        for key, (lo, hi) in PLAUSIBLE_RANGES.items():
            assert lo <= drawn[key] <= hi
        assert first_pinned_mode_hz(arm) == pytest.approx(drawn["first_pinned_mode_hz"], rel=1e-4)
        assert arm.pad.mass_kg == drawn["pad_mass_kg"] and arm.beam.length_m == drawn["beam_length_m"]


def test_the_shipped_bank_meets_the_bounds_of_the_bank_it_starts_from():
    # the stated bounds of a synthesised bank design: no worse than the worst design of the 'robust' LQG bank
    from flexarm.control.bank import DEFAULT_GRID_HZ
    from flexarm.control.designfile import find_designs
    from flexarm.control.robustness import disk_margins_at_input, noise_torque_rms
    from flexarm.control.synthesis import bank_bounds

    dm_min, rms_max = bank_bounds(R1)
    starts = [pendulum_design(R1, f) for f in DEFAULT_GRID_HZ]
    dms = [disk_margins_at_input(d, R1, fa.Payload.pendulum(f))[0]
           for d, f in zip(starts, DEFAULT_GRID_HZ, strict=True)]
    assert dm_min == pytest.approx(min(dms), rel=1e-12)
    found = find_designs(R1)
    assert found.knots_hz == DEFAULT_GRID_HZ
    for f, knot in zip(found.knots_hz, found.knots, strict=True):
        p = fa.Payload.pendulum(f)
        assert disk_margins_at_input(knot, R1, p)[0] >= dm_min * (1 - 1e-6)
        assert noise_torque_rms(knot, R1, p) <= rms_max * (1 + 1e-6)


def test_a_start_whose_riccati_solution_fails_is_a_refusal_not_a_crash(monkeypatch):
    # plausible_arms(7)[6] at 1.3 Hz did this on this project's machine (SciPy: "Reordering of (A, B) failed");
    # whether a given arm does depends on the CPU's arithmetic, so the failure is injected here
    import flexarm.control.synthesis as syn

    def failing(*args, **kwargs):
        raise ValueError("Reordering of (A, B) failed")

    monkeypatch.setattr(syn, "pendulum_design", failing)
    with pytest.raises(SynthesisError, match=r"pendulum 1\.30 Hz LQG start .* Riccati solution failed"):
        synthesize(R1, payload_hz=1.3)
    with pytest.raises(SynthesisError, match=r"cannot be designed for this apparatus at any of 1\.2, 1\.3 Hz"):
        syn.bank_bounds(R1, (1.2, 1.3))
