"""Batch ESPRIT on systems with known poles: exactness, noise scaling, order rule, flags, errors."""

import numpy as np
import pytest
import scipy.signal
import scipy.stats

from flexarm.errors import DataError, ParameterError
from flexarm.ident import ModalFit, esprit, subspace

DT = 0.01
FREQ = [1.5, 4.0]          # Hz
ZETA = [0.01, 0.03]


# ----------------------------------------------------------------------------- exact data
@pytest.mark.parametrize("solver", ["tls", "ls"])
def test_noise_free_free_decay_gives_the_exact_poles(modal, pole_error, solver):
    # y_k = C A^k x0 lies exactly in the column space of Gamma (eqs. 5, 9): z = exp(s dt) to rounding.
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=1, n_inputs=0, seed=1)
    y = sys.simulate(400, x0=np.ones(4))
    fit = esprit(y, dt=DT, block_rows=10, solver=solver)
    assert fit.order == 4
    assert pole_error(fit.s, sys.s) < 1e-9
    np.testing.assert_allclose(np.sort(fit.frequency_hz), np.abs(sys.s) / (2 * np.pi), rtol=1e-9)
    np.testing.assert_allclose(fit.damping, ZETA, atol=1e-9)
    assert fit.confident.all()


def test_noise_free_mimo_with_input_gives_exact_poles_and_mode_shapes(modal, pole_error):
    # Forced response: Y = Gamma X + H U (eq. 5); the LQ projection removes H U exactly (eq. 9).
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=3, n_inputs=2, seed=2)
    u = np.random.default_rng(3).standard_normal((300, 2))
    y = sys.simulate(300, u=u)
    fit = esprit(y, u, dt=DT, block_rows=8)
    assert fit.order == 4
    assert pole_error(fit.s, sys.s) < 1e-9
    # Mode shape = C v_i (v_i: eigenvector of A for z_i), up to a complex scale: the columns must be parallel.
    lam, vec = np.linalg.eig(sys.A)
    for i, zi in enumerate(fit.z):
        j = int(np.argmin(np.abs(lam - zi)))
        true = sys.C @ vec[:, j]
        est = fit.mode_shapes[:, i]
        cos = abs(np.vdot(true, est)) / (np.linalg.norm(true) * np.linalg.norm(est))
        assert cos == pytest.approx(1.0, abs=1e-10)
        assert np.max(np.abs(est)) == pytest.approx(1.0)


def test_shift_step_uses_block_rows(modal):
    # P_s = Gamma T (eq. 11, corrected): dropping one *block* row of m rows (eqs. 13-14) returns the
    # eigenvalues of A; dropping a single scalar row (the misreading of the printed text) does not.
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=3, n_inputs=0, seed=4)
    m_rows = 6
    gamma = np.vstack([sys.C @ np.linalg.matrix_power(sys.A, k) for k in range(m_rows)])   # eq. 6
    t = np.random.default_rng(5).standard_normal((4, 4))
    p_s = np.linalg.qr(gamma @ t)[0]
    true = np.sort_complex(np.linalg.eigvals(sys.A))
    for solver in ("tls", "ls"):
        a_bar = subspace._shift_solve(p_s, 3, solver)
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(a_bar)), true, atol=1e-12)
    wrong = np.linalg.lstsq(p_s[:-1], p_s[1:], rcond=None)[0]
    assert np.max(np.abs(np.sort_complex(np.linalg.eigvals(wrong)) - true)) > 1e-2


