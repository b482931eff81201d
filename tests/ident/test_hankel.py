"""Block-Hankel structure of eqs. 3-4."""

import numpy as np
import pytest

from flexarm.errors import DataError, ParameterError
from flexarm.ident import block_hankel


def test_block_hankel_entries_follow_eq3():
    # H[i*n + j, k] = x[i + k, j]: block row i, signal j, column k (eq. 3).
    rng = np.random.default_rng(0)
    x = rng.standard_normal((12, 3))
    h = block_hankel(x, 4)
    assert h.shape == (4 * 3, 12 - 4 + 1)
    for i in range(4):
        for k in range(9):
            np.testing.assert_array_equal(h[3 * i:3 * i + 3, k], x[i + k])


def test_block_hankel_of_one_signal_is_the_scalar_hankel():
    # Constant anti-diagonals: H[i, k] depends only on i + k.
    h = block_hankel(np.arange(6.0), 3)
    np.testing.assert_array_equal(h, [[0, 1, 2, 3], [1, 2, 3, 4], [2, 3, 4, 5]])


def test_block_hankel_rank_of_a_sum_of_exponentials():
    # A sum of r distinct exponentials z_i^k has a Hankel matrix of rank r (Kronecker's theorem).
    k = np.arange(50)
    x = 0.9**k + (-0.5) ** k + np.cos(0.3 * k)       # 1 + 1 + 2 exponentials
    sv = np.linalg.svd(block_hankel(x, 10), compute_uv=False)
    assert sv[3] > 1e-6 * sv[0]
    assert sv[4] < 1e-12 * sv[0]


@pytest.mark.parametrize(("x", "rows", "error"), [
    (np.ones(3), 4, DataError),
    (np.array([1.0, np.nan, 2.0, 3.0]), 2, DataError),
    (np.ones((2, 2, 2)), 1, DataError),
    (np.ones(5), 0, ParameterError),
    (np.ones(5), 2.5, ParameterError),
])
def test_block_hankel_rejects_bad_input(x, rows, error):
    with pytest.raises(error):
        block_hankel(x, rows)
