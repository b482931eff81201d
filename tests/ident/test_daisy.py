"""Real data (tests/data/daisy): robot arm, steel subframe, CD player arm, against the README's cross-checked values."""

import numpy as np
import pytest

from flexarm.ident import esprit

# README: f/fs = 0.05824 +- 0.00002 and 0.12672 +- 0.00002; zeta = 0.26-0.28 % and 0.45-0.46 %.
F_REF = np.array([0.05824, 0.12672])
ZETA_RANGE = np.array([[0.0026, 0.0028], [0.0045, 0.0046]])


@pytest.mark.parametrize("solver", ["tls", "ls"])
@pytest.mark.parametrize("block_rows", [10, 20, 30, 40])
def test_robot_arm_order_four_and_the_two_modes(robot_arm, block_rows, solver):
    u, y = robot_arm
    fit = esprit(y, u, dt=1.0, block_rows=block_rows, solver=solver)   # dt = 1: frequencies come out as f/fs
    assert fit.order == 4
    assert fit.n_modes == 2
    assert fit.confident.all()
    # f/fs within 1e-3 relative; damping within +-0.1 % (absolute) of the published range.
    np.testing.assert_allclose(fit.frequency_hz, F_REF, rtol=1e-3)
    assert np.all(fit.damping >= ZETA_RANGE[:, 0] - 0.001)
    assert np.all(fit.damping <= ZETA_RANGE[:, 1] + 0.001)


def test_robot_arm_singular_value_drop_after_four(robot_arm):
    # README: "the singular values drop by a factor of about 57 after n = 4 (10 block rows)".
    u, y = robot_arm
    sv = esprit(y, u, dt=1.0, block_rows=10).singular_values
    assert sv[3] / sv[4] == pytest.approx(57, rel=0.05)
    assert sv[3] / sv[4] == np.max(sv[:-1] / sv[1:])


@pytest.mark.parametrize("order", [6, 8, 10])
def test_robot_arm_overfitted_poles_are_not_confident(robot_arm, order):
    # Over-fitting the real data adds near-duplicates with tiny or negative damping (identification.md);
    # they must fail the stabilisation check while the two real modes pass it.
    u, y = robot_arm
    fit = esprit(y, u, dt=1.0, block_rows=20, order=order)
    real = np.min(np.abs(fit.frequency_hz[:, None] - F_REF[None, :]) / F_REF, axis=1) < 1e-3
    assert real.sum() == 2
    assert fit.confident[real].all()
    assert fit.n_modes > 2
    assert not fit.confident[~real].any()


def test_robot_arm_input_is_nearly_rank_deficient_and_handled(robot_arm):
    # identification.md: sigma_min / sigma_max of the input Hankel is about 1e-6 on this data set. Directions
    # below input_rtol are not projected out; keeping all of them (input_rtol tiny) gives the same modes.
    u, y = robot_arm
    from flexarm.ident import block_hankel

    sv_u = np.linalg.svd(block_hankel(u, 20), compute_uv=False)
    assert 1e-7 < sv_u[-1] / sv_u[0] < 1e-5
    default = esprit(y, u, dt=1.0, block_rows=20)
    full = esprit(y, u, dt=1.0, block_rows=20, input_rtol=1e-12)
    assert default.input_rank < 20
    assert full.input_rank == 20
    np.testing.assert_allclose(default.frequency_hz, full.frequency_hz, rtol=1e-4)
    np.testing.assert_allclose(default.damping, full.damping, atol=2e-5)


# ----------------------------------------------------------------------------- DaISy 96-013 steel subframe
# tests/data/daisy/README.md: the 14 modes cross-validated by four ESPRIT fits and the peaks of the H1
# frequency-response matrix's first singular value; (f_min, f_max) Hz, (zeta_min, zeta_max).
SUBFRAME = np.array([
    (62.21, 62.25, 0.0065, 0.0071), (119.00, 119.02, 0.0017, 0.0018), (154.65, 154.67, 0.0007, 0.0008),
    (156.46, 156.51, 0.0020, 0.0030), (192.47, 192.49, 0.0026, 0.0027), (214.97, 215.00, 0.0012, 0.0014),
    (229.42, 229.45, 0.0016, 0.0016), (239.31, 239.36, 0.0026, 0.0026), (286.70, 286.74, 0.0019, 0.0022),
    (321.13, 321.14, 0.0015, 0.0015), (333.95, 333.95, 0.0016, 0.0016), (352.17, 352.21, 0.0022, 0.0025),
    (398.07, 398.11, 0.0015, 0.0015), (417.46, 417.48, 0.0011, 0.0011),
])


@pytest.fixture
def one_blas_thread():
    # The subframe's QR (8514 x 300) is where BLAS threads fight over a busy 2-core machine (10x slower).
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        yield


@pytest.mark.parametrize("solver", ["tls", "ls"])
@pytest.mark.parametrize("block_rows", [8, 10])
def test_subframe_modes_cross_validated(subframe, one_blas_thread, block_rows, solver):
    u, y = subframe
    assert u.shape == (8523, 2) and y.shape == (8523, 28)
    fit = esprit(y, u, dt=1 / 1024, block_rows=block_rows, solver=solver)
    # No gap in the singular values: the order is where they meet the noise floor, every one above it.
    assert fit.order == fit.n_significant
    assert np.max(fit.singular_values[:-1] / fit.singular_values[1:]) < 10
    for f_lo, f_hi, z_lo, z_hi in SUBFRAME:
        i = int(np.argmin(np.abs(fit.frequency_hz - 0.5 * (f_lo + f_hi))))
        # Within the four fits' spread, widened by 0.02 Hz and 0.01 % of damping (the rounding of the table).
        assert f_lo - 0.02 <= fit.frequency_hz[i] <= f_hi + 0.02
        assert z_lo - 1e-4 <= fit.damping[i] <= z_hi + 1e-4
        assert fit.confident[i]


# ----------------------------------------------------------------------------- DaISy CD player arm
@pytest.mark.parametrize("solver", ["tls", "ls"])
@pytest.mark.parametrize("block_rows", [15, 20, 25, 30])
def test_cd_player_arm_mode_cross_validated(cd_player, block_rows, solver):
    # README: f/fs = 0.257 +- 0.002, zeta 2-3.3 % (ESPRIT, the paper route, SIPPY MOESP and N4SID, nfoursid).
    u, y = cd_player
    fit = esprit(y, u, dt=1.0, block_rows=block_rows, solver=solver)
    hit = fit.confident & (np.abs(fit.frequency_hz - 0.257) <= 0.002)
    assert hit.sum() == 1
    assert 0.02 <= fit.damping[hit][0] <= 0.033