def test_each_mode_once_sorted_with_real_pole_and_conjugates_in_z_all(modal):
    # Two oscillatory modes plus a real pole z = 0.95 (s = ln 0.95 / dt, damping exactly 1).
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=2, n_inputs=0, seed=6)
    a = np.zeros((5, 5))
    a[:4, :4] = sys.A
    a[4, 4] = 0.95
    c = np.hstack([sys.C, np.ones((2, 1))])
    x = np.ones(5)
    y = np.empty((300, 2))
    for k in range(300):
        y[k] = c @ x
        x = a @ x
    fit = esprit(y, dt=DT, block_rows=8)
    assert fit.order == 5
    assert fit.n_modes == 3
    assert np.all(np.diff(fit.frequency_hz) >= 0)
    assert np.all(fit.s.imag >= 0)
    real = np.flatnonzero(fit.z.imag == 0)
    assert real.size == 1
    assert fit.z[real[0]].real == pytest.approx(0.95, abs=1e-10)
    assert fit.damping[real[0]] == pytest.approx(1.0)
    assert fit.frequency_hz[real[0]] == pytest.approx(-np.log(0.95) / DT / (2 * np.pi), rel=1e-9)
    np.testing.assert_allclose(np.sort_complex(fit.z_all), np.sort_complex(np.linalg.eigvals(a)), atol=1e-10)
    assert fit.A.shape == (5, 5)
    assert fit.C.shape == (2, 5)
    assert fit.mode_shapes.shape == (2, 3)


def test_negative_real_pole_is_flagged_near_nyquist(modal):
    # z = -0.8 has no continuous-time counterpart: s = ln 0.8 / dt + j pi / dt (Im s on the Nyquist line,
    # taken positive), flagged and never confident.
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=2, n_inputs=0, seed=21)
    a = np.zeros((5, 5))
    a[:4, :4] = sys.A
    a[4, 4] = -0.8
    c = np.hstack([sys.C, np.ones((2, 1))])
    x, y = np.ones(5), np.empty((200, 2))
    for k in range(200):
        y[k] = c @ x
        x = a @ x
    fit = esprit(y, dt=DT, block_rows=8)
    assert fit.order == 5
    i = int(np.argmax(fit.frequency_hz))
    assert fit.z[i] == pytest.approx(-0.8, abs=1e-10)
    assert fit.s[i].imag == pytest.approx(np.pi / DT)
    assert fit.near_nyquist[i]
    assert not fit.confident[i]
    assert fit.near_nyquist.sum() == 1
    assert fit.confident.sum() == 2


# ----------------------------------------------------------------------------- noise
def _rms_error(modal, pole_error, noise, *, n_outputs, n_inputs, seeds=range(8)):
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=n_outputs, n_inputs=n_inputs, seed=7)
    errs = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        if n_inputs:
            u = rng.standard_normal((1000, n_inputs))
            y = sys.simulate(1000, u=u)
        else:
            u = None
            y = sys.simulate(1000, x0=np.ones(4))
        y = y + noise * np.std(y) * rng.standard_normal(y.shape)
        fit = esprit(y, u, dt=DT, block_rows=20)
        assert fit.order == 4
        errs.append(pole_error(fit.s, sys.s))
    return float(np.sqrt(np.mean(np.square(errs))))


@pytest.mark.parametrize(("n_outputs", "n_inputs"), [(1, 0), (3, 0), (1, 1), (3, 1)])
def test_pole_error_is_proportional_to_the_noise(modal, pole_error, n_outputs, n_inputs):
    # First-order perturbation of the subspace: the pole error is linear in the noise standard deviation,
    # so 10x less noise gives 10x smaller errors (here: the ratio of RMS errors over 8 seeds).
    e3 = _rms_error(modal, pole_error, 1e-3, n_outputs=n_outputs, n_inputs=n_inputs)
    e4 = _rms_error(modal, pole_error, 1e-4, n_outputs=n_outputs, n_inputs=n_inputs)
    assert e3 < 2e-4                        # observed 1.1e-5 .. 5.8e-5
    assert 8.0 < e3 / e4 < 12.5             # observed 10.00 .. 10.02


