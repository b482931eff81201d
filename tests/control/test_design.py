"""LQG design: Riccati residuals, stability, a scalar closed form, the vision delay, the bank."""

import math

import numpy as np
import pytest

import flexarm as fa
from flexarm.control import (
    ControllerBank,
    DesignModel,
    EstimatorNoise,
    RegulatorWeights,
    closed_loop,
    design_lqg,
    design_model,
    nominal_design,
    pendulum_design,
)
from flexarm.errors import ParameterError

R1 = fa.Apparatus.reference()


def _dare_residual(a, b, q, r, s):
    # AᵀSA − S − AᵀSB (R + BᵀSB)⁻¹ BᵀSA + Q = 0
    return a.T @ s @ a - s - a.T @ s @ b @ np.linalg.solve(r + b.T @ s @ b, b.T @ s @ a) + q


@pytest.mark.parametrize("design", [nominal_design(R1), pendulum_design(R1, 1.2), pendulum_design(R1, 2.5),
                                    pendulum_design(R1, 1.5),
                                    pendulum_design(R1, 1.8, recipe="physics-md")], ids=lambda d: d.label)
def test_riccati_residuals_and_stability(design):
    m = design.model
    a_reg, b_reg = design.regulator_matrices()  # augmented with u_{k−1} for rate-weighted designs
    res_reg = _dare_residual(a_reg, b_reg, design.Q, design.R, design.S)
    assert np.max(np.abs(res_reg)) < 1e-9 * np.max(np.abs(design.S))
    # Filter DARE (dual): A P Aᵀ − P − A P Cᵀ (V + C P Cᵀ)⁻¹ C P Aᵀ + G W Gᵀ = 0
    res_est = _dare_residual(m.A.T, m.C.T, m.G @ design.W @ m.G.T, design.V, design.P)
    assert np.max(np.abs(res_est)) < 1e-9 * np.max(np.abs(design.P))
    assert np.max(np.abs(design.regulator_poles())) < 1.0
    assert np.max(np.abs(design.estimator_poles())) < 1.0
    # Predictor gain: L = A P Cᵀ (V + C P Cᵀ)⁻¹
    ell = m.A @ design.P @ m.C.T @ np.linalg.inv(design.V + m.C @ design.P @ m.C.T)
    np.testing.assert_allclose(design.L, ell, rtol=1e-8, atol=1e-12)


def test_scalar_lqr_closed_form():
    # x+ = a x + b u, J = Σ q x² + r u²: b² S² + (r − a² r − q b²) S − q r = 0, K = a b S / (r + b² S).
    a, b, dt = 1.05, 0.3, 1.0
    q_y, r = 2.0, 0.7
    one = np.ones(1)
    model = DesignModel(A=np.array([[a]]), B=np.array([[b]]), G=np.array([[1.0, 0.0]]),
                        C=np.array([[1.0], [1.0], [1.0]]), C_pad=one, C_phi=np.zeros(1), physical=np.zeros((6, 1)),
                        dt=dt, n_modal=1, rigid_gain=1.0, modal_frequencies_hz=np.zeros(1),
                        payload=fa.Payload.rigid(), state_names=("x",), noise_names=("torque", "force"))
    d = design_lqg(model, RegulatorWeights(q_y=q_y, r=r, eps=0.0), EstimatorNoise())
    p = r - a * a * r - q_y * b * b
    s = (-p + math.sqrt(p * p + 4 * b * b * q_y * r)) / (2 * b * b)
    assert d.S[0, 0] == pytest.approx(s, rel=1e-12)
    assert d.K[0, 0] == pytest.approx(a * b * s / (r + b * b * s), rel=1e-12)


def test_design_model_has_vision_delay_and_named_states():
    m = design_model(R1, fa.Payload.rigid())
    assert m.state_names == ("q_rigid", "q_flex1", "q_flex2", "qdot_rigid", "qdot_flex1", "qdot_flex2",
                             "vision_y_pad_lag1", "vision_psi_pad_lag1")
    np.testing.assert_allclose(m.modal_frequencies_hz[1:], [17.399, 40.674], rtol=1e-3)
    # The measured payload position at k is the current one at k − 1: C_y x_{k+1} = C_pad x_k.
    x = np.random.default_rng(0).normal(size=m.n_states)
    assert (m.C @ (m.A @ x))[1] == pytest.approx(m.C_pad @ x, rel=1e-12)
    # Rigid-body inertia from the mass-normalised rigid mode (physics.md §10 item 14: 2.9063 kg·m²).
    assert m.rigid_inertia == pytest.approx(2.9063, abs=1e-4)
    two = design_model(R1, fa.Payload.rigid(), latency_frames=2)
    assert two.n_states == m.n_states + 2


