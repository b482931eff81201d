"""ModalTracker: the same answer as batch ESPRIT on the same window, dropped frames, reset, bad input."""

import numpy as np
import pytest
import scipy.linalg

from flexarm.errors import DataError, ParameterError
from flexarm.ident import ModalTracker, esprit
from flexarm.ident import batch as batch_mod
from flexarm.ident.hankel import _stacked_hankel

DT = 0.01
FREQ = [1.5, 4.0]
ZETA = [0.01, 0.03]


def _data(modal, *, n, n_outputs, n_inputs, noise, seed):
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=n_outputs, n_inputs=n_inputs, seed=seed)
    rng = np.random.default_rng(seed + 1)
    u = rng.standard_normal((n, n_inputs)) if n_inputs else None
    y = sys.simulate(n, u=u, x0=None if n_inputs else np.ones(4))
    return sys, y + noise * np.std(y) * rng.standard_normal(y.shape), u


def _assert_same_fit(a, b, *, z_tol=1e-10):
    assert a.order == b.order
    assert a.input_rank == b.input_rank
    assert a.n_columns == b.n_columns
    np.testing.assert_allclose(a.z_all, b.z_all, atol=z_tol)
    np.testing.assert_array_equal(a.confident, b.confident)
    np.testing.assert_array_equal(a.stable, b.stable)
    big = b.singular_values > b.noise_floor
    np.testing.assert_allclose(a.singular_values[big], b.singular_values[big], rtol=1e-8)
    assert a.noise_floor == pytest.approx(b.noise_floor, rel=1e-6)


@pytest.mark.parametrize(("n_outputs", "n_inputs", "every"), [(3, 1, 7), (1, 0, 5), (2, 2, 11)])
def test_every_fit_equals_batch_esprit_on_the_same_window(modal, n_outputs, n_inputs, every):
    window, rows = 240, 10
    _, y, u = _data(modal, n=900, n_outputs=n_outputs, n_inputs=n_inputs, noise=1e-3, seed=1)
    tracker = ModalTracker(dt=DT, window=window, block_rows=rows, n_outputs=n_outputs, n_inputs=n_inputs,
                           every=every)
    n_fits = 0
    for k in range(900):
        fit = tracker.update(y[k], None if u is None else u[k])
        due = k >= window - 1 and (k - window + 1) % every == 0
        assert (fit is not None) == due
        if fit is None:
            continue
        sl = slice(k - window + 1, k + 1)
        ref = esprit(y[sl], None if u is None else u[sl], dt=DT, block_rows=rows)
        _assert_same_fit(fit, ref)
        n_fits += 1
    assert n_fits == (900 - window) // every + 1
    assert tracker.latest is not None


def test_first_fit_fits_the_growing_window_before_it_fills(modal):
    # With first_fit the tracker fits from sample first_fit on; until the window fills, the fit is the
    # batch fit of every sample so far, and from then on the sliding window's.
    window, rows, first = 240, 10, 60
    _, y, u = _data(modal, n=400, n_outputs=3, n_inputs=1, noise=1e-3, seed=4)
    tracker = ModalTracker(dt=DT, window=window, block_rows=rows, n_outputs=3, n_inputs=1, every=9,
                           first_fit=first)
    assert tracker.fit() is None
    checked = 0
    for k in range(400):
        fit = tracker.update(y[k], u[k])
        due = k >= first - 1 and (k - first + 1) % 9 == 0
        assert (fit is not None) == due
        if fit is not None and k in (first - 1, first + 8, window - 1 + 3, 399 - 7):
            sl = slice(max(0, k - window + 1), k + 1)
            _assert_same_fit(fit, esprit(y[sl], u[sl], dt=DT, block_rows=rows))
            checked += 1
    assert checked >= 3
    # every=None: update never fits, fit() does on demand (the same fit).
    lazy = ModalTracker(dt=DT, window=window, block_rows=rows, n_outputs=3, n_inputs=1, every=None,
                        first_fit=first)
    assert all(lazy.update(y[k], u[k]) is None for k in range(400))
    _assert_same_fit(lazy.fit(), esprit(y[400 - window:], u[400 - window:], dt=DT, block_rows=rows))
    with pytest.raises(ParameterError, match="first_fit"):
        ModalTracker(dt=DT, window=window, block_rows=rows, n_outputs=3, n_inputs=1, first_fit=window + 1)
    with pytest.raises(ParameterError, match="first_fit"):
        ModalTracker(dt=DT, window=window, block_rows=rows, n_outputs=3, n_inputs=1, first_fit=20)