def test_noisy_modes_are_found_with_confidence(modal, pole_error):
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=3, n_inputs=1, seed=8)
    rng = np.random.default_rng(9)
    u = rng.standard_normal((240, 1))
    y = sys.simulate(240, u=u)
    y = y + 0.01 * np.std(y) * rng.standard_normal(y.shape)
    fit = esprit(y, u, dt=DT, block_rows=20)
    assert fit.order == 4
    assert fit.confident.all()
    assert pole_error(fit.s[fit.confident], sys.s) < 5e-3
    assert np.all(fit.snr > 1)


@pytest.mark.parametrize(("n_outputs", "block_rows", "n_samples"), [(1, 20, 1000), (3, 20, 240), (1, 10, 200)])
def test_white_noise_alone_yields_no_confident_mode(n_outputs, block_rows, n_samples):
    # Singular values of white noise stay below the Marchenko-Pastur-based threshold: order 0, and a forced
    # order gives poles that do not survive the stabilisation check.
    hits_auto = hits_forced = 0
    for seed in range(40):
        y = np.random.default_rng(seed).standard_normal((n_samples, n_outputs))
        fit = esprit(y, dt=DT, block_rows=block_rows)
        hits_auto += int(fit.confident.sum())
        for order in (2, 4, 6):
            forced = esprit(y, dt=DT, block_rows=block_rows, order=order)
            hits_forced += int((forced.confident & (np.abs(forced.damping) < 0.1)).sum())
    assert hits_auto == 0
    assert hits_forced == 0


def test_overfitted_poles_are_flagged_and_true_ones_kept(modal, pole_error):
    # Order forced 4 above the truth: the true poles persist across orders and block rows, the extra
    # ones (fitted to noise) do not.
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=1, n_inputs=0, seed=10)
    rng = np.random.default_rng(11)
    y = sys.simulate(1000, x0=np.ones(4))
    y = y + 1e-3 * np.std(y) * rng.standard_normal(y.shape)
    fit = esprit(y, dt=DT, block_rows=20, order=8)
    near_true = np.array([np.min(np.abs(sys.s - s) / np.abs(sys.s)) < 1e-2 for s in fit.s])
    assert near_true.sum() == 2
    assert fit.confident[near_true].all()
    assert not fit.confident[~near_true].any()


# ----------------------------------------------------------------------------- order rule
def _driven(modal, freq, zeta, gains, *, n_outputs, noise, system_seed, seed, n=4000):
    """Outputs of a known modal system driven by white noise, mode i's input gain scaled by gains[i]."""
    sys = modal(freq, zeta, dt=DT, n_outputs=n_outputs, n_inputs=1, seed=system_seed)
    b = sys.B * np.repeat(gains, 2)[:, None]
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, 1))
    y = scipy.signal.dlsim((sys.A, b, sys.C, np.zeros((n_outputs, 1)), DT), u)[1]
    return sys, y + noise * rng.standard_normal(y.shape), u


def _wilson_low(hits: int, n: int) -> float:
    return float(scipy.stats.binomtest(hits, n).proportion_ci(0.95, method="wilson").low)


def test_order_rule_keeps_a_heavily_damped_mode_above_the_noise_after_a_larger_drop(modal, pole_error):
    # Issue 15's case: two lightly damped modes (0.1 %, 2 %) well above the noise, then a drop of more than
    # gap_ratio = 10, then a zeta = 0.5 mode whose two singular values stand 3-5x above the flat noise
    # plateau and are stable across orders. The 'gap' rule stops at the drop (order 4); the 'stable' rule
    # keeps all three modes.
    hits, n_seeds = 0, 20
    for seed in range(n_seeds):
        sys, y, u = _driven(modal, [3.0, 8.0, 15.0], [0.001, 0.02, 0.5], [1.0, 1.0, 0.5], n_outputs=2,
                            noise=0.05, system_seed=1, seed=seed)
        fit = esprit(y, u, dt=DT, block_rows=20)
        sv = fit.singular_values
        plateau = np.median(sv[8:])
        assert sv[3] / sv[4] > 10                                   # the earlier, larger drop
        assert np.all((sv[4:6] > 3 * plateau) & (sv[4:6] < 5 * plateau))
        assert sv[6] < 1.5 * plateau                                # then the flat plateau
        assert esprit(y, u, dt=DT, block_rows=20, order_rule="gap").order == 4
        hits += int(fit.order == 6 and fit.n_modes == 3 and pole_error(fit.s, sys.s) < 0.02
                    and bool(fit.confident.all()))
    assert _wilson_low(hits, n_seeds) >= 0.8                        # observed 20 of 20


