"""Block-Hankel matrices of time series (the paper's eqs. 3-4) and the data checks shared by ``flexarm.ident``."""

from __future__ import annotations

import numpy as np

from ..errors import DataError, ParameterError

__all__ = ["block_hankel"]


def block_hankel(x: np.ndarray, block_rows: int) -> np.ndarray:
    """Block-Hankel matrix of a time series, as in the paper's eqs. 3-4.

    Parameters
    ----------
    x : array_like, shape (n_samples, n_signals) or (n_samples,)
        Time series, time first. A 1-D array is one signal.
    block_rows : int
        Number of block rows M (>= 1). Block row ``i`` (0-based) holds samples ``i .. i + K - 1``.

    Returns
    -------
    numpy.ndarray, shape (block_rows * n_signals, n_samples - block_rows + 1)
        ``H[i*n + j, k] = x[i + k, j]``: column ``k`` stacks the samples ``k .. k + M - 1``, each block of
        ``n_signals`` rows being one sample. Units are those of ``x``. A new array (not a view).

    Raises
    ------
    DataError
        If ``x`` is not 1-D or 2-D, holds non-finite values, or has fewer than ``block_rows`` samples.
    ParameterError
        If ``block_rows`` is not a positive integer.

    Examples
    --------
    >>> block_hankel(np.arange(5.0), 3)
    array([[0., 1., 2.],
           [1., 2., 3.],
           [2., 3., 4.]])
    """
    x, block_rows = _valid_block_hankel(x, block_rows)
    return _stacked_hankel(x, None, block_rows)


def _valid_block_hankel(x, block_rows) -> tuple[np.ndarray, int]:
    block_rows = _positive_int(block_rows, "block_rows")
    x = _time_series(x, "x")
    if x.shape[0] < block_rows:
        raise DataError(f"x: need at least block_rows = {block_rows} samples, got {x.shape[0]}")
    return x, block_rows


def _stacked_hankel(y: np.ndarray, u: np.ndarray | None, block_rows: int) -> np.ndarray:
    """[U; Y] (eqs. 3-4) as one C-ordered ((q + m) M x K) array: row i*n + j of each block is signal j at lag i."""
    parts = [y] if u is None else [u, y]
    k = y.shape[0] - block_rows + 1
    h = np.empty((sum(x.shape[1] for x in parts) * block_rows, k))
    row = 0
    for x in parts:
        n = x.shape[1] * block_rows
        # sliding_window_view(x, K, axis=0)[i, j, k] = x[i + k, j]  ->  row i*n_signals + j
        h[row:row + n] = np.lib.stride_tricks.sliding_window_view(x, k, axis=0).reshape(n, k)
        row += n
    return h


def _positive_int(value, name: str, *, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ParameterError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ParameterError(f"{name}: expected an integer >= {minimum}, got {value}")
    return int(value)


def _positive_float(value, name: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a positive finite number, got {value!r}") from None
    if not np.isfinite(out) or out <= 0.0:
        raise ParameterError(f"{name}: expected a positive finite number, got {value!r}")
    return out


def _time_series(x, name: str, *, allow_nonfinite: bool = False) -> np.ndarray:
    """A float64 (n_samples, n_signals) copy-free view of ``x``, checked for shape and finiteness."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{name}: expected a real numeric array, got {type(x).__name__}") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise DataError(f"{name}: expected shape (n_samples, n_signals) or (n_samples,), got {arr.shape}")
    if arr.shape[1] == 0:
        raise DataError(f"{name}: expected at least one signal (column), got shape {arr.shape}")
    if not allow_nonfinite and not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise DataError(f"{name}: expected finite samples, got {arr[bad[0], bad[1]]} at sample {bad[0]}, "
                        f"signal {bad[1]} ({int(np.count_nonzero(~np.isfinite(arr)))} non-finite values)")
    return arr
