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
import functools
from dataclasses import dataclass

import numpy as np
import scipy.linalg.lapack

from ..errors import DataError, ParameterError
from ..poles import damping_ratio, s_from_z
from .hankel import _positive_float, _positive_int, _stacked_hankel, _time_series

__all__ = ["ModalFit", "esprit"]

_SOLVERS = ("tls", "ls")
_ORDER_RULES = ("stable", "gap")
# Stabilisation-check defaults (see ``esprit``'s Notes).
_GAP_RATIO = 10.0
_FREQ_TOL = 0.01
_DAMPING_TOL = 0.01
_INPUT_RTOL = 1e-5
_NYQUIST_FRACTION = 0.9
_STABILITY_ORDERS = (2, 4)
# Singular values below 1e-7 sigma_1 (about 7 sqrt(eps)) are rounding: sigma^2 from an eigenvalue has an
# absolute error of order eps sigma_1^2.
_NUMERICAL_FLOOR = 1e-7


@dataclass(frozen=True, eq=False)
class ModalFit:
    """The modes identified by :func:`esprit` (or :class:`ModalTracker`) from one window of data.

    Each mode appears once: an oscillatory mode is represented by its pole with Im s > 0 (its complex
    conjugate is in ``z_all`` only), a real pole by itself. Modes are sorted by ``frequency_hz``, ascending.
    All per-mode arrays have length ``n_modes``; read-only.

    Attributes
    ----------
    z : numpy.ndarray, shape (n_modes,), complex
        Discrete-time eigenvalues (Im z >= 0).
    s : numpy.ndarray, shape (n_modes,), complex
        Continuous-time eigenvalues ``log(z) / dt``, rad/s.
    frequency_hz : numpy.ndarray, shape (n_modes,)
        Natural (undamped) frequency ``|s| / (2 pi)``, Hz. The damped frequency is ``damped_frequency_hz``.
    damping : numpy.ndarray, shape (n_modes,)
        Damping ratio ``-Re(s) / |s|`` (dimensionless; negative for a growing mode, +-1 for a real pole).
    mode_shapes : numpy.ndarray, shape (n_outputs, n_modes), complex
        Column ``i`` is mode ``i`` seen at the outputs, ``C-bar w_i`` (eq. 12), scaled so that its
        largest-magnitude entry is 1. In the units of ``y`` up to that scaling.
    snr : numpy.ndarray, shape (n_modes,)
        The mode's contribution to ``Y U^perp`` (Frobenius norm of its rank-one term) divided by the
        noise threshold ``noise_floor``. Below 1 the mode is not distinguishable from noise.
    stable : numpy.ndarray, shape (n_modes,), bool
        The pole persists (its own match, within ``freq_tol`` in frequency and ``damping_tol`` in damping)
        in the models of orders ``order + 2`` and ``order + 4`` fitted to the same data (the stabilisation
        check of ``esprit``'s Notes). All False from a ``ModalTracker(stabilise=False)`` that skips the check.
    near_nyquist : numpy.ndarray, shape (n_modes,), bool
        The damped frequency is above 0.9 x Nyquist (a negative real z included): no trustworthy
        continuous-time counterpart.
    near_dc : numpy.ndarray, shape (n_modes,), bool
        The natural frequency is below one cycle per window, ``1 / ((n_columns + block_rows - 1) dt)``: within
        the window the pole cannot be told from an offset or a trend (a constant offset of ``y`` is a pole at
        z = 1, 0 Hz); not a mode to act on.
    confident : numpy.ndarray, shape (n_modes,), bool
        ``stable & (snr >= 1) & ~near_nyquist & ~near_dc``: the modes to act on.
    z_all : numpy.ndarray, shape (order,), complex
        Every eigenvalue of ``A``, conjugates included, sorted by frequency then by Im z.
    A : numpy.ndarray, shape (order, order)
        The identified state-transition matrix A-bar = T^-1 A T (eq. 15), in the coordinates of ``P_s``.
    C : numpy.ndarray, shape (n_outputs, order)
        The identified output matrix C-bar = C T, the first block row of ``P_s`` (eq. 12).
    singular_values : numpy.ndarray, shape (n_outputs * block_rows,)
        Singular values of ``Y U^perp`` (eq. 10), descending, in units of ``y`` x sqrt(samples).
    noise_floor : float
        The noise threshold on the singular values (Gavish-Donoho, see ``esprit``'s Notes).
    n_significant : int
        Number of singular values above ``noise_floor``.
    order : int
        Model order n (number of eigenvalues). 0 when nothing rises above the noise.
    block_rows : int
        Number of block rows M.
    dt : float
        Sample time, s.
    solver : {'tls', 'ls'}
        How the shift equation (eq. 15) was solved.
    n_columns : int
        Number of Hankel columns used (N - M + 1 for a batch fit).
    input_rank : int
        Numerical rank of the input Hankel matrix U (0 without inputs).
    order_rule : {'stable', 'gap', 'forced'}
        How ``order`` was chosen: one of the automatic rules of ``esprit``'s Notes, or given by the caller.
    """

    z: np.ndarray
    s: np.ndarray
    frequency_hz: np.ndarray
    damping: np.ndarray
    mode_shapes: np.ndarray
    snr: np.ndarray
    stable: np.ndarray
    near_nyquist: np.ndarray
    near_dc: np.ndarray
    confident: np.ndarray
    z_all: np.ndarray
    A: np.ndarray
    C: np.ndarray
    singular_values: np.ndarray
    noise_floor: float
    n_significant: int
    order: int
    block_rows: int
    dt: float
    solver: str
    n_columns: int
    input_rank: int
    order_rule: str = "stable"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                value.flags.writeable = False

    @property
    def n_modes(self) -> int:
        """Number of modes (each conjugate pair counted once)."""
        return int(self.z.shape[0])

    @property
    def n_outputs(self) -> int:
        """Number of outputs m."""
        return int(self.C.shape[0])

    @property
    def damped_frequency_hz(self) -> np.ndarray:
        """Damped frequency ``Im(s) / (2 pi)``, Hz, shape (n_modes,)."""
        return self.s.imag / (2.0 * np.pi)

    def to_dict(self) -> dict:
        """A JSON-ready summary: the modes (frequency, damping, flags, shapes) and the order diagnostics."""
        modes = []
        for i in range(self.n_modes):
            modes.append({
                "frequency_hz": float(self.frequency_hz[i]),
                "damped_frequency_hz": float(self.damped_frequency_hz[i]),
                "damping": float(self.damping[i]),
                "z": [float(self.z[i].real), float(self.z[i].imag)],
                "s": [float(self.s[i].real), float(self.s[i].imag)],
                "snr": float(self.snr[i]),
                "stable": bool(self.stable[i]),
                "near_nyquist": bool(self.near_nyquist[i]),
                "near_dc": bool(self.near_dc[i]),
                "confident": bool(self.confident[i]),
                "mode_shape": [[float(c.real), float(c.imag)] for c in self.mode_shapes[:, i]],
            })
        return {
            "order": self.order,
            "order_rule": self.order_rule,
            "block_rows": self.block_rows,
            "dt": self.dt,
            "solver": self.solver,
            "n_columns": self.n_columns,
            "input_rank": self.input_rank,
            "noise_floor": self.noise_floor,
            "n_significant": self.n_significant,
            "singular_values": [float(v) for v in self.singular_values],
            "modes": modes,
        }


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