def test_order_rule_keeps_modes_from_0_1_to_50_percent_damping_over_three_decades(modal, pole_error):
    # Five modes, zeta 0.1 % .. 50 %, singular values from about 3e4 down to 3.5 times the noise plateau.
    hits, n_seeds = 0, 10
    for seed in range(n_seeds):
        sys, y, u = _driven(modal, [2.0, 5.0, 9.0, 14.0, 20.0], [0.001, 0.01, 0.05, 0.2, 0.5],
                            [3.0, 1.0, 1.0, 0.3, 0.1], n_outputs=3, noise=0.01, system_seed=2, seed=seed)
        fit = esprit(y, u, dt=DT, block_rows=20)
        plateau = np.median(fit.singular_values[12:])
        assert fit.singular_values[0] > 1e3 * fit.singular_values[9] > 1e3 * 3 * plateau
        hits += int(fit.order == 10 and pole_error(fit.s, sys.s) < 0.03 and bool(fit.confident.all()))
    assert _wilson_low(hits, n_seeds) >= 0.7                        # observed 10 of 10


def test_order_rule_gap_is_the_old_rule_and_order_rule_is_checked(modal):
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=1, n_inputs=0, seed=1)
    y = sys.simulate(400, x0=np.ones(4)) + 1e-4 * np.random.default_rng(0).standard_normal((400, 1))
    stable = esprit(y, dt=DT, block_rows=10)
    gap = esprit(y, dt=DT, block_rows=10, order_rule="gap")
    assert stable.order == gap.order == 4
    assert (stable.order_rule, gap.order_rule) == ("stable", "gap")
    assert esprit(y, dt=DT, block_rows=10, order=4).order_rule == "forced"
    np.testing.assert_allclose(stable.z_all, gap.z_all, atol=1e-12)
    with pytest.raises(ParameterError, match="order_rule"):
        esprit(y, dt=DT, block_rows=10, order_rule="largest")


# ----------------------------------------------------------------------------- inputs
def test_zero_input_equals_output_only(modal):
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=2, n_inputs=1, seed=12)
    rng = np.random.default_rng(13)
    y = sys.simulate(300, x0=np.ones(4)) + 1e-3 * rng.standard_normal((300, 2))
    with_u = esprit(y, np.zeros((300, 1)), dt=DT, block_rows=10)
    without = esprit(y, dt=DT, block_rows=10)
    assert with_u.input_rank == 0
    assert without.input_rank == 0
    np.testing.assert_allclose(with_u.z_all, without.z_all, atol=1e-12)
    # Singular values come from eigenvalues of L22 L22^T: absolute accuracy ~ eps sigma_1^2 / sigma_k.
    np.testing.assert_allclose(with_u.singular_values, without.singular_values, rtol=1e-7)


def test_step_input_of_rank_one_is_projected_out(modal, pole_error):
    # u = 1 throughout: U has rank 1 (all rows equal). The steady state C x_ss is removed with it and the
    # transient C A^k (x0 - x_ss) gives the poles.
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=2, n_inputs=1, seed=14)
    u = np.ones((400, 1))
    y = sys.simulate(400, u=u)
    fit = esprit(y, u, dt=DT, block_rows=10)
    assert fit.input_rank == 1
    assert fit.order == 4
    assert pole_error(fit.s, sys.s) < 1e-8


