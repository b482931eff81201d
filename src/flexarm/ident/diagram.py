"""The stabilisation diagram of operational modal analysis: the poles of every model order, and which persist."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .batch import _projected_gram, _rescaled, _unit_scaled, _valid_esprit
from .fit import _DAMPING_TOL, _FREQ_TOL, _GAP_RATIO, _INPUT_RTOL, _STABILITY_ORDERS, ModalFit
from .hankel import _positive_float
from .subspace import (
    _fit_from_subspace,
    _freq_damping,
    _has_check,
    _matched,
    _normalise_shapes,
    _shift_solve,
    _subspace_from_gram,
    _z_to_s,
)

__all__ = ["StabilisationDiagram", "stabilisation_diagram"]

_MAC_TOL = 0.05


@dataclass(frozen=True, eq=False)
class StabilisationDiagram:
    """Poles of the models of orders 1 .. ``max_order`` fitted to one data set, with their stability marks.

    Row i of every (n_orders, n_poles) array is the model of order ``orders[i]``; its poles (Im s >= 0,
    sorted by frequency) fill the row from the left, the rest is NaN (False for the marks).

    Attributes
    ----------
    orders : numpy.ndarray, shape (n_orders,), int
        Model orders 1 .. max_order.
    frequency_hz, damping : numpy.ndarray, shape (n_orders, n_poles)
        Natural frequency (Hz) and damping ratio of each pole.
    mode_shapes : numpy.ndarray, shape (n_orders, n_outputs, n_poles), complex
        Mode shapes, largest entry 1 (as ``ModalFit.mode_shapes``).
    stable_frequency, stable_damping, stable_shape : numpy.ndarray, shape (n_orders, n_poles), bool
        The pole has its own match (mutual nearest neighbour) in the models of orders + 2 and + 4 (those the
        block rows allow, as ``ModalFit.stable``): within ``freq_tol`` in frequency; and also within
        ``damping_tol`` in damping; and in frequency with MAC >= 1 - ``mac_tol`` to the matched pole's shape.
    stable : numpy.ndarray, shape (n_orders, n_poles), bool
        Stable in frequency, damping and mode shape: the filled marks of the diagram.
    mac_next : numpy.ndarray, shape (n_orders, n_poles)
        MAC between the pole's shape and that of its frequency match at order + 2 (NaN without one).
    fit : ModalFit
        The fit at the order the automatic rule chooses (``fit.order`` is the highlighted row).
    freq_tol, damping_tol, mac_tol : float
        The tolerances used.
    """

    orders: np.ndarray
    frequency_hz: np.ndarray
    damping: np.ndarray
    mode_shapes: np.ndarray
    stable_frequency: np.ndarray
    stable_damping: np.ndarray
    stable_shape: np.ndarray
    stable: np.ndarray
    mac_next: np.ndarray
    fit: ModalFit
    freq_tol: float
    damping_tol: float
    mac_tol: float

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                value.flags.writeable = False

    def to_dict(self) -> dict:
        """A JSON-ready summary: per order, each pole's frequency, damping, shape, MAC and marks."""
        rows = []
        for i, k in enumerate(self.orders):
            poles = []
            for j in np.flatnonzero(np.isfinite(self.frequency_hz[i])):
                poles.append({
                    "frequency_hz": float(self.frequency_hz[i, j]), "damping": float(self.damping[i, j]),
                    "mode_shape": [[float(c.real), float(c.imag)] for c in self.mode_shapes[i, :, j]],
                    "mac_next": None if np.isnan(self.mac_next[i, j]) else float(self.mac_next[i, j]),
                    "stable_frequency": bool(self.stable_frequency[i, j]),
                    "stable_damping": bool(self.stable_damping[i, j]),
                    "stable_shape": bool(self.stable_shape[i, j]), "stable": bool(self.stable[i, j]),
                })
            rows.append({"order": int(k), "poles": poles})
        return {"chosen_order": self.fit.order, "freq_tol": self.freq_tol, "damping_tol": self.damping_tol,
                "mac_tol": self.mac_tol, "orders": rows}


