"""The batch ESPRIT's result (``ModalFit``), its options and their defaults: what ``esprit``, the
subspace step and the streaming tracker share."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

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