@dataclass(frozen=True)
class _Options:
    dt: float
    block_rows: int
    order: int | None          # None = auto
    solver: str
    max_order: int
    gap_ratio: float
    freq_tol: float
    damping_tol: float
    input_rtol: float
    order_rule: str = "stable"
    stabilise: bool = True     # fit the stabilisation models (ModalFit.stable); the tracker may skip them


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


def _subspace_from_gram(s_mat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P, sigma): the left singular vectors and values of Y U^perp, from S = P Sigma^2 P^T (eq. 10)."""
    ev, vec = np.linalg.eigh(s_mat)                          # ascending
    return np.ascontiguousarray(vec[:, ::-1]), np.sqrt(np.clip(ev[::-1], 0.0, None))


def _fit_from_subspace(p_full: np.ndarray, sv: np.ndarray, *, m: int, n_columns: int, input_rank: int,
                       opts: _Options) -> ModalFit:
    """Order selection, shift solve and modal quantities from the left singular pairs (P, sigma) of Y U^perp."""
    m_rows = opts.block_rows
    rows = (m_rows - 1) * m                                        # rows of P_s1 (eq. 13)
    k_eff = n_columns - input_rank
    tau = _noise_threshold(sv, m * m_rows, k_eff)
    n_sig = min(int(np.count_nonzero(sv > tau)), opts.max_order)
    n_rank = int(np.count_nonzero(sv > _NUMERICAL_FLOOR * sv[0])) if sv[0] > 0.0 else 0
    auto = opts.order is None
    if auto and n_sig == 0:
        return _empty_fit(sv, tau, n_sig, m, n_columns, input_rank, opts)
    if not auto and opts.order > n_rank:
        raise DataError(f"order: the data determine at most {n_rank} eigenvalue(s) (numerical rank of Y U^perp), "
                        f"got order {opts.order}")
    ladder = None
    if auto and opts.order_rule == "stable":
        n_gap = _gap_order(sv, n_sig, opts.gap_ratio)
        candidates = range(n_gap, n_sig + 1)
        ladder = _Ladder(p_full, sorted({k + extra for k in candidates for extra in (0, *_STABILITY_ORDERS)
                                         if extra == 0 or _has_check(k, extra, rows)}), m, rows, opts)
        n = _stable_order(sv, candidates, ladder)
    else:
        n = _gap_order(sv, n_sig, opts.gap_ratio) if auto else opts.order
        if opts.stabilise:
            ladder = _Ladder(p_full, _check_orders(n, rows), m, rows, opts)
    try:
        a_bar = _shift_solve(p_full[:, :n], m, opts.solver)          # eq. 15
        lam, w = np.linalg.eig(a_bar)
        w_inv = np.linalg.inv(w)
    except np.linalg.LinAlgError:
        raise DataError(f"order: the shift equation (eq. 15) of order {n} is singular for these data") from None
    c_bar = p_full[:m, :n]                                          # first block row of P_s (eq. 12)
    # Rank-one contribution of mode i to P_s Sigma_n V_n^T: ||w_i|| * ||(W^-1)_i,: Sigma_n||.
    energy = np.linalg.norm(w, axis=0) * np.linalg.norm(w_inv * sv[:n], axis=1)

    s_all = _z_to_s(lam, opts.dt)
    f_all, zeta_all = _freq_damping(s_all)
    keep = lam.imag >= 0.0
    z, s, f_hz, zeta = lam[keep], s_all[keep], f_all[keep], zeta_all[keep]
    shapes = c_bar @ w[:, keep]
    stable = ladder.check(n, f_hz, zeta, opts) if ladder is not None else np.zeros(s.shape, dtype=bool)
    near_nyq = np.abs(np.angle(z)) >= _NYQUIST_FRACTION * np.pi
    near_dc = f_hz * ((n_columns + m_rows - 1) * opts.dt) < 1.0      # under one cycle in the window
    snr = energy[keep] / tau if tau > 0.0 else np.full(z.shape, np.inf)
    confident = stable & (snr >= 1.0) & ~near_nyq & ~near_dc

    order_idx = np.lexsort((z.imag, f_hz))
    shapes = _normalise_shapes(shapes[:, order_idx])
    all_idx = np.lexsort((lam.imag, f_all))
    return ModalFit(
        z=z[order_idx], s=s[order_idx], frequency_hz=f_hz[order_idx], damping=zeta[order_idx],
        mode_shapes=shapes, snr=snr[order_idx], stable=stable[order_idx], near_nyquist=near_nyq[order_idx],
        near_dc=near_dc[order_idx], confident=confident[order_idx], z_all=lam[all_idx], A=a_bar, C=np.array(c_bar),
        singular_values=np.array(sv), noise_floor=float(tau), n_significant=n_sig, order=n,
        block_rows=m_rows, dt=opts.dt, solver=opts.solver, n_columns=n_columns, input_rank=input_rank,
        order_rule=opts.order_rule if auto else "forced",
    )


def _empty_fit(sv, tau, n_sig, m, n_columns, input_rank, opts) -> ModalFit:
    empty_c = np.zeros(0, dtype=complex)
    empty_b = np.zeros(0, dtype=bool)
    return ModalFit(
        z=empty_c, s=empty_c.copy(), frequency_hz=np.zeros(0), damping=np.zeros(0),
        mode_shapes=np.zeros((m, 0), dtype=complex), snr=np.zeros(0), stable=empty_b, near_nyquist=empty_b.copy(),
        near_dc=empty_b.copy(), confident=empty_b.copy(), z_all=empty_c.copy(), A=np.zeros((0, 0)), C=np.zeros((m, 0)),
        singular_values=np.array(sv), noise_floor=float(tau), n_significant=n_sig, order=0,
        block_rows=opts.block_rows, dt=opts.dt, solver=opts.solver, n_columns=n_columns, input_rank=input_rank,
        order_rule=opts.order_rule,
    )


def _noise_threshold(sv: np.ndarray, n_rows: int, n_cols: int) -> float:
    """Gavish-Donoho hard threshold for an (n_rows x n_cols) matrix with unknown white noise level.

    Never below 1e-7 sigma_1: smaller singular values are rounding (exact data), and that is also about the
    resolution of the tracker's Gram route.
    """
    beta = min(n_rows, n_cols) / max(n_rows, n_cols)
    omega = 0.56 * beta**3 - 0.95 * beta**2 + 1.82 * beta + 1.43
    mid = sv.size // 2                                  # sv is sorted (descending): its median
    median = sv[mid] if sv.size % 2 else 0.5 * (sv[mid - 1] + sv[mid])
    return float(max(omega * median, _NUMERICAL_FLOOR * sv[0]))


def _gap_order(sv: np.ndarray, n_sig: int, gap_ratio: float) -> int:
    """The 'gap' order rule (``esprit``'s Notes): the largest big drop among the significant singular values."""
    if n_sig == 0:
        return 0
    head = sv[: n_sig + 1]
    drops = head[:-1] / np.maximum(head[1:], np.finfo(float).tiny)   # sigma_k / sigma_{k+1}
    big = np.flatnonzero(drops >= gap_ratio)
    return int(big[-1]) + 1 if big.size else n_sig


def _stable_order(sv: np.ndarray, candidates: range, ladder: _Ladder) -> int:
    """The 'stable' order rule (``esprit``'s Notes): among the candidate orders, the one that keeps the most
    stable, decaying modes; ties go to the largest gap sigma_k / sigma_{k+1}."""
    rows = [ladder.row(k) for k in candidates]
    kept = (ladder.stable[rows] & (ladder.damping[rows] > 0.0)).sum(axis=1)
    ks = np.asarray(candidates)
    gaps = sv[ks - 1] / np.maximum(sv[ks], np.finfo(float).tiny)
    best = np.flatnonzero(kept == kept.max())
    return int(ks[best[np.argmax(gaps[best])]])


def _check_orders(n: int, rows: int) -> list[int]:
    """Order n and the stabilisation orders it is checked against (n + 2, n + 4 when the block rows allow)."""
    return [n] + [n + extra for extra in _STABILITY_ORDERS if _has_check(n, extra, rows)]


def _has_check(n, extra, rows):
    """Is the order-(n + extra) model a stabilisation check of order n? (n + 2 whenever the block rows allow it;
    n + 4 only if its TLS problem is over-determined.)  Works elementwise on arrays of n."""
    return (n + extra <= rows) & ((extra == _STABILITY_ORDERS[0]) | (rows >= 2 * (n + extra)))


def _shift_solve(p_s: np.ndarray, m: int, solver: str) -> np.ndarray:
    """Solve P_s1 A = P_s2 (eq. 15), P_s1 / P_s2 = P_s without its last / first *block* row (eqs. 13-14).

    P_s has orthonormal columns, so P_s1 (m rows fewer) is well conditioned and the small (n x n or 2n x 2n)
    normal matrices below lose nothing that matters.
    """
    n = p_s.shape[1]
    p1, p2 = p_s[:-m], p_s[m:]
    if solver == "ls":
        return np.linalg.solve(p1.T @ p1, p1.T @ p2)                      # A = P_s1^+ P_s2
    # TLS: [P1 P2] = U S V^T; with V12, V22 the last n columns of V (smallest singular values),
    # A = -V12 V22^-1. They are the eigenvectors of [P1 P2]^T [P1 P2] for its n smallest eigenvalues,
    # which also covers (M - 1) m < 2n, where the SVD would need the full V.
    c = np.hstack([p1, p2])
    v_small = np.linalg.eigh(c.T @ c)[1][:, :n]
    return -np.linalg.solve(v_small[n:].T, v_small[:n].T).T


def _shift_solve_orders(p1: np.ndarray, p2: np.ndarray, orders: tuple[int, ...]) -> np.ndarray:
    """TLS ``_shift_solve`` for several orders at once: slice i holds A_k, k = orders[i], in its leading k x k
    block and zeros elsewhere; shape (n_orders, K, K), K = max(orders); p1, p2 are P_s1, P_s2 (K columns).

    The Gram matrices of [P1_k P2_k] are sub-blocks of [P1 P2]^T [P1 P2]; each is padded block-diagonally
    with 4 I (above their spectrum, which lies in [0, 2] for orthonormal P_s, so that the k smallest
    eigenpairs are the block's) for one batched eigendecomposition, then one batched solve gives
    A = -V12 V22^-1.
    """
    big = orders[-1]
    square, gather, rows22, inner, eye = _tls_layout(orders)
    c = np.hstack([p1, p2])
    g = np.where(square, (c.T @ c)[gather], 4.0 * np.eye(2 * big))
    v = np.linalg.eigh(g)[1][:, :, :big]                           # ascending: the k smallest come first
    v12 = np.where(inner, v[:, :big, :], 0.0)
    v22 = np.where(inner, v[rows22], eye)
    return -np.linalg.solve(v22.transpose(0, 2, 1), v12.transpose(0, 2, 1)).transpose(0, 2, 1)


@functools.lru_cache(maxsize=32)
def _tls_layout(orders: tuple[int, ...]) -> tuple:
    """Index arrays of ``_shift_solve_orders``'s TLS route: the [P1_k P2_k] sub-blocks and the V22 rows."""
    ks = np.asarray(orders)[:, None]
    big = orders[-1]
    ar2 = np.arange(2 * big)
    idx = np.where(ar2 < ks, ar2, ar2 - ks + big)                  # [0, k) then [K, K + k): [P1_k P2_k]
    idx = np.where(ar2 < 2 * ks, idx, 0)
    square = (ar2[None, :, None] < 2 * ks[:, :, None]) & (ar2[None, None, :] < 2 * ks[:, :, None])
    gather = (idx[:, :, None], idx[:, None, :])
    batch = np.arange(len(orders))[:, None, None]
    rows = np.minimum(np.arange(big)[None, :] + ks, 2 * big - 1)  # V22: rows k .. 2k - 1 of slice i
    rows22 = (batch, rows[:, :, None], np.arange(big)[None, None, :])
    ar = np.arange(big)
    inner = (ar[None, :, None] < ks[:, :, None]) & (ar[None, None, :] < ks[:, :, None])
    return square, gather, rows22, inner, np.eye(big)


# Eigenvalue given to the padding of the stacked ladder models: |z| = 1000 is no model of sampled data.
_PAD = 1000.0
# Orders solved together by one batched TLS eigendecomposition (each padded to the group's largest).
_GROUP = 4


@functools.lru_cache(maxsize=32)
def _ladder_layout(orders: tuple[int, ...], rows: int) -> tuple:
    """Masks and indices of a ladder of models (cached: they depend on the orders and block rows only)."""
    ks = np.asarray(orders)
    big = int(ks[-1])
    ar = np.arange(big)
    inner = (ar[None, :, None] < ks[:, None, None]) & (ar[None, None, :] < ks[:, None, None])
    pad = np.where(inner, 0.0, _PAD * np.eye(big))
    position = {k: i for i, k in enumerate(orders)}
    pos = np.array([[position.get(k + extra, -1) for extra in _STABILITY_ORDERS] for k in orders], dtype=int)
    have = (pos >= 0) & np.stack([_has_check(ks, extra, rows) for extra in _STABILITY_ORDERS], axis=1)
    ref = np.where(have, pos, 0)
    for a in (pad, ref, have):
        a.flags.writeable = False
    return pad, ref, have, position


class _Ladder:
    """Shift-equation models of several orders on one subspace (the stabilisation models), solved together.

    The models are TLS solutions of eq. 15 whatever the fit's ``solver``: least squares biases the damping
    of over-fitted poles upwards (on the DaISy robot arm at 40 block rows, order 16: a spurious 0.0638 f/fs
    pole at +1.4 % by LS, -0.08 % by TLS), which would let them pass for decaying modes. All orders share
    one product of P_s, one batched eigendecomposition, one batched solve and one batched eigenvalue
    call. Row i of the (n_orders, K) arrays ``f_hz``, ``damping``, ``valid`` describes
    the poles (Im s >= 0) of the model of order ``orders[i]`` (``valid`` False in the padding); ``stable[i]``
    applies the stabilisation check of ``esprit``'s Notes to them, against the models of orders + 2 and
    + 4 in the ladder.
    """

    def __init__(self, p_full: np.ndarray, orders, m: int, rows: int, opts: _Options) -> None:
        self.orders = tuple(int(k) for k in orders)
        pad, ref, have, self._pos = _ladder_layout(self.orders, rows)
        big = self.orders[-1]
        p1, p2 = p_full[:-m, :big], p_full[m:, :big]
        try:
            # A_k in the leading k x k block of slice i, zeros around it (solved in groups of similar orders,
            # so that little is padded); adding the padding _PAD * I isolates the padding's eigenvalues
            # exactly (LAPACK's balancing), and they are recognised by value.
            a = np.zeros(pad.shape)
            for lo in range(0, len(self.orders), _GROUP):
                group = self.orders[lo:lo + _GROUP]
                k = group[-1]
                a[lo:lo + len(group), :k, :k] = _shift_solve_orders(p1[:, :k], p2[:, :k], group)
            a += pad
            lam = np.linalg.eigvals(a)
        except np.linalg.LinAlgError:                      # one singular model: solve them one by one
            a, lam = self._one_by_one(p_full, m, pad)
        self.a = a
        self.valid = (lam.imag >= 0.0) & (lam.real != _PAD) & np.isfinite(lam)
        s = _z_to_s(np.where(self.valid, lam, 1.0), opts.dt)
        f, zeta = _freq_damping(s)
        self.f_hz = np.where(self.valid, f, np.nan)
        self.damping = np.where(self.valid, zeta, np.nan)
        self.s = s
        self._have = have
        # Stabilisation check of every order at once: (2, n_orders, K) against the + 2 and + 4 models.
        hit = _matched(self.f_hz[None], self.damping[None], self.f_hz[ref.T], self.damping[ref.T], opts)
        self.stable = (np.where(have.T[:, :, None], hit, True).all(axis=0) & have.any(axis=1)[:, None]
                       & self.valid)
        self._ref = ref

    def _one_by_one(self, p_full, m, pad):
        a = np.array(pad)
        for i, k in enumerate(self.orders):
            try:
                a[i, :k, :k] = _shift_solve(p_full[:, :k], m, "tls")
            except np.linalg.LinAlgError:
                a[i, :k, :k] = np.nan                       # a singular model finds nothing
        ok = np.isfinite(a).all(axis=(1, 2))
        lam = np.full(a.shape[:2], np.nan, dtype=complex)
        if ok.any():
            lam[ok] = np.linalg.eigvals(a[ok])
        return a, lam

    def row(self, k: int) -> int:
        """The row of order k in the ladder's arrays."""
        return self._pos[k]

    def check(self, k: int, f_hz: np.ndarray, damping: np.ndarray, opts: _Options) -> np.ndarray:
        """The stabilisation check of poles (f_hz, damping) of order k against the ladder's models."""
        i = self._pos[k]
        refs = self._ref[i][self._have[i]]
        if refs.size == 0:
            return np.zeros(f_hz.shape, dtype=bool)
        return _matched(f_hz[None], damping[None], self.f_hz[refs], self.damping[refs], opts).all(axis=0)


def _matched(f: np.ndarray, zeta: np.ndarray, f_ref: np.ndarray, zeta_ref: np.ndarray, opts: _Options) -> np.ndarray:
    """Poles (..., n) matched one-to-one in reference models (..., n_ref): mutual nearest neighbours within
    the tolerances (frequency relative to max(f, 1e-3 / dt), damping absolute). NaN marks padding.

    One-to-one, so that a spurious near-duplicate of a mode cannot persist as the continuation of the mode
    itself (the over-fitting pattern on real data, identification.md).
    """
    if f.shape[-1] == 0 or f_ref.shape[-1] == 0:
        return np.zeros(np.broadcast_shapes(f.shape, f_ref.shape[:-1] + f.shape[-1:]), dtype=bool)
    f_scale = opts.freq_tol * np.maximum(f, 1e-3 / opts.dt)[..., :, None]
    dist = np.fmax(np.abs(f_ref[..., None, :] - f[..., :, None]) / f_scale,
                   np.abs(zeta_ref[..., None, :] - zeta[..., :, None]) / opts.damping_tol)
    dist[np.isnan(dist)] = np.inf                                    # (..., n, n_ref), <= 1: within tolerance
    mutual = (dist == dist.min(axis=-1, keepdims=True)) & (dist == dist.min(axis=-2, keepdims=True))
    return (mutual & (dist <= 1.0)).any(axis=-1)


_z_to_s = s_from_z


def _freq_damping(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.abs(s) / (2.0 * np.pi), damping_ratio(s)


def _normalise_shapes(shapes: np.ndarray) -> np.ndarray:
    """Scale each column so that its largest-magnitude entry is exactly 1."""
    if shapes.size == 0:
        return shapes
    idx = np.argmax(np.abs(shapes), axis=0)
    pivot = shapes[idx, np.arange(shapes.shape[1])]
    pivot = np.where(pivot == 0.0, 1.0, pivot)
    out = shapes / pivot
    out[idx, np.arange(shapes.shape[1])] = 1.0
    return out
