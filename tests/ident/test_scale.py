"""ESPRIT does not depend on the data's units, and a constant or an offset is not a mode."""

import numpy as np
import pytest

from flexarm.errors import DataError
from flexarm.ident import esprit, stabilisation_diagram

DT = 0.01
FREQ = [1.5, 4.0]          # Hz
ZETA = [0.01, 0.03]
SCALES = [1e-300, 1e-150, 1e-20, 1e20, 1e150, 1e300]   # data max |y| from about 1e-300 to 1e300


def _noisy_mimo(modal, seed):
    sys = modal(FREQ, ZETA, dt=DT, n_outputs=2, n_inputs=1, seed=seed)
    rng = np.random.default_rng(100 + seed)
    u = rng.standard_normal((600, 1))
    y = sys.simulate(600, u=u) + 1e-3 * rng.standard_normal((600, 2))
    return sys, y, u


@pytest.mark.parametrize("scale", SCALES)
def test_the_modes_are_the_same_for_data_of_any_scale(modal, scale):
    # Scaling y (and u) scales Y U^perp; its column space, hence Gamma's shift invariance (eq. 15), is unchanged,
    # so z, the SNR (a ratio to the noise floor) and the flags are the same; C, the singular values and the
    # floor scale with y. Before: overflow at 1e150 and underflow at 1e-150 ("no mode rises above the noise").
    for seed in range(3):
        _, y, u = _noisy_mimo(modal, seed)
        ref = esprit(y, u, dt=DT, block_rows=12)
        assert ref.confident.sum() == 2
        with np.errstate(all="raise"):
            fit = esprit(y * scale, u * scale, dt=DT, block_rows=12)
        assert fit.order == ref.order
        np.testing.assert_allclose(fit.z, ref.z, rtol=1e-9)
        np.testing.assert_allclose(fit.snr, ref.snr, rtol=1e-7)
        np.testing.assert_array_equal(fit.confident, ref.confident)
        # singular values from the Gram's eigenvalues: accurate to about sqrt(eps) sigma_1 (esprit's Notes)
        np.testing.assert_allclose(fit.singular_values, ref.singular_values * scale, rtol=1e-9,
                                   atol=1e-7 * ref.singular_values[0] * scale)
        assert fit.noise_floor == pytest.approx(ref.noise_floor * scale, rel=1e-7)
        np.testing.assert_allclose(fit.C @ fit.A @ np.linalg.pinv(fit.C), ref.C @ ref.A @ np.linalg.pinv(ref.C),
                                   rtol=1e-6, atol=1e-9)  # C A C^+ is invariant to the basis T, in y's units


@pytest.mark.parametrize("scale", [1e-300, 1e300])
def test_the_stabilisation_diagram_is_scale_invariant_too(modal, scale):
    _, y, u = _noisy_mimo(modal, 0)
    ref = stabilisation_diagram(y, u, dt=DT, block_rows=12)
    got = stabilisation_diagram(y * scale, u * scale, dt=DT, block_rows=12)
    # the stable poles are well conditioned; the over-fitted ones move with the rounding of y * scale
    np.testing.assert_array_equal(got.stable, ref.stable)
    assert ref.stable.sum() >= 2
    np.testing.assert_allclose(got.frequency_hz[ref.stable], ref.frequency_hz[ref.stable], rtol=1e-6)
    assert got.fit.noise_floor == pytest.approx(ref.fit.noise_floor * scale, rel=1e-7)


@pytest.mark.parametrize("value", [0.0, 3.0, -1e-200, 1e300])
def test_a_constant_output_is_refused_naming_it(modal, value):
    # Before: a constant was reported as a confident mode at 1e-15 Hz with SNR 1e7.
    _, y, _ = _noisy_mimo(modal, 0)
    y[:, 1] = value
    with pytest.raises(DataError, match=r"y: output 1 \(column 1\) is constant .* a constant is not a mode"):
        esprit(y, dt=DT, block_rows=12)
    with pytest.raises(DataError, match=r"output 0 \(column 0\) is constant"):
        esprit(np.full(500, value), dt=DT, block_rows=12)


def test_an_offset_is_a_pole_at_0_hz_that_is_never_confident(modal):
    # A constant offset c adds the pole z = 1 (s = 0): under one cycle per window, flagged near_dc and not
    # confident (before: a confident mode at about 1e-6 Hz). Over 5 seeds and offsets of 1 and 5 sigma: no
    # confident pole but the true modes; the offset's pole shares the subspace and costs some accuracy (0.4 %
    # at most seen) and, with an odd order, the stabilisation of a weak mode (9 of 10 modes confident seen).
    found = 0
    for seed in range(5):
        sys = modal(FREQ, ZETA, dt=DT, n_outputs=1, n_inputs=0, seed=seed)
        rng = np.random.default_rng(200 + seed)
        y = sys.simulate(800, x0=rng.standard_normal(4))[:, 0]
        y = y + 1e-3 * np.std(y) * rng.standard_normal(800)
        plain = esprit(y, dt=DT, block_rows=15)
        assert not plain.near_dc.any()
        np.testing.assert_allclose(plain.frequency_hz[plain.confident], FREQ, rtol=1e-3)
        for offset in (1.0, 5.0):
            fit = esprit(y + offset * np.std(y), dt=DT, block_rows=15)
            dc = fit.frequency_hz * 800 * DT < 1.0
            assert dc.sum() == 1 and np.array_equal(fit.near_dc, dc) and not fit.confident[dc].any()
            f = fit.frequency_hz[fit.confident]
            assert np.all(np.min(np.abs(f[:, None] / np.array(FREQ) - 1), axis=1) < 5e-3)
            found += f.size
    assert found >= 16  # of 20
