"""The likelihood bank: the exact Gaussian likelihood of its model, the exact ML, σ against the spread over seeds,
the model believed on an arm inside the ±20 % set and refused far outside it."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import scipy.stats

import flexarm as fa
from flexarm.adapt.bank_kernels import _dare
from flexarm.adapt.likelihood_bank import LikelihoodBank
from flexarm.errors import DataError, ParameterError
from flexarm.plant.arm_model import ArmModel
from flexarm.sweep.cases import truth_apparatus
from flexarm.sweep.report import wilson_interval

ARM = fa.Apparatus.reference()
TRUE = np.array([1.73, 0.05, -0.04, 0.06])     # between nodes, an arm off the nominal


@pytest.fixture(scope="module")
def bank():
    # nodes 0.05 Hz apart around the truth, the 7-point arm design at ±10 %
    return LikelihoodBank(ARM, frequencies_hz=np.arange(1.50, 2.001, 0.05), n_transient=120)


def _model_data(bank, p, rng, n):
    """A record of the bank's own model (1) at p: x_0 ~ N(0, P_0), process and sensor noise, a known torque."""
    a, b, c, q, r, p0 = bank.node_model(p[0], tuple(p[1:]))
    u = np.where(np.arange(n) < 8, 0.6, 0.0) + rng.normal(0.0, 0.05, n)   # a saturated-like pulse, then noise
    x = rng.multivariate_normal(np.zeros(a.shape[0]), p0)
    lam, vec = np.linalg.eigh(q)                   # Q has the rank of the generalised forces (singular)
    lq = vec * np.sqrt(np.clip(lam, 0.0, None))
    y = np.empty((n, 3))
    for k in range(n):
        y[k] = c @ x + rng.normal(0.0, 1.0, 3) * np.sqrt(np.diag(r))
        x = a @ x + b * u[k] + lq @ rng.normal(0.0, 1.0, a.shape[0])
    return y, u


def _exact_log_density(bank, p, y, u):
    """log p(y | u) of model (1) at p from the stacked Gaussian (no Kalman filter): y = Φ [x_0, w] + Γ u + v."""
    a, b, c, q, r, p0 = bank.node_model(p[0], tuple(p[1:]))
    n, nx = y.shape[0], a.shape[0]
    powers = [np.eye(nx)]
    for _ in range(n):
        powers.append(a @ powers[-1])
    mean = np.zeros((n, 3))
    phi = np.zeros((n, 3, nx * n))
    for k in range(n):
        phi[k, :, :nx] = c @ powers[k]
        for j in range(k):
            g = c @ powers[k - 1 - j]
            mean[k] += g @ b * u[j]
            phi[k, :, nx * (j + 1): nx * (j + 2)] = g
    phi = phi.reshape(3 * n, nx * n)
    cov_src = scipy.linalg.block_diag(p0, *([q] * (n - 1)))
    sigma = phi @ cov_src @ phi.T + np.kron(np.eye(n), r)
    d = np.tile(np.sqrt(np.diag(r)), n)                       # equilibrate by the sensor σ (cond. ~1e9 otherwise)
    chol = np.linalg.cholesky(sigma / np.outer(d, d))
    z = scipy.linalg.solve_triangular(chol, (y.ravel() - mean.ravel()) / d, lower=True)
    return float(-0.5 * (z @ z) - np.sum(np.log(np.diag(chol))) - np.sum(np.log(d))
                 - 0.5 * z.size * math.log(2 * math.pi))


def test_discrete_model_is_the_arm_model(bank):
    for f, arm in ((1.2, (0.0, 0.0, 0.0)), (2.4, (0.15, -0.2, 0.1))):
        a, b, *_ = ArmModel(ARM).discrete(f, arm)
        a2, b2 = bank.discrete(f, arm)
        np.testing.assert_allclose(a2, a, rtol=0, atol=1e-11 * np.abs(a).max())
        np.testing.assert_allclose(b2, b, rtol=0, atol=1e-11 * np.abs(b).max())