@pytest.mark.parametrize("order", ["auto", 4])
def test_stabilise_false_gives_the_same_poles_without_the_stabilisation_flags(modal, order):
    # Without the stabilisation models (the 'gap' rule, or a forced order) the poles are the same and the
    # flags all False; the 'stable' rule needs those models to choose the order, so it always has them.
    window, rows = 240, 10
    _, y, u = _data(modal, n=300, n_outputs=3, n_inputs=1, noise=1e-3, seed=6)
    kw = {"dt": DT, "window": window, "block_rows": rows, "n_outputs": 3, "n_inputs": 1, "order": order,
          "order_rule": "gap"}
    full = ModalTracker(**kw)
    lean = ModalTracker(**kw, stabilise=False)
    a, b = full.update(y, u), lean.update(y, u)
    np.testing.assert_array_equal(a.z, b.z)
    np.testing.assert_array_equal(a.snr, b.snr)
    assert a.stable.any() and not b.stable.any() and not b.confident.any()
    if order == "auto":
        kw["order_rule"] = "stable"
        c = ModalTracker(**kw, stabilise=False).update(y, u)
        np.testing.assert_allclose(c.z, a.z, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(c.stable, a.stable)
    with pytest.raises(ParameterError, match="stabilise"):
        ModalTracker(dt=DT, window=window, block_rows=rows, n_outputs=3, stabilise="no")


def test_a_fit_in_two_halves_is_the_fit_of_the_due_window_finished_later(modal):
    # push() takes a sample and says whether a fit is due; prepare() then holds the due window's subspace and
    # finish(), called after one more sample has arrived, returns the fit of that window: equal to batch
    # ESPRIT on it, at the samples where update() fits.
    window, rows, every = 240, 10, 7
    _, y, u = _data(modal, n=400, n_outputs=3, n_inputs=1, noise=1e-3, seed=8)
    whole = ModalTracker(dt=DT, window=window, block_rows=rows, n_outputs=3, n_inputs=1, every=every)
    halves = ModalTracker(dt=DT, window=window, block_rows=rows, n_outputs=3, n_inputs=1, every=every)
    n_fits, prepared, due_at = 0, None, None
    for k in range(400):
        ref = whole.update(y[k], u[k])
        due = halves.push(y[k], u[k])
        if prepared is not None:  # one sample later: finish the prepared half
            fit = halves.finish(prepared)
            _assert_same_fit(fit, esprit(y[due_at - window + 1:due_at + 1], u[due_at - window + 1:due_at + 1],
                                         dt=DT, block_rows=rows))
            n_fits, prepared = n_fits + 1, None
        assert due == (ref is not None)
        if due:
            prepared, due_at = halves.prepare(), k
    assert n_fits == (399 - window) // every + 1


def test_tracker_equals_batch_on_the_robot_arm(robot_arm):
    # Ill-conditioned input Hankel (sigma_min / sigma_max ~ 1e-6): the Gram route is at its weakest here.
    u, y = robot_arm
    window, rows = 400, 20
    tracker = ModalTracker(dt=1.0, window=window, block_rows=rows, n_outputs=1, n_inputs=1, every=61)
    for k in range(1024):
        fit = tracker.update(y[k], u[k:k + 1])
        if fit is not None:
            ref = esprit(y[k - window + 1:k + 1], u[k - window + 1:k + 1], dt=1.0, block_rows=rows)
            assert fit.order == ref.order
            assert fit.input_rank == ref.input_rank
            np.testing.assert_allclose(fit.z_all, ref.z_all, atol=1e-9)
            np.testing.assert_allclose(fit.singular_values[:4], ref.singular_values[:4], rtol=1e-7)


def test_a_block_update_equals_sample_by_sample(modal):
    _, y, u = _data(modal, n=700, n_outputs=3, n_inputs=1, noise=1e-3, seed=2)
    one = ModalTracker(dt=DT, window=240, block_rows=10, n_outputs=3, n_inputs=1, every=20)
    many = ModalTracker(dt=DT, window=240, block_rows=10, n_outputs=3, n_inputs=1, every=20)
    last = None
    for k in range(0, 700, 50):
        for j in range(k, min(k + 50, 700)):
            f = one.update(y[j], u[j])
            last = f if f is not None else last
        block_fit = many.update(y[k:k + 50], u[k:k + 50])
        if block_fit is None:
            assert k + 50 < 240
        else:
            _assert_same_fit(block_fit, last, z_tol=1e-12)
            last = None


def test_reset_forgets_everything(modal):
    _, y, u = _data(modal, n=600, n_outputs=2, n_inputs=1, noise=1e-3, seed=3)
    used = ModalTracker(dt=DT, window=240, block_rows=10, n_outputs=2, n_inputs=1, every=1000)
    used.update(y[:400] * 100.0, u[:400])
    used.reset()
    assert used.n_seen == 0
    assert used.latest is None
    assert used.fit() is None
    fresh = ModalTracker(dt=DT, window=240, block_rows=10, n_outputs=2, n_inputs=1, every=1000)
    a = used.update(y[:240], u[:240])
    b = fresh.update(y[:240], u[:240])
    _assert_same_fit(a, b, z_tol=1e-12)


def test_gram_stays_exact_after_a_huge_transient_leaves(modal):
    # A 1e6 spike enters and leaves the window; rank-one removal leaves a rounding residue of order
    # eps * 1e12, which the periodic exact recomputation clears. After two windows the fits equal batch.
    _, y, u = _data(modal, n=1400, n_outputs=3, n_inputs=1, noise=1e-3, seed=4)
    y = y.copy()
    y[300] += 1e6
    tracker = ModalTracker(dt=DT, window=240, block_rows=10, n_outputs=3, n_inputs=1, every=10)
    for k in range(1400):
        fit = tracker.update(y[k], u[k])
        if fit is not None and k >= 300 + 2 * 240:
            ref = esprit(y[k - 239:k + 1], u[k - 239:k + 1], dt=DT, block_rows=10)
            _assert_same_fit(fit, ref)


# ----------------------------------------------------------------------------- dropped frames
def _fit_on_valid_columns(y, u, rows):
    """The batch route on the window's Hankel with every column that holds a non-finite sample removed."""
    h = _stacked_hankel(y, u, rows)
    h = np.ascontiguousarray(h[:, np.isfinite(h).all(axis=0)])
    r = scipy.linalg.qr(h.T, mode="r")[0]
    q = u.shape[1]
    z_mat, rank = batch_mod._projected_factor(r, q * rows, batch_mod._INPUT_RTOL)
    opts = batch_mod._valid_options(DT, rows, "auto", "tls", None, batch_mod._GAP_RATIO, batch_mod._FREQ_TOL,
                                    batch_mod._DAMPING_TOL, batch_mod._INPUT_RTOL, n_outputs=y.shape[1])
    return batch_mod._fit_from_gram(z_mat @ z_mat.T, m=y.shape[1], n_columns=h.shape[1], input_rank=rank,
                                    opts=opts)


def test_a_dropped_frame_removes_its_columns_and_the_fits_go_on(modal, pole_error):
    sys, y, u = _data(modal, n=800, n_outputs=3, n_inputs=1, noise=1e-3, seed=5)
    y = y.copy()
    y[400, 1] = np.nan                      # one vision frame lost
    window, rows = 240, 10
    tracker = ModalTracker(dt=DT, window=window, block_rows=rows, n_outputs=3, n_inputs=1, every=9)
    for k in range(800):
        fit = tracker.update(y[k], u[k])
        if fit is None:
            continue
        sl = slice(k - window + 1, k + 1)
        if sl.start <= 400 <= k:
            # Eq. 5 holds column by column: the fit uses the K - M columns without the lost sample.
            n_bad = min(k, 400 + rows - 1) - max(sl.start + rows - 1, 400) + 1
            assert fit.n_columns == window - rows + 1 - n_bad
            _assert_same_fit(fit, _fit_on_valid_columns(y[sl], u[sl], rows))
            assert pole_error(fit.s[fit.confident], sys.s) < 1e-2
        else:
            _assert_same_fit(fit, esprit(y[sl], u[sl], dt=DT, block_rows=rows))


def test_batch_esprit_refuses_the_dropped_frame(modal):
    _, y, u = _data(modal, n=300, n_outputs=3, n_inputs=1, noise=1e-3, seed=6)
    y = y.copy()
    y[100, 0] = np.nan
    with pytest.raises(DataError, match="finite"):
        esprit(y, u, dt=DT, block_rows=10)


def test_dropped_frames_in_white_noise_never_give_a_confident_mode():
    # A real-time loop must run through dropouts without false detections.
    rng = np.random.default_rng(7)
    y = rng.standard_normal((3000, 3))
    y[rng.random(3000) < 0.02] = np.nan          # 2 % of frames lost
    tracker = ModalTracker(dt=DT, window=240, block_rows=20, n_outputs=3, every=15)
    n_fits = 0
    for k in range(3000):
        fit = tracker.update(y[k])
        if fit is not None:
            n_fits += 1
            assert not fit.confident.any()
    assert n_fits > 100


def test_too_many_dropped_frames_give_no_fit():
    # Fewer than p = m M valid columns: nothing is identifiable, update returns None (and never raises).
    y = np.random.default_rng(8).standard_normal((400, 1))
    y[::5] = np.nan                                  # every column of 10 samples holds a NaN
    tracker = ModalTracker(dt=DT, window=100, block_rows=10, n_outputs=1)
    assert all(tracker.update(v) is None for v in y)
    assert tracker.fit() is None


def test_a_window_of_zeros_with_a_forced_order_gives_no_fit_instead_of_an_error():
    # Before the sensors come alive: nothing to identify, and the loop must not crash.
    tracker = ModalTracker(dt=DT, window=50, block_rows=5, n_outputs=1, order=2)
    assert all(tracker.update(v) is None for v in np.zeros(80))
    auto = ModalTracker(dt=DT, window=50, block_rows=5, n_outputs=1)
    fits = [auto.update(v) for v in np.zeros(80)]
    assert all(f.order == 0 for f in fits[49:])


# ----------------------------------------------------------------------------- API
def test_step_is_update_and_scalars_are_accepted():
    tracker = ModalTracker(dt=DT, window=30, block_rows=5, n_outputs=1, n_inputs=1)
    assert tracker.step(0.5, 1.0) is None
    assert tracker.n_seen == 1
    assert tracker.window == 30


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"window": 20}, "window"),
    ({"block_rows": 1}, "block_rows"),
    ({"n_outputs": 0}, "n_outputs"),
    ({"n_inputs": -1}, "n_inputs"),
    ({"every": 0}, "every"),
    ({"order": 58}, "order"),
    ({"dt": -1.0}, "dt"),
])
def test_bad_tracker_arguments(kwargs, match):
    args = {"dt": DT, "window": 240, "block_rows": 20, "n_outputs": 3, "n_inputs": 1}
    args.update(kwargs)
    with pytest.raises(ParameterError, match=match):
        ModalTracker(**args)


def test_bad_samples():
    tracker = ModalTracker(dt=DT, window=240, block_rows=20, n_outputs=3, n_inputs=1)
    with pytest.raises(DataError, match="y_k"):
        tracker.update(np.zeros(2), np.zeros(1))
    with pytest.raises(DataError, match="u_k"):
        tracker.update(np.zeros(3))
    with pytest.raises(DataError, match="u_k"):
        tracker.update(np.zeros((5, 3)), np.zeros((4, 1)))
    output_only = ModalTracker(dt=DT, window=240, block_rows=20, n_outputs=3)
    with pytest.raises(DataError, match="u_k"):
        output_only.update(np.zeros(3), np.zeros(1))
    assert tracker.n_seen == 0