def test_design_rejects_bad_arguments():
    with pytest.raises(ParameterError, match="recipe must be one of"):
        pendulum_design(R1, 1.8, recipe="fast")
    with pytest.raises(ParameterError, match=r"weights\.r must be > 0"):
        design_lqg(design_model(R1, fa.Payload.rigid()), RegulatorWeights(r=0.0))
    with pytest.raises(ParameterError, match=r"noise\.measurement must be three positive"):
        design_lqg(design_model(R1, fa.Payload.rigid()), noise=EstimatorNoise(measurement=(1e-3, 0.0, 1e-2)))
    with pytest.raises(ParameterError, match="outside what the geometry allows"):
        pendulum_design(R1, 0.5)


GRID = [round(1.2 + 0.1 * k, 1) for k in range(14)]


@pytest.mark.parametrize("payload", [fa.Payload.rigid(), fa.Payload.pendulum(1.8).locked(math.pi / 4)]
                         + [fa.Payload.pendulum(f) for f in GRID], ids=lambda p: repr(p.floating_frequency_hz))
def test_nominal_loop_stable_against_8_mode_truth(payload):
    # Spillover: rigid + 2 flexible modes in the design, rigid + 6 flexible (+ pendulum) in the truth.
    cl = closed_loop(nominal_design(R1), R1, payload, n_modes=6)
    assert cl.stable
    assert np.max(np.abs(cl.z)) < 0.9999


def _min_zeta_pendulum_band(cl):
    s = cl.s
    f = np.abs(s) / (2 * np.pi)
    band = (f > 0.5) & (f < 4.0)
    return float(np.min(-s[band].real / np.abs(s[band])))


@pytest.mark.parametrize("f_design", GRID)
def test_bank_controllers_damp_the_pendulum(f_design):
    # Every pole in 0.5–4 Hz damped at ζ >= 0.1 over the regulator's operating range about the design
    # frequency (half the 0.1 Hz grid step plus a 3 % identification error), and the loop stable at ±0.2 Hz
    # and with the pendulum locked.
    design = ControllerBank(R1).design(f_design)
    reach = 0.05 + 0.03 * f_design
    for f_true in (f_design - reach, f_design, f_design + reach):
        cl = closed_loop(design, R1, fa.Payload.pendulum(f_true))
        assert cl.stable
        assert _min_zeta_pendulum_band(cl) >= 0.1
    for f_true in (f_design - 0.2, f_design + 0.2):
        assert closed_loop(design, R1, fa.Payload.pendulum(round(f_true, 2))).stable
    assert closed_loop(design, R1, fa.Payload.pendulum(f_design).locked(0.0)).stable


# physics.md §7 (REF-MODEL): minimum ζ in 0.5–4 Hz of the printed recipe against the true floating frequency.
PHYSICS_MD_TABLE = {
    1.3: {1.0: 0.094, 1.1: 0.142, 1.2: 0.198, 1.3: 0.248, 1.4: 0.274, 1.5: 0.283, 1.6: 0.278},
    1.8: {1.5: 0.188, 1.6: 0.259, 1.7: 0.356, 1.8: 0.468, 1.9: 0.529, 2.0: 0.497, 2.1: 0.406},
    2.3: {2.0: 0.277, 2.1: 0.354, 2.2: 0.454, 2.3: 0.525, 2.4: 0.522, 2.5: 0.517, 2.6: 0.485},
}


@pytest.mark.parametrize("f_design", sorted(PHYSICS_MD_TABLE))
def test_physics_md_recipe_reproduces_the_robustness_table(f_design):
    design = pendulum_design(R1, f_design, recipe="physics-md")
    for f_true, zeta in PHYSICS_MD_TABLE[f_design].items():
        assert _min_zeta_pendulum_band(closed_loop(design, R1, fa.Payload.pendulum(f_true))) == pytest.approx(
            zeta, abs=0.005)


def test_bank_caches_designs_and_finds_nearest():
    bank = ControllerBank(R1)
    assert bank.design(1.8) is bank.design(1.8)
    f, d = bank.nearest(1.83)
    assert f == pytest.approx(1.8)
    assert d is bank.design(1.8)
    assert bank.nearest(9.0)[0] == pytest.approx(2.5)
    with pytest.raises(ParameterError, match="strictly increasing"):
        ControllerBank(R1, [1.5, 1.4])
    with pytest.raises(ParameterError, match="outside what the geometry allows"):
        ControllerBank(R1, [0.5, 1.0])