def mac(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Modal assurance criterion |a^H b|^2 / (|a|^2 |b|^2) between mode shapes (columns; broadcasts).

    Parameters
    ----------
    a, b : numpy.ndarray, shape (..., n_outputs, n) complex
        Mode shapes as columns.

    Returns
    -------
    numpy.ndarray, shape (..., n)
        1 for parallel shapes, 0 for orthogonal ones.
    """
    num = np.abs(np.sum(np.conj(a) * b, axis=-2)) ** 2
    den = np.sum(np.abs(a) ** 2, axis=-2) * np.sum(np.abs(b) ** 2, axis=-2)
    return np.divide(num, den, out=np.zeros(num.shape), where=den > 0.0)


def stabilisation_diagram(y: np.ndarray, u: np.ndarray | None = None, *, dt: float, block_rows: int,
                          order: int | str = "auto", max_order: int | None = None, solver: str = "tls",
                          freq_tol: float = _FREQ_TOL,
                          damping_tol: float = _DAMPING_TOL, mac_tol: float = _MAC_TOL,
                          input_rtol: float = _INPUT_RTOL, order_rule: str = "stable") -> StabilisationDiagram:
    """The stabilisation diagram of ESPRIT models of orders 1 .. ``max_order`` on the same data.

    Parameters
    ----------
    y, u, dt, block_rows, order, solver, freq_tol, damping_tol, input_rtol, order_rule
        As in :func:`flexarm.ident.esprit` (one subspace serves every order); ``order`` is the highlighted
        row (``fit``).
    max_order : int, optional
        Highest model order drawn (default: the chosen order + 10, at most (M - 1) m and the numerical rank
        of the data, at least 1).
    mac_tol : float, default 0.05
        A pole is stable in mode shape if its MAC to the matched pole of orders + 2 and + 4 is at least
        1 - mac_tol (the usual operational-modal-analysis tolerance).

    Returns
    -------
    StabilisationDiagram

    Notes
    -----
    The marks follow the convention of operational modal analysis tools (a pole is "stable" when it persists
    in frequency, damping and mode shape as the order grows), with the check of ``ModalFit.stable``: the
    same orders + 2 and + 4, one-to-one matching, so that the chosen order's marks equal the fit's flags.
    """
    y, u, opts = _valid_esprit(y, u, dt, block_rows, order, solver, None, _GAP_RATIO, freq_tol, damping_tol,
                               input_rtol, order_rule)
    mac_tol = _positive_float(mac_tol, "mac_tol")
    y, exponent = _unit_scaled(y)                                  # exact, as in esprit (its Notes, "Scale")
    u = None if u is None else _unit_scaled(u)[0]
    m = y.shape[1]
    rows = (opts.block_rows - 1) * m
    s_mat, n_columns, input_rank = _projected_gram(y, u, opts)
    p_full, sv = _subspace_from_gram(s_mat)
    fit = _fit_from_subspace(p_full, sv, m=m, n_columns=n_columns, input_rank=input_rank, opts=opts)
    n_rank = int(np.count_nonzero(sv > 1e-7 * sv[0])) if sv[0] > 0.0 else 0
    top = max(1, min(rows, n_rank, fit.order + 10)) if max_order is None else int(max_order)
    if isinstance(max_order, bool) or not 1 <= top <= min(rows, max(n_rank, 1)):
        raise ParameterError(f"max_order: expected an integer from 1 to {min(rows, max(n_rank, 1))} (block rows "
                             f"and numerical rank of the data), got {max_order!r}")
    last = min(rows, top + _STABILITY_ORDERS[-1])                 # the checks of the top orders
    f_hz = np.full((last, (last + 1)), np.nan)
    zeta = np.full(f_hz.shape, np.nan)
    shapes = np.full((last, m, f_hz.shape[1]), np.nan, dtype=complex)
    for k in range(1, last + 1):
        try:
            lam, w = np.linalg.eig(_shift_solve(p_full[:, :k], m, opts.solver))
        except np.linalg.LinAlgError:
            continue                                               # a singular model: an empty row
        keep = lam.imag >= 0.0
        f, z = _freq_damping(_z_to_s(lam[keep], opts.dt))
        idx = np.argsort(f, kind="stable")
        f_hz[k - 1, :idx.size], zeta[k - 1, :idx.size] = f[idx], z[idx]
        shapes[k - 1, :, :idx.size] = _normalise_shapes((p_full[:m, :k] @ w[:, keep])[:, idx])
    loose = dataclasses.replace(opts, damping_tol=np.inf)
    ok_f = np.ones(f_hz.shape, dtype=bool)
    ok_fd = np.ones(f_hz.shape, dtype=bool)
    ok_fv = np.ones(f_hz.shape, dtype=bool)
    mac_next = np.full(f_hz.shape, np.nan)
    checked = np.zeros(last, dtype=bool)
    for k in range(1, last + 1):
        for extra in _STABILITY_ORDERS:
            if not (k + extra <= last and _has_check(k, extra, rows)):
                continue
            checked[k - 1] = True
            i, j = k - 1, k + extra - 1
            ok_fd[i] &= _matched(f_hz[i], zeta[i], f_hz[j], zeta[j], opts)
            hit_f = _matched(f_hz[i], zeta[i], f_hz[j], zeta[j], loose)
            ok_f[i] &= hit_f
            # Frequency match, then the shapes' MAC (nearest in frequency among the order k + extra poles).
            near = np.argmin(np.where(np.isnan(f_hz[j]), np.inf, np.abs(f_hz[j][None, :] - f_hz[i][:, None])),
                             axis=1)
            values = mac(shapes[i], shapes[j][:, near])
            ok_fv[i] &= hit_f & (values >= 1.0 - mac_tol)
            if extra == _STABILITY_ORDERS[0]:
                mac_next[i] = np.where(np.isfinite(f_hz[i]) & np.isfinite(f_hz[j][near]), values, np.nan)
    valid = np.isfinite(f_hz) & checked[:, None]
    ok_f, ok_fd, ok_fv = ok_f & valid, ok_fd & valid, ok_fv & valid
    n = top
    width = max(1, int(np.max(np.sum(np.isfinite(f_hz[:n]), axis=1), initial=1)))
    return StabilisationDiagram(
        orders=np.arange(1, n + 1), frequency_hz=f_hz[:n, :width], damping=zeta[:n, :width],
        mode_shapes=shapes[:n, :, :width], stable_frequency=ok_f[:n, :width], stable_damping=ok_fd[:n, :width],
        stable_shape=ok_fv[:n, :width], stable=(ok_fd & ok_fv)[:n, :width], mac_next=mac_next[:n, :width],
        fit=_rescaled(fit, exponent), freq_tol=opts.freq_tol, damping_tol=opts.damping_tol, mac_tol=mac_tol,
    )