def test_steady_state_solves_the_riccati_equation(bank):
    a, _, c, q, r, _ = bank.node_model(1.9, (0.1, -0.1, 0.05))
    p = _dare(a, c, q, r)
    pc = p @ c.T
    rhs = a @ p @ a.T - a @ pc @ np.linalg.solve(c @ pc + r, pc.T @ a.T) + q
    assert np.abs(rhs - p).max() <= 1e-9 * np.abs(p).max()
    assert np.max(np.abs(np.linalg.eigvals(a - a @ pc @ np.linalg.solve(c @ pc + r, c)))) < 1.0   # stabilising
    np.testing.assert_allclose(p, scipy.linalg.solve_discrete_are(a.T, c.T, q, r), rtol=0,
                               atol=1e-6 * np.abs(p).max())


def test_bank_log_likelihood_is_the_exact_gaussian_density():
    # Records shorter than n_transient: the predictor's innovation sum must be the exact log p(y | u) of
    # model (1), computed here independently from the stacked Gaussian. The record is drawn at one node's
    # parameters; there ℓ is O(10²) and must agree to 1e-9; at the other nodes the misfit is χ² ~ 1e6–1e8
    # (the arm's parameters are identified to < 1 %, the nodes are 10 % apart) and both computations round
    # at a relative 1e-6 of it.
    small = LikelihoodBank(ARM, frequencies_hz=[1.6, 1.7, 1.8], arm_design="faces", arm_step=0.1, n_transient=60)
    at = small.node(1, 2)                                     # (1.7 Hz, EI +10 %)
    rng = np.random.default_rng(21)
    y, u = _model_data(small, np.array(small.node_parameters(at)), rng, 40)
    ll = small.log_likelihood(y, u)
    exact = _exact_log_density(small, np.array(small.node_parameters(at)), y, u)
    assert abs(ll[at]) < 1e3
    # two float64 computations from a prior P0 of condition ~2.5e7 (R1 with the assembled payload's pivot
    # damper): they agree to a few times cond(P0)·ε (measured 1.7e-9 relative), not to a fixed 1e-9
    p0 = small.node_model(small.node_parameters(at)[0], tuple(small.node_parameters(at)[1:]))[5]
    rel = max(1e-9, 4 * np.linalg.cond(p0) * np.finfo(float).eps)
    assert rel < 1e-7  # the prior is not so ill-conditioned that the comparison would prove nothing
    assert ll[at] == pytest.approx(exact, rel=rel, abs=1e-7)
    assert np.argmax(ll) == at
    for idx in (0, small.node(0, 5), small.node(2, 6)):
        exact = _exact_log_density(small, np.array(small.node_parameters(idx)), y, u)
        assert ll[idx] == pytest.approx(exact, rel=1e-5), idx


def _exact_newton(bank, y, u, start, scale, h=0.5):
    """The exact log-posterior (stacked Gaussian + the arm's prior) around ``start`` in units z of ``scale``:
    its gradient and Hessian by central differences (step h), the Newton step to its maximum and −H⁻¹."""
    def post(z):
        p = start + scale * z
        return _exact_log_density(bank, p, y, u) - 0.5 * float(np.sum((p[1:] / bank.arm_prior) ** 2))

    e = np.eye(4) * h
    f0 = post(np.zeros(4))
    g = np.array([(post(e[i]) - post(-e[i])) / (2 * h) for i in range(4)])
    hess = np.empty((4, 4))
    for i in range(4):
        hess[i, i] = (post(e[i]) + post(-e[i]) - 2 * f0) / h**2
        for j in range(i):
            hess[i, j] = hess[j, i] = (post(e[i] + e[j]) - post(e[i] - e[j]) - post(-e[i] + e[j])
                                       + post(-e[i] - e[j])) / (4 * h * h)
    cov = np.linalg.inv(-hess)
    return cov @ g, cov