def test_long_record_never_forms_a_k_by_k_object(modal, pole_error):
    # K = 200 000 Hankel columns: an explicit U-perp (K x K) would need 320 GB.
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=1, n_inputs=1, seed=15)
    rng = np.random.default_rng(16)
    u = rng.standard_normal((200_000, 1))
    denominator = np.poly(np.linalg.eigvals(sys.A)).real           # the poles of the test system
    y = scipy.signal.lfilter([0.0, 1.0, 0.5], denominator, u, axis=0)
    y = y + 1e-3 * np.std(y) * rng.standard_normal(y.shape)
    fit = esprit(y, u, dt=DT, block_rows=10, order=4)
    assert fit.n_columns == 200_000 - 9
    assert pole_error(fit.s, sys.s) < 1e-3


# ----------------------------------------------------------------------------- cross-check
def test_agrees_with_python_control_era_on_impulse_data(modal, pole_error):
    # The impulse response h_k = C A^(k-1) B is the free decay from x_1 = B: output-only ESPRIT and the
    # eigensystem realization algorithm of python-control must both return eig(A).
    import control
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=2, n_inputs=1, seed=17)
    ss = control.ss(sys.A, sys.B, sys.C, np.zeros((2, 1)), DT)
    resp = control.impulse_response(ss, T=np.arange(200) * DT)
    h = np.asarray(resp.outputs)[:, :, 1:]                 # (n_outputs, n_inputs, n_time), from k = 1
    era, _ = control.eigensys_realization(h, 4, dt=DT)
    era_s = np.log(control.poles(era).astype(complex)) / DT
    ours = esprit(h[:, 0, :].T, dt=DT, block_rows=10)
    assert ours.order == 4
    assert pole_error(ours.s, sys.s) < 1e-9
    assert pole_error(era_s, sys.s) < 1e-9
    assert pole_error(ours.s, era_s[era_s.imag > 0]) < 1e-9
    # With measurement noise the two estimates differ, but both stay close to the truth and to each other.
    noisy = h + 1e-2 * np.random.default_rng(18).standard_normal(h.shape)
    era_n, _ = control.eigensys_realization(noisy, 4, m=20, n=100, dt=DT)
    era_ns = np.log(control.poles(era_n).astype(complex)) / DT
    ours_n = esprit(noisy[:, 0, :].T, dt=DT, block_rows=20)
    assert ours_n.order == 4
    assert pole_error(ours_n.s, sys.s) < 2e-5          # observed 1e-6 .. 4e-6 over seeds
    assert pole_error(era_ns, sys.s) < 2e-5
    assert pole_error(ours_n.s, era_ns[era_ns.imag > 0]) < 2e-5


# ----------------------------------------------------------------------------- result object
def test_modal_fit_is_frozen_and_read_only(modal):
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=1, n_inputs=0, seed=19)
    fit = esprit(sys.simulate(200, x0=np.ones(4)), dt=DT, block_rows=10)
    assert isinstance(fit, ModalFit)
    with pytest.raises(AttributeError):
        fit.order = 3
    with pytest.raises(ValueError, match="read-only"):
        fit.z[0] = 0.0
    d = fit.to_dict()
    assert d["order"] == 4
    assert len(d["modes"]) == 2
    assert d["modes"][0]["frequency_hz"] == pytest.approx(float(fit.frequency_hz[0]))


def test_damped_frequency_is_im_s(modal):
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=1, n_inputs=0, seed=20)
    fit = esprit(sys.simulate(200, x0=np.ones(4)), dt=DT, block_rows=10)
    # omega_d = omega_n sqrt(1 - zeta^2).
    np.testing.assert_allclose(fit.damped_frequency_hz, fit.frequency_hz * np.sqrt(1 - fit.damping**2),
                               rtol=1e-12)


