"""Real data: DaISy 96-009 flexible robot arm, against the cross-validated values of ../shared/data/daisy/README.md."""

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