def test_estimate_is_the_exact_maximum_likelihood(bank):
    # The exact log-posterior (the arm's prior included) of the stacked Gaussian around the bank's estimate,
    # in units of the bank's σ: its maximum must be within 0.03 σ of the bank's grid + Gauss–Newton + six
    # steps on the exact gradient (``polish``; each halves the gap, measured: 0.27 σ without, 0.07 σ after two,
    # 0.034 σ after four), and its curvature must give the bank's σ_f (the Gauss–Newton information against
    # the observed Hessian: within 10 % on one record; for EI and the hub inertia they differ by ~23 % here,
    # so the arm's σ are not asserted).
    rng = np.random.default_rng(5)
    y, u = _model_data(bank, TRUE, rng, 60)
    run = bank.start()
    run.extend(y, u)
    est = run.estimate(polish=6)
    assert est.converged and not est.at_band_edge
    sig = np.array([est.sigma_hz, *est.arm_sigmas])
    dz, cov = _exact_newton(bank, y, u, np.array([est.frequency_hz, *est.arm]), sig)
    assert np.all(np.abs(dz) <= 0.03), dz
    assert math.sqrt(cov[0, 0]) == pytest.approx(1.0, abs=0.1)
    assert abs(est.frequency_hz / TRUE[0] - 1) <= 4 * est.sigma_hz / TRUE[0]     # and it is near the truth


def test_sigma_is_the_observed_spread(bank):
    # 30 seeded records of the bank's model at TRUE. Σ z² of the normalised errors of the converged estimates
    # is χ²(n) if σ is the estimate's standard deviation (99.9 % two-sided interval). A start from a far node
    # can end in a local maximum or run out of iterations (measured: 3 of 30); such estimates must say so
    # (not converged, so not ready), and the convergence rate's Wilson 95 % lower bound must be >= 0.7.
    z, ok = [], 0
    for seed in range(30):
        y, u = _model_data(bank, TRUE, np.random.default_rng(1000 + seed), 90)
        est = bank.estimate(y, u)
        if not est.converged:
            assert not est.ready(0.03)
            continue
        ok += 1
        z.append((est.frequency_hz - TRUE[0]) / est.sigma_hz)
    assert wilson_interval(ok, 30)[0] >= 0.7, ok
    z = np.asarray(z)
    s = float(np.sum(z**2))
    lo, hi = scipy.stats.chi2.ppf([0.0005, 0.9995], z.size)
    assert lo <= s <= hi, (s, z)
    assert abs(z.mean()) <= 3.3 / math.sqrt(z.size)        # no bias beyond 3.3 standard errors
    assert np.all(np.abs(z) < 4.5)                         # no converged estimate far off


def _record(run, t0, duration_s):
    s = run.signals
    k0 = int(np.searchsorted(s.t, t0 + 1e-9))
    k1 = k0 + round(duration_s / s.dt)
    y = np.column_stack([s["y_hub_angle_rad"], s["y_payload_position_m"], s["y_payload_yaw_rad"]])[k0:k1]
    return y, np.array(s["torque_applied_n_m"][k0:k1])


@pytest.fixture(scope="module")
def wide_bank():
    return LikelihoodBank(ARM)


@pytest.mark.parametrize("f", [1.5, 2.1])
def test_believed_inside_the_set_refused_far_outside(wide_bank, f):
    # The truth engine (nonlinear, quantised encoder, sensor noise), R1's disturbance test with the nominal
    # LQG designed for the nominal arm, 1.5 s from the second impulse.
    inside = truth_apparatus(ARM, {"beam_stiffness_error": 0.15, "pad_mass_error": -0.15, "hub_inertia_error": 0.12})
    outside = truth_apparatus(ARM, {"beam_stiffness_error": -0.5, "pad_mass_error": 0.5, "hub_inertia_error": 0.6})
    for truth, believed in ((inside, True), (outside, False)):
        run = fa.run("disturbance", apparatus=truth, controller="nominal", payload=fa.Payload.pendulum(f),
                         seed=3, duration_s=9.6)
        y, u = _record(run, 8.01, 1.5)
        est = wide_bank.estimate(y, u)
        if believed:
            assert 0.8 <= est.reduced_chi2 <= 1.2, est
            assert est.ready(0.03) and abs(est.frequency_hz / f - 1) <= 0.03, est
            np.testing.assert_allclose(est.arm, (0.15, -0.15, 0.12), atol=0.05)
        else:
            assert est.reduced_chi2 > 2.0, est