# ----------------------------------------------------------------------------- bad input
GOOD = np.random.default_rng(0).standard_normal((100, 1))


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"y": np.vstack([GOOD[:50], [[np.nan]], GOOD[51:]])}, DataError, "finite"),
    ({"y": np.vstack([GOOD[:50], [[np.inf]], GOOD[51:]])}, DataError, "finite"),
    ({"u": np.ones((99, 1))}, DataError, "as many samples"),
    ({"u": np.vstack([np.ones((10, 1)), [[np.nan]], np.ones((89, 1))])}, DataError, "finite"),
    ({"y": GOOD[:18]}, DataError, "at least"),
    ({"block_rows": 60}, DataError, "at least"),
    ({"order": 10}, ParameterError, "at most"),
    ({"order": 0}, ParameterError, "order"),
    ({"order": "big"}, ParameterError, "order"),
    ({"block_rows": 1}, ParameterError, "block_rows"),
    ({"dt": 0.0}, ParameterError, "dt"),
    ({"dt": float("nan")}, ParameterError, "dt"),
    ({"solver": "svd"}, ParameterError, "solver"),
    ({"max_order": 50}, ParameterError, "max_order"),
    ({"gap_ratio": 1.0}, ParameterError, "gap_ratio"),
    ({"y": np.ones((10, 10, 2))}, DataError, "shape"),
    ({"y": np.zeros((100, 1)), "order": 2}, DataError, r"output 0 \(column 0\) is constant"),
    ({"y": np.ones((100, 1)), "order": 2}, DataError, r"output 0 \(column 0\) is constant"),
    ({"y": 0.9 ** np.arange(100.0), "order": 2}, DataError, "numerical rank"),  # exact first-order data
    ({"y": "abc"}, DataError, "numeric"),
])
def test_bad_input_raises_a_value_error_naming_the_argument(kwargs, error, match):
    args = {"y": GOOD, "u": None, "dt": 0.1, "block_rows": 10, "order": "auto", "solver": "tls"}
    args.update(kwargs)
    with pytest.raises(error, match=match) as info:
        esprit(args.pop("y"), args.pop("u"), **args)
    assert isinstance(info.value, ValueError)


# ----------------------------------------------------------------------------- stabilisation diagram
def test_stabilisation_diagram_marks_the_true_modes_and_equals_the_fit_at_its_order(modal, pole_error):
    from flexarm.ident import mac, stabilisation_diagram

    sys = modal(FREQ, ZETA, dt=DT, n_outputs=3, n_inputs=1, seed=8)
    rng = np.random.default_rng(9)
    u = rng.standard_normal((600, 1))
    y = sys.simulate(600, u=u)
    y = y + 0.01 * np.std(y) * rng.standard_normal(y.shape)
    diagram = stabilisation_diagram(y, u, dt=DT, block_rows=12)
    fit = esprit(y, u, dt=DT, block_rows=12)
    assert diagram.fit.order == fit.order == 4
    assert list(diagram.orders) == list(range(1, 15))              # chosen order + 10
    row = fit.order - 1
    real = np.isfinite(diagram.frequency_hz[row])
    np.testing.assert_allclose(diagram.frequency_hz[row, real], fit.frequency_hz, rtol=1e-9)
    np.testing.assert_array_equal(diagram.stable_damping[row, real], fit.stable)
    # The true modes are stable in frequency, damping and shape from order 4 to the top.
    for i in range(3, 14):
        f = diagram.frequency_hz[i]
        for f0 in np.abs(sys.s) / (2 * np.pi):
            j = int(np.nanargmin(np.abs(f - f0)))
            assert abs(f[j] - f0) < 1e-3 * f0
            if i < 10:                                              # the top rows have no + 2 / + 4 models
                assert diagram.stable[i, j]
    # MAC: 1 for parallel shapes, 0 for orthogonal, scale-free.
    a = np.array([[1.0], [2.0j]])
    assert mac(a, 3j * a)[0] == pytest.approx(1.0)
    assert mac(a, np.array([[2.0j], [1.0]]))[0] == pytest.approx(0.0, abs=1e-15)