def test_rate_weight_rolls_the_controller_off():
    # With a weight on the torque increment the controller's gain at the Nyquist frequency drops: the
    # encoder quantum no longer turns into ±10 N·m of torque chatter.
    def nyquist_gain(design):
        m = design.model
        n = m.n_states
        if design.rate_state:
            kx, ku = design.K[0, :n], design.K[0, n]
            # controller state [x̂; u]: x̂+ = (A − LC) x̂ + B u + L y, u = (1 − ku) u_prev − kx x̂
            a = np.block([[m.A - design.L @ m.C - np.outer(m.B[:, 0], kx), m.B * (1 - ku)],
                          [-kx[None, :], np.array([[1 - ku]])]])
            b = np.vstack([design.L, np.zeros((1, 3))])
            c = np.concatenate([-kx, [1 - ku]])[None, :]
        else:
            a, b, c = m.A - m.B @ design.K - design.L @ m.C, design.L, -design.K
        return np.abs(c @ np.linalg.solve(-np.eye(a.shape[0]) - a, b))[0]

    printed = nyquist_gain(pendulum_design(R1, 1.8, recipe="physics-md"))
    robust = nyquist_gain(pendulum_design(R1, 1.8))
    assert printed[0] > 2e4  # N·m/rad on the encoder: 25,000 for the recipe as printed
    assert robust[0] < printed[0] / 20
    assert robust[1] < printed[1] / 20


# -- issue 18 item 3: the Riccati solver is named; slycot installed or not, the same designs -----------------------
def test_the_riccati_solver_is_named_not_left_to_what_is_installed(monkeypatch):
    # python-control's default (method=None) is slycot when it is importable: flexarm names its solver, so the
    # designs do not depend on what else is installed
    import control

    seen = []
    for name in ("dlqr", "dlqe"):
        real = getattr(control, name)

        def spy(*args, _real=real, _name=name, **kwargs):
            seen.append((_name, kwargs.get("method")))
            return _real(*args, **kwargs)

        monkeypatch.setattr(control, name, spy)
    nominal_design(R1)
    pendulum_design(R1, 1.8, recipe="physics-md")
    assert seen == [("dlqr", "scipy"), ("dlqe", "scipy")] * 2
    with pytest.raises(ParameterError, match=r"riccati must be one of \('scipy', 'slycot'\), got 'lapack'"):
        design_lqg(design_model(R1, fa.Payload.rigid()), riccati="lapack")


# The designs slycot can solve: the physics-md recipes (no rate state) and the robust 1.2 Hz band (rate state). On
# the robust nominal and the robust bands tried at 1.6, 2.0 and 2.5 Hz slycot 0.7.1's sg02ad stops with
# SlycotArithmeticError (reordering of the generalized Schur form); flexarm's default, SciPy, solves them
# (residuals above).
SLYCOT_CASES = {
    "nominal physics-md": lambda: (design_model(R1, fa.Payload.rigid()), RegulatorWeights(), EstimatorNoise()),
    "pendulum 1.2 Hz robust": lambda: (design_model(R1, fa.Payload.pendulum(1.2), latency_frames=2),
                                       *fa.control.design.robust_bank_settings(1.2)),
    "pendulum 2.0 Hz physics-md": lambda: (design_model(R1, fa.Payload.pendulum(2.0)),
                                           RegulatorWeights(q_y=1e7, q_phi=1e6),
                                           EstimatorNoise(torque=0.3, force=0.3, pivot=0.03)),
}


@pytest.mark.parametrize("case", sorted(SLYCOT_CASES))
def test_slycot_and_scipy_solve_to_the_same_design(case):
    pytest.importorskip("slycot", reason="slycot is optional; CI installs it for a second run of the design tests")
    model, weights, noise = SLYCOT_CASES[case]()
    a = design_lqg(model, weights, noise, riccati="scipy")
    b = design_lqg(model, weights, noise, riccati="slycot")
    # two solvers of one equation: measured to agree to 4e-8 of the largest entry (S, K) and 1e-10 (P, L); stated
    # tolerance 1e-6, so that a solver that solved another equation (another Q, R, a wrong sign) cannot pass
    for name in ("S", "K", "P", "L"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.max(np.abs(x - y)) <= 1e-6 * np.max(np.abs(y)), name
    np.testing.assert_allclose(np.sort_complex(a.regulator_poles()), np.sort_complex(b.regulator_poles()), atol=1e-6)
    np.testing.assert_allclose(np.sort_complex(a.estimator_poles()), np.sort_complex(b.estimator_poles()), atol=1e-6)


def test_the_default_designs_hold_with_slycot_installed():
    # with slycot importable, python-control's default solver raised SlycotArithmeticError on the robust nominal's
    # rate-augmented equation; named, the default is SciPy's and the design is the one without slycot
    pytest.importorskip("slycot", reason="slycot is optional; CI installs it for a second run of the design tests")
    d = nominal_design(R1)
    a_reg, b_reg = d.regulator_matrices()
    assert np.max(np.abs(_dare_residual(a_reg, b_reg, d.Q, d.R, d.S))) < 1e-9 * np.max(np.abs(d.S))
    assert np.max(np.abs(d.regulator_poles())) < 1