def test_bad_input_names_the_key():
    with pytest.raises(ParameterError, match="arm_step"):
        LikelihoodBank(ARM, arm_step=1.5)
    with pytest.raises(ParameterError, match="frequencies_hz"):
        LikelihoodBank(ARM, frequencies_hz=[1.0, 0.9, 2.0])
    with pytest.raises(ParameterError, match="process_noise"):
        LikelihoodBank(ARM, process_noise=(1.0, -1.0, 0.0))
    with pytest.raises(ParameterError, match="arm_design"):
        LikelihoodBank(ARM, frequencies_hz=[1.6, 1.7, 1.8], arm_design="dense")


def test_bad_data_is_refused(bank):
    run = bank.start()
    with pytest.raises(DataError, match="hub angle"):
        run.push([np.nan, 0.0, 0.0], 0.0)
    with pytest.raises(DataError, match="shape"):
        run.push([0.0, 0.0], 0.0)
    with pytest.raises(DataError, match="no samples"):
        run.estimate()


def test_bank_estimator_job_is_the_bank_estimate(bank):
    # The estimate room's interface (EstimateJob in work units) gives the bank's own estimate; a warm job
    # (start_hz after a converged estimate, here 3 σ off) starts at the last arm and reaches the same maximum.
    from flexarm.adapt.likelihood_bank import BankEstimator

    y, u = _model_data(bank, TRUE, np.random.default_rng(1000), 90)   # a record whose estimate converges
    whole = bank.estimate(y, u)
    est = BankEstimator(ARM, bank=bank)
    job = est.start(y, u)
    steps = 0
    while job.advance(1) is None:
        steps += 1
    res = job.result
    assert steps > 0 and res.converged and whole.converged
    assert res.frequency_hz == pytest.approx(whole.frequency_hz, rel=1e-9)
    assert res.values[1:] == pytest.approx(whole.arm, abs=1e-9)
    assert res.names == ("frequency_hz", "ei", "pad_mass", "hub_inertia")
    warm = est.start(y, u, start_hz=res.frequency_hz + 3 * res.sigma_hz).run()
    assert warm.converged
    assert abs(warm.frequency_hz - res.frequency_hz) <= 0.2 * res.sigma_hz


def test_estimate_settings_name_the_estimator():
    from flexarm.adapt import EstimateSettings

    with pytest.raises(ParameterError, match="estimator"):
        EstimateSettings(estimator="dense")


def test_bank_estimator_chooses_the_vision_latency():
    # Records of the model with 2 frames of vision latency (3 seeds): the estimator given latencies (1, 2)
    # searches in the 2-frame bank and explains the record (reduced χ² near 1); the 1-frame bank alone does not.
    # (Its Gauss–Newton from the grid's far node converges in only some of them: not asserted here.)
    from flexarm.adapt.likelihood_bank import BankEstimator, _bank_for

    two = _bank_for(ARM.replace(sensors={"vision_latency_frames": 2}))
    for seed in (31, 32, 33):
        y, u = _model_data(two, np.array([1.9, 0.08, -0.05, 0.04]), np.random.default_rng(seed), 90)
        est = BankEstimator(ARM, latencies=(1, 2))
        res = est.start(y, u).run()
        assert est.latency_frames == 2
        assert 0.8 <= res.reduced_chi2 <= 1.35, seed
        assert abs(res.frequency_hz / 1.9 - 1) <= 0.003, seed
        one = BankEstimator(ARM).start(y, u).run()
        assert one.reduced_chi2 > 2.0
    with pytest.raises(ParameterError, match="latencies"):
        BankEstimator(ARM, latencies=(1, 1))
