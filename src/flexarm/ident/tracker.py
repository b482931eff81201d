"""Streaming ESPRIT on a sliding window: :class:`ModalTracker`.

The tracker keeps the p x p Gram matrix G = H H^T of the window's stacked block-Hankel matrix
H = [U; Y] (p = (q + m) M) and updates it by one rank-one addition (the newest Hankel column) and one
rank-one removal (the column that leaves) per sample: O(p^2) work, independent of the window length.
A fit takes the Schur complement S = G_YY - G_YU G_UU^+ G_UY = (Y U^perp)(Y U^perp)^T (eq. 9) and its
eigendecomposition, whose eigenvectors and square-rooted eigenvalues are the left singular vectors and
singular values of Y U^perp (eq. 10); from there the fit is the one of :func:`flexarm.ident.esprit`.

Accuracy against the batch QR route: forming G squares the data, so S carries an absolute error of order
eps * ||G|| * cond(U)^2 where the batch route has eps * cond(U). The input-rank rule (``input_rtol``)
bounds cond(U)^2 by 1 / input_rtol^2 = 1e10 by default; on the tests' data and the DaISy robot arm the
poles agree with the batch fit to better than 1e-9. G is recomputed exactly from the buffered window
every ``window`` samples (amortised O(p^2) per sample), so rounding errors of the rank-one updates cannot
accumulate without bound.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg.blas

from ..errors import DataError, ParameterError
from .batch import _check_window, _valid_options
from .fit import _DAMPING_TOL, _FREQ_TOL, _GAP_RATIO, _INPUT_RTOL, ModalFit
from .hankel import _positive_int
from .subspace import _fit_from_subspace, _subspace_from_gram

__all__ = ["ModalTracker"]


class ModalTracker:
    """Sliding-window ESPRIT: a fresh :class:`ModalFit` every ``every`` samples at O(p^2) cost per sample.

    Parameters
    ----------
    dt : float
        Sample time, s.
    window : int
        Window length N, samples. Must be at least ``(n_inputs + n_outputs) * block_rows + block_rows - 1``.
    block_rows : int
        Number of block rows M (>= 2).
    n_outputs : int
        Number of outputs m (>= 1).
    n_inputs : int, default 0
        Number of inputs q (0 for output-only tracking). In closed loop: the exogenous command only.
    every : int or None, default 1
        A fit is produced when the window first fills (or after ``first_fit`` samples), then every
        ``every`` samples. None: ``update`` never fits; call :meth:`fit` when a fit is wanted.
    first_fit : int, optional
        Start fitting after this many samples, while the window is still filling (the fit is then the one
        of all the samples so far). At least ``(n_inputs + n_outputs) * block_rows + block_rows - 1`` and
        at most ``window``; default ``window``. A loop that starts shortly before something happens (a
        release two seconds in) sees it without waiting for a full window.
    order, solver, max_order, gap_ratio, freq_tol, damping_tol, input_rtol, order_rule
        As in :func:`flexarm.ident.esprit`.
    stabilise : bool, default True
        Fit the two stabilisation models of each fit (``ModalFit.stable``). A loop that does not use
        ``stable`` (or ``confident``) can skip them when nothing else needs them, that is with a forced
        ``order`` or ``order_rule='gap'``: a fit then costs about a fifth less, and ``stable`` and
        ``confident`` are all False. The 'stable' order rule needs those models to choose the order, so
        with it the flags are always computed.

    Notes
    -----
    **Equal to batch.** On a window of finite samples, the fit returned after sample k equals
    ``esprit(y[k-N+1:k+1], u[k-N+1:k+1], dt=dt, block_rows=M, ...)`` with the same options, to rounding
    (see the module notes for the size of that rounding); while the window is still filling (k < N − 1,
    with ``first_fit``), it equals ``esprit(y[:k+1], ...)``.

    **Dropped samples.** A sample with a NaN or inf in ``y`` or ``u`` (a dropped sensor frame) does not
    stop the tracker: the M Hankel columns that contain it are left out of the window. Each column is a
    self-contained record of M consecutive samples, so eq. 5 (Y = Gamma X + H U) holds column by column
    and the remaining columns identify the same poles; ``ModalFit.n_columns`` says how many were used.
    While fewer than p = (q + m) M valid columns remain, no fit is produced (``update`` returns None).
    Nothing non-finite ever enters G, so the tracker recovers fully once the bad sample leaves the window.

    Examples
    --------
    >>> tracker = ModalTracker(dt=1 / 60, window=240, block_rows=20, n_outputs=3, n_inputs=1)
    >>> fit = tracker.update(np.zeros(3), np.zeros(1))   # None until the window is full
    """

    def __init__(self, *, dt: float, window: int, block_rows: int, n_outputs: int, n_inputs: int = 0,
                 every: int | None = 1, first_fit: int | None = None, order: int | str = "auto", solver: str = "tls",
                 max_order: int | None = None,
                 gap_ratio: float = _GAP_RATIO, freq_tol: float = _FREQ_TOL, damping_tol: float = _DAMPING_TOL,
                 input_rtol: float = _INPUT_RTOL, stabilise: bool = True, order_rule: str = "stable") -> None:
        (self._opts, self._window, self._m, self._q,
         self._every) = _valid_tracker(dt, window, block_rows, n_outputs, n_inputs, every, order, solver,
                                       max_order, gap_ratio, freq_tol, damping_tol, input_rtol, order_rule)
        if not isinstance(stabilise, bool):
            raise ParameterError(f"stabilise must be True or False, got {stabilise!r}")
        self._opts = dataclasses.replace(self._opts, stabilise=stabilise)
        if first_fit is None:
            first_fit = self._window
        first_fit = _positive_int(first_fit, "first_fit")
        if first_fit > self._window:
            raise ParameterError(f"first_fit must be at most the window ({self._window}), got {first_fit}")
        _check_window(first_fit, self._opts.block_rows, self._q, self._m, "first_fit", ParameterError)
        self._first_fit = first_fit
        m_rows, width = self._opts.block_rows, self._q + self._m
        self._p = width * m_rows
        self._k = self._window - m_rows + 1                 # Hankel columns in a full window
        self._ring = self._window + 1                       # the window plus the sample leaving it
        # Gram of the *interleaved* column [u_t, y_t, u_t+1, y_t+1, ...] (a contiguous slice of the buffer);
        # ``_perm`` maps it to the stacked order [U; Y] of eqs. 3-4.
        blk = np.arange(m_rows)[:, None] * width
        self._perm = np.concatenate([(blk + np.arange(self._q)).ravel(),
                                     (blk + self._q + np.arange(self._m)).ravel()])
        self.reset()

    # ------------------------------------------------------------------ public API
    @property
    def n_seen(self) -> int:
        """Number of samples received since construction or the last ``reset()``."""
        return self._t

    @property
    def latest(self) -> ModalFit | None:
        """The most recent fit, or None."""
        return self._latest

    @property
    def columns_added(self) -> int:
        """Valid Hankel columns that have entered the window since construction or ``reset()``: two fits
        with the same count saw the same data (every sample in between was dropped)."""
        return self._n_added

    @property
    def window(self) -> int:
        """Window length N, samples."""
        return self._window

    def reset(self) -> None:
        """Forget every sample: empty window, zero Gram matrix, no fit."""
        self._gram = np.zeros((self._p, self._p), order="F")   # upper triangle maintained by BLAS dsyr
        self._buf = np.zeros((2 * self._ring, self._q + self._m))
        self._col_ok = np.zeros(self._ring, dtype=bool)        # column ending at t is valid: _col_ok[t % ring]
        self._n_valid = 0
        self._n_added = 0
        self._t = 0
        self._last_bad = -(10**18)
        self._since_refresh = 0
        self._latest = None

    def update(self, y_k: np.ndarray, u_k: np.ndarray | None = None) -> ModalFit | None:
        """Take one sample (or a block of samples); return a fresh fit if one was due, else None.

        Parameters
        ----------
        y_k : array_like, shape (n_outputs,) or (n_new, n_outputs)
            The newest output sample, or a block of samples in time order. NaN/inf marks a dropped sample.
        u_k : array_like, shape (n_inputs,) or (n_new, n_inputs), optional
            The matching inputs; required when ``n_inputs > 0``, must be None otherwise.

        Returns
        -------
        ModalFit or None
            The fit of the window ending at the last due sample of this update (a block is processed as
            its samples one at a time, and only the last due fit is computed); None if no fit was due,
            the window is not yet full, too few valid columns remain, or a forced ``order`` exceeds the
            numerical rank of the window's data (a window of zeros, say).

        Raises
        ------
        DataError
            Wrong shapes, or ``y_k`` and ``u_k`` with different numbers of samples.
        """
        y_new, u_new = self._valid_update(y_k, u_k)
        n_new = y_new.shape[0]
        due = [i for i in range(n_new) if self._is_due(self._t + i)]
        last_due = due[-1] if due else -1
        fit = None
        for i in range(n_new):
            self._push(y_new[i], u_new[i] if u_new is not None else None)
            if i == last_due:
                fit = self._fit()
        return fit

    def push(self, y_k: np.ndarray, u_k: np.ndarray | None = None) -> bool:
        """Take one sample (or a block) without fitting; True if a fit is due after the last of them.

        For a loop that spreads a fit over its periods: the due fit is ``finish(prepare())``, the two halves
        called at any time before the next ``push`` (``update`` is ``push`` followed by them when due).
        Arguments as in :meth:`update`.
        """
        y_new, u_new = self._valid_update(y_k, u_k)
        for i in range(y_new.shape[0]):
            self._push(y_new[i], u_new[i] if u_new is not None else None)
        return self._is_due(self._t - 1)

    step = update
    """Alias of :meth:`update` (the ``step`` of the real-time loop protocol)."""

    def fit(self) -> ModalFit | None:
        """Fit the current window now (None before ``first_fit`` samples or with too few valid columns)."""
        return self._fit() if self._t >= self._first_fit else None


    # ------------------------------------------------------------------ internals
    def _valid_update(self, y_k, u_k) -> tuple[np.ndarray, np.ndarray | None]:
        y_new = _sample_block(y_k, self._m, "y_k")
        if self._q == 0:
            if u_k is not None:
                raise DataError("u_k: this tracker has n_inputs = 0, expected None, got an array")
            return y_new, None
        if u_k is None:
            raise DataError(f"u_k: this tracker has n_inputs = {self._q}, expected an array, got None")
        u_new = _sample_block(u_k, self._q, "u_k")
        if u_new.shape[0] != y_new.shape[0]:
            raise DataError(f"u_k: expected as many samples as y_k ({y_new.shape[0]}), got {u_new.shape[0]}")
        return y_new, u_new

    def _is_due(self, t: int) -> bool:
        """Is a fit due after sample t (0-based)?"""
        first = self._first_fit - 1
        return self._every is not None and t >= first and (t - first) % self._every == 0

    def _push(self, y_t: np.ndarray, u_t: np.ndarray | None) -> None:
        t, ring, m_rows = self._t, self._ring, self._opts.block_rows
        row = y_t if u_t is None else np.concatenate([u_t, y_t])
        if not np.isfinite(row).all():
            self._last_bad = t
        self._buf[t % ring] = row
        self._buf[t % ring + ring] = row
        # The column ending at t - K leaves the window (it needs samples t - N .. t - K).
        old = t - self._k
        if old >= m_rows - 1 and self._col_ok[old % ring]:
            self._col_ok[old % ring] = False
            self._n_valid -= 1
            scipy.linalg.blas.dsyr(-1.0, self._column(old), a=self._gram, overwrite_a=1)   # G -= h h^T
        if t >= m_rows - 1:
            ok = t - self._last_bad >= m_rows
            self._col_ok[t % ring] = ok
            if ok:
                self._n_valid += 1
                self._n_added += 1
                scipy.linalg.blas.dsyr(1.0, self._column(t), a=self._gram, overwrite_a=1)  # G += h h^T
        self._t = t + 1
        self._since_refresh += 1
        if self._since_refresh >= self._window:
            self._refresh()

    def _column(self, end: int) -> np.ndarray:
        """The interleaved Hankel column of samples end - M + 1 .. end (a view into the doubled buffer)."""
        start = (end - self._opts.block_rows + 1) % self._ring
        return self._buf[start:start + self._opts.block_rows].ravel()

    def _refresh(self) -> None:
        """Recompute G exactly from the buffered window (every ``window`` samples)."""
        self._since_refresh = 0
        last = self._t - 1
        first = max(last - self._k + 1, self._opts.block_rows - 1)
        ends = np.arange(first, last + 1)
        ends = ends[self._col_ok[ends % self._ring]]
        gram = np.zeros((self._p, self._p), order="F")
        if ends.size:
            cols = np.stack([self._column(e) for e in ends])       # (n_valid, p)
            gram[...] = cols.T @ cols                               # G = H H^T
        self._gram = gram
        self._n_valid = int(ends.size)

    def _fit(self) -> ModalFit | None:
        prepared = self.prepare()
        return None if prepared is None else self.finish(prepared)

    # ------------------------------------------------------------------ a fit in two halves
    def prepare(self) -> tuple | None:
        """First half of a fit: the subspace of the window as it is now (the eigendecompositions, about half of
        a fit; None with too few valid columns). Pass it to :meth:`finish`."""
        m_rows, q = self._opts.block_rows, self._q
        if self._n_valid < self._p:
            return None
        upper = np.triu(self._gram)
        gram = (upper + np.triu(upper, 1).T)[np.ix_(self._perm, self._perm)]
        n_u = q * m_rows
        g_yy = gram[n_u:, n_u:]
        rank = 0
        if n_u:
            lam, vec = np.linalg.eigh(gram[:n_u, :n_u])                         # G_UU = V Lambda V^T
            lam, vec = lam[::-1], vec[:, ::-1]
            sa = np.sqrt(np.clip(lam, 0.0, None))                              # singular values of U
            rank = int(np.count_nonzero(sa > self._opts.input_rtol * sa[0])) if sa[0] > 0.0 else 0
            b = gram[n_u:, :n_u] @ vec[:, :rank]                               # G_YU V_r
            s_mat = g_yy - (b / lam[:rank]) @ b.T                               # S = G_YY - G_YU G_UU^+ G_UY (eq. 9)
        else:
            s_mat = g_yy
        p_full, sv = _subspace_from_gram(s_mat)
        return p_full, sv, self._n_valid, rank

    def finish(self, prepared: tuple) -> ModalFit | None:
        """Second half of a fit: order, shift solve and modal quantities from :meth:`prepare`'s subspace (the fit
        of the window as it was then; None if a forced order exceeds its rank)."""
        p_full, sv, n_columns, rank = prepared
        try:
            fit = _fit_from_subspace(p_full, sv, m=self._m, n_columns=n_columns, input_rank=rank, opts=self._opts)
        except DataError:
            return None                  # a forced order the window cannot support (e.g. all zeros)
        self._latest = fit
        return fit


def _valid_tracker(dt, window, block_rows, n_outputs, n_inputs, every, order, solver, max_order, gap_ratio,
                   freq_tol, damping_tol, input_rtol, order_rule):
    n_outputs = _positive_int(n_outputs, "n_outputs")
    n_inputs = _positive_int(n_inputs, "n_inputs", minimum=0)
    window = _positive_int(window, "window")
    every = None if every is None else _positive_int(every, "every")
    opts = _valid_options(dt, block_rows, order, solver, max_order, gap_ratio, freq_tol, damping_tol,
                          input_rtol, n_outputs=n_outputs, order_rule=order_rule)
    _check_window(window, opts.block_rows, n_inputs, n_outputs, "window", ParameterError)
    return opts, window, n_outputs, n_inputs, every


def _sample_block(x, width: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{name}: expected a real numeric array, got {type(x).__name__}") from None
    if arr.ndim == 0 and width == 1:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1 and arr.shape[0] == width:
        arr = arr[None, :]
    elif arr.ndim == 1 and width == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise DataError(f"{name}: expected shape ({width},) or (n_new, {width}), got {arr.shape}")
    return arr
