"""Batch ESPRIT eigenvalue identification (the paper's Appendix A), computed by the LQ route.

The paper (eqs. 3-15) forms the block-Hankel matrices Y (mM x K) and U (qM x K), projects Y onto the
orthogonal complement of the row space of U (eq. 9), takes the SVD of Y U^perp (eq. 10), keeps the first n
left singular vectors P_s = Gamma T (eq. 11; the paper misprints it as A-bar T) and solves the shift
equation P_s1 A ~ P_s2 (eq. 15) on *block* rows (eqs. 13-14 drop a block of m rows, one per output).

Here U^perp (a K x K object) is never formed: the QR factorisation of the transposed stacked Hankel
[U; Y]^T = Q R gives H = L Q^T with L = R^T lower triangular, and Y U^perp = L22 Q2^T, so the column space
and the singular values of Y U^perp are those of the small (mM x mM) block L22 (identification.md).
The batch fit and the streaming tracker then share one code path, from S = (Y U^perp)(Y U^perp)^T on.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg.lapack

from ..errors import DataError, ParameterError
from .fit import _DAMPING_TOL, _FREQ_TOL, _GAP_RATIO, _INPUT_RTOL, _ORDER_RULES, _SOLVERS, ModalFit, _Options
from .hankel import _positive_float, _positive_int, _stacked_hankel, _time_series
from .subspace import _fit_from_subspace, _subspace_from_gram

__all__ = ["ModalFit", "esprit"]


def esprit(y: np.ndarray, u: np.ndarray | None = None, *, dt: float, block_rows: int,
           order: int | str = "auto", solver: str = "tls", max_order: int | None = None,
           gap_ratio: float = _GAP_RATIO, freq_tol: float = _FREQ_TOL, damping_tol: float = _DAMPING_TOL,
           input_rtol: float = _INPUT_RTOL, order_rule: str = "stable") -> ModalFit:
    """Identify the eigenvalues of a linear system from one window of data (ESPRIT, Appendix A).

    Parameters
    ----------
    y : array_like, shape (n_samples, n_outputs) or (n_samples,)
        Measured outputs, time first. Outputs should have comparable noise levels (scale them if not).
    u : array_like, shape (n_samples, n_inputs) or (n_samples,), optional
        Measured inputs. ``None`` (default) for output-only data (free decay). In closed loop pass the
        exogenous command, never the actuator signal (identification.md).
    dt : float
        Sample time, s (> 0).
    block_rows : int
        Number of block rows M of the Hankel matrices (eqs. 3-4), >= 2. The window must hold at least
        ``(n_inputs + n_outputs) * M + M - 1`` samples.
    order : int or 'auto', default 'auto'
        Model order n, ``1 <= n <= (M - 1) * n_outputs``; ``'auto'`` applies the rule of the Notes.
    solver : {'tls', 'ls'}, default 'tls'
        Total or ordinary least squares for the shift equation P_s1 A = P_s2 (eq. 15).
    max_order : int, optional
        Upper bound on the automatic order (default ``(M - 1) * n_outputs``).
    gap_ratio : float, default 10
        A drop sigma_k / sigma_{k+1} at least this large is a "large drop" (step 2 of the Notes).
    freq_tol : float, default 0.01
        Relative frequency tolerance of the stabilisation check.
    damping_tol : float, default 0.01
        Absolute damping-ratio tolerance of the stabilisation check.
    input_rtol : float, default 1e-5
        Input-Hankel directions whose singular value is below ``input_rtol`` times the largest carry no
        usable excitation (they sit below 16-bit quantisation) and are not projected out.
    order_rule : {'stable', 'gap'}, default 'stable'
        The automatic order rule (Notes, step 3): keep every stable mode above the noise floor, or stop at
        the last large drop of the singular values (the earlier rule).

    Returns
    -------
    ModalFit
        Modes sorted by frequency, with their flags, the identified (A, C) and the singular values.

    Raises
    ------
    DataError
        Non-finite samples, a constant output (zero variance: not a mode), ``y`` and ``u`` of different
        lengths, a window too short for ``block_rows``, or a forced ``order`` above the numerical rank of
        Y U^perp (exact data of lower order).
    ParameterError
        Bad ``dt``, ``block_rows``, ``solver``, ``order_rule``, tolerances, or an ``order`` above
        ``(M - 1) * n_outputs``.

    Notes
    -----
    **Scale.** The data are scaled by a power of two before the Hankel matrices (``y`` and ``u`` each by one
    factor that brings its largest magnitude into [0.5, 1)), which is exact; the fit's C, singular values and
    noise floor are scaled back. So the fit does not depend on the data's units: ``y`` times 1e150 or
    1e-150 gives the same modes, with no overflow or underflow.

    **Computation** (identification.md, "fast and right"): QR of the (K x (q+m)M) transposed stacked Hankel
    [U; Y]^T, R only; L = R^T; the singular values and left singular vectors of Y U^perp are those of L22
    (eqs. 9-10), obtained as the eigenpairs of the small mM x mM matrix L22 L22^T (singular values
    accurate to about sqrt(eps) sigma_1). If U is numerically rank deficient (directions below
    ``input_rtol``), only its significant row space is projected out: L22 is widened by L21 V_perp.
    No K x K object is formed.

    **Order rule** (``order='auto'``):

    1. *Noise floor.* The singular values of a white-noise (mM x K') matrix follow the Marchenko-Pastur law;
       the threshold is tau = omega(beta) * median(sigma) with beta = mM / K' and
       omega(beta) = 0.56 beta^3 - 0.95 beta^2 + 1.82 beta + 1.43 (Gavish & Donoho, IEEE TIT 60(8), 2014),
       K' = K - rank(U); tau is at least 1e-7 sigma_1 (below that is rounding). n_sig = the number of
       sigma_k above tau (capped at ``max_order``). The median is a valid noise estimate while n < mM / 2.
       n_sig = 0 gives order 0: nothing but noise, no modes.
    2. *Drop.* n_gap = the largest k <= n_sig whose drop sigma_k / sigma_{k+1} is at least ``gap_ratio``
       (the paper's "large drop"), or n_sig if there is none.
    3. *Order* (``order_rule='stable'``, the default). Every candidate order k = n_gap .. n_sig is fitted,
       with its stabilisation models (step 4); the order is the candidate whose model holds the most modes
       that are stable and decaying (damping > 0); ties go to the largest drop sigma_k / sigma_{k+1}. So a
       mode that stands above the noise floor and persists across orders is kept even below a larger,
       earlier drop (a heavily damped mode a few times above a flat noise plateau), while over-fitted poles,
       which wander from order to order or have zero or negative damping, add nothing. Orders below the
       last big drop are not candidates: they would discard directions that stand ``gap_ratio`` above the
       rest. (On the DaISy robot arm the coloured residual puts n_sig at 9 of 20 with 20 block rows; the
       rule gives 4 with 10 to 40 block rows and both solvers.) ``order_rule='gap'``: the order is n_gap
       (the earlier rule).
    4. *Stabilisation.* Every pole of the order-n model is looked for in the models of orders n + 2 and
       n + 4 fitted to the same subspace (a stabilisation diagram). The n + 2 model is used when
       n + 2 <= (M - 1) m, the n + 4 model when its shift equation is over-determined, (M - 1) m >= 2 (n + 4).
       A pole is ``stable`` if every model used, and at least one, holds its own match: the mutual nearest
       pole, within ``freq_tol`` (relative) in frequency and ``damping_tol`` (absolute) in damping. Mutual,
       so that a spurious near-duplicate of a mode cannot pass for the mode's continuation. The check
       models are TLS solutions whatever ``solver`` (least squares biases the damping of over-fitted poles
       upwards); all the orders of a fit are solved together in a few batched LAPACK calls.
    5. ``confident = stable & snr >= 1 & ~near_nyquist & ~near_dc``.

    With a forced ``order`` steps 1-3 are skipped; the flags are computed the same way.

    References
    ----------
    Roy & Kailath, IEEE TASSP 37(7), 1989; Verhaegen & Dewilde, IJC 56(5), 1992.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> k = np.arange(400)
    >>> y = np.exp(-0.002 * k) * np.cos(0.3 * k) + 1e-3 * rng.standard_normal(400)
    >>> fit = esprit(y, dt=0.01, block_rows=10)
    >>> fit.order, round(float(fit.frequency_hz[0]), 3), bool(fit.confident[0])
    (2, 4.775, True)
    """
    y, u, opts = _valid_esprit(y, u, dt, block_rows, order, solver, max_order, gap_ratio, freq_tol,
                               damping_tol, input_rtol, order_rule)
    y, exponent = _unit_scaled(y)
    u = None if u is None else _unit_scaled(u)[0]
    s_mat, n_columns, input_rank = _projected_gram(y, u, opts)
    fit = _fit_from_gram(s_mat, m=y.shape[1], n_columns=n_columns, input_rank=input_rank, opts=opts)
    return _rescaled(fit, exponent)


def _unit_scaled(x: np.ndarray) -> tuple[np.ndarray, int]:
    """``x`` times 2**-e, with e the binary exponent of max|x| (so max|x| 2**-e is in [0.5, 1)), and e.

    A power of two is exact in every floating-point operation (squares, sums and square roots of the QR and
    of the eigenproblem scale by 4**-e and back), so the fit of the scaled data is the fit of ``x`` itself,
    to the last bit where ``x`` neither overflows nor underflows, and it neither overflows nor underflows
    for any finite ``x``: ESPRIT is scale-invariant over the whole float64 range. One factor for all the
    channels keeps their relative weighting (``esprit``'s note on comparable noise levels). U needs no
    rescaling afterwards: only its row space (and its singular values relative to the largest) are used.
    """
    _, exponent = np.frexp(np.max(np.abs(x)))
    return np.ldexp(x, -int(exponent)), int(exponent)


def _rescaled(fit: ModalFit, exponent: int) -> ModalFit:
    """``fit`` of data scaled by 2**-exponent, in the units of the data: C, the singular values and the noise
    floor times 2**exponent (the poles, SNRs, normalised mode shapes and flags are scale-free)."""
    if exponent == 0:
        return fit
    return dataclasses.replace(fit, C=np.ldexp(fit.C, exponent),
                               singular_values=np.ldexp(fit.singular_values, exponent),
                               noise_floor=float(np.ldexp(fit.noise_floor, exponent)))


def _projected_gram(y: np.ndarray, u: np.ndarray | None, opts) -> tuple[np.ndarray, int, int]:
    """S = (Y U^perp)(Y U^perp)^T (mM x mM) by the LQ route, the number of Hankel columns and rank(U)."""
    q = 0 if u is None else u.shape[1]
    m_rows = opts.block_rows
    h = _stacked_hankel(y, u, m_rows)                      # [U; Y], shape ((q + m) M, K): eqs. 3-4
    p = h.shape[0]
    # QR of H^T (Fortran-ordered view of H, overwritten): H^T = Q R, so H = L Q^T with L = R^T (the LQ of H).
    qr = scipy.linalg.lapack.dgeqrf(h.T, overwrite_a=1)[0]
    r = np.triu(qr[:p])
    z_mat, input_rank = _projected_factor(r, q * m_rows, opts.input_rtol)
    return z_mat @ z_mat.T, h.shape[1], input_rank


def _valid_esprit(y, u, dt, block_rows, order, solver, max_order, gap_ratio, freq_tol, damping_tol,
                  input_rtol, order_rule) -> tuple[np.ndarray, np.ndarray | None, _Options]:
    y = _time_series(y, "y")
    flat = np.flatnonzero(np.ptp(y, axis=0) == 0.0)
    if flat.size:
        j = int(flat[0])
        raise DataError(f"y: output {j} (column {j}) is constant (every sample = {float(y[0, j])!r}): a constant "
                        f"is not a mode, and it would be identified as a pole at 0 Hz; remove that output")
    if u is not None:
        u = _time_series(u, "u")
        if u.shape[0] != y.shape[0]:
            raise DataError(f"u: expected as many samples as y ({y.shape[0]}), got {u.shape[0]}")
    n_in = 0 if u is None else u.shape[1]
    opts = _valid_options(dt, block_rows, order, solver, max_order, gap_ratio, freq_tol, damping_tol,
                          input_rtol, n_outputs=y.shape[1], order_rule=order_rule)
    _check_window(y.shape[0], opts.block_rows, n_in, y.shape[1], "y")
    return y, u, opts


def _valid_options(dt, block_rows, order, solver, max_order, gap_ratio, freq_tol, damping_tol, input_rtol,
                   *, n_outputs: int, order_rule: str = "stable") -> _Options:
    """Check the options shared by ``esprit`` and ``ModalTracker``."""
    dt = _positive_float(dt, "dt")
    block_rows = _positive_int(block_rows, "block_rows", minimum=2)
    n_cap = (block_rows - 1) * n_outputs               # P_s1 has (M - 1) m rows (eq. 13)
    if isinstance(order, str):
        if order != "auto":
            raise ParameterError(f"order: expected 'auto' or an integer, got {order!r}")
        order_n = None
    else:
        order_n = _positive_int(order, "order")
        if order_n > n_cap:
            raise ParameterError(f"order: at most (block_rows - 1) * n_outputs = {n_cap} with block_rows = "
                                 f"{block_rows} and {n_outputs} output(s), got {order_n}")
    if solver not in _SOLVERS:
        raise ParameterError(f"solver: expected one of {_SOLVERS}, got {solver!r}")
    if max_order is None:
        max_order = n_cap
    else:
        max_order = _positive_int(max_order, "max_order")
        if max_order > n_cap:
            raise ParameterError(f"max_order: at most (block_rows - 1) * n_outputs = {n_cap}, got {max_order}")
    gap_ratio = _positive_float(gap_ratio, "gap_ratio")
    if gap_ratio <= 1.0:
        raise ParameterError(f"gap_ratio: expected a number > 1, got {gap_ratio}")
    freq_tol = _positive_float(freq_tol, "freq_tol")
    damping_tol = _positive_float(damping_tol, "damping_tol")
    input_rtol = _positive_float(input_rtol, "input_rtol")
    if input_rtol >= 1.0:
        raise ParameterError(f"input_rtol: expected a number in (0, 1), got {input_rtol}")
    if not isinstance(order_rule, str) or order_rule not in _ORDER_RULES:
        raise ParameterError(f"order_rule: expected one of {_ORDER_RULES}, got {order_rule!r}")
    return _Options(dt, block_rows, order_n, solver, max_order, gap_ratio, freq_tol, damping_tol, input_rtol,
                    order_rule)


def _check_window(n_samples: int, block_rows: int, n_inputs: int, n_outputs: int, name: str,
                  error: type[ValueError] = DataError) -> None:
    # Y U^perp has K - rank(U) >= K - qM columns; it must have at least mM of them for L22 to be square.
    need = (n_inputs + n_outputs) * block_rows + block_rows - 1
    if n_samples < need:
        raise error(f"{name}: with block_rows = {block_rows}, {n_inputs} input(s) and {n_outputs} output(s) "
                        f"the window needs at least (n_inputs + n_outputs) * block_rows + block_rows - 1 = "
                        f"{need} samples, got {n_samples}")


def _projected_factor(r: np.ndarray, n_u: int, input_rtol: float) -> tuple[np.ndarray, int]:
    """A matrix Z with Z Z^T = (Y U^perp)(Y U^perp)^T, from the R factor of [U; Y]^T (eq. 9).

    ``r`` is the (p x p) upper-triangular R, p = n_u + mM. With L = R^T = [[L11, 0], [L21, L22]], U = L11 Q1^T
    and Y = L21 Q1^T + L22 Q2^T. If L11 has full numerical rank, Y U^perp = L22 Q2^T and Z = L22. Otherwise,
    with L11 = U_a S_a V_a^T, only the significant directions V_r are projected out: Z = [L21 V_perp, L22].
    Returns Z (mM x c) and rank(U).
    """
    l22 = r[n_u:, n_u:].T
    if n_u == 0:
        return l22, 0
    # R11 = L11^T = V_a S_a U_a^T: R11 R11^T = V_a S_a^2 V_a^T, and S_a are the singular values of U.
    # (Eigenvalues of the small qM x qM product are exact enough to compare with input_rtol^2 >> eps.)
    r11 = r[:n_u, :n_u]
    lam, v_a = np.linalg.eigh(r11 @ r11.T)
    lam, v_a = lam[::-1], v_a[:, ::-1]
    rank = int(np.count_nonzero(lam > input_rtol**2 * lam[0])) if lam[0] > 0.0 else 0
    if rank == n_u:
        return l22, rank
    l21 = r[:n_u, n_u:].T
    return np.hstack([l21 @ v_a[:, rank:], l22]), rank


def _fit_from_gram(s_mat: np.ndarray, *, m: int, n_columns: int, input_rank: int, opts: _Options) -> ModalFit:
    """Fit from S = (Y U^perp)(Y U^perp)^T (mM x mM): its eigenpairs are the left singular pairs (eq. 10).

    S is the small, already projected matrix (Z Z^T from the QR route, or the tracker's Schur complement),
    so the projection keeps the QR route's accuracy; taking eigenvalues of S instead of singular values of
    Z only limits the singular values to an absolute accuracy of about sqrt(eps) sigma_1, below the
    floor (1e-7 sigma_1) under which ``_noise_threshold`` treats them as zero anyway.
    """
    p_full, sv = _subspace_from_gram(s_mat)
    return _fit_from_subspace(p_full, sv, m=m, n_columns=n_columns, input_rank=input_rank, opts=opts)
