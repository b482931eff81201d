"""From the projected Gram matrix to the modes: the signal subspace, the model order (the noise floor,
the gap rule, the stability ladder), the shift equation (TLS or LS) and the matching of modes across orders;
the one code path of the batch fit and the streaming tracker (``flexarm.ident.batch``, ``tracker``)."""

from __future__ import annotations

import functools

import numpy as np

from ..errors import DataError
from ..poles import damping_ratio, s_from_z
from .fit import _NUMERICAL_FLOOR, _NYQUIST_FRACTION, _STABILITY_ORDERS, ModalFit, _Options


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
