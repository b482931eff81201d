"""Maximum-likelihood estimate of the payload's floating frequency from the record since an excitation.

The model is the known arm, linearised with a free pendulum of floating frequency f (physics.md §3.3),
sampled with a zero-order hold at the control rate, with the vision latency chain (physics.md §4):

    x_{k+1} = A(p) x_k + B(p) u_k,      y_k = C(p) x_k + v_k,      v_k ~ N(0, diag(σ²))        (1)

p = [f] (optionally also the relative errors of beam stiffness EI, pad mass and hub inertia), u_k the
torque the motor applied (known, saturated transient included) and σ the sensor noise: the encoder
quantum/√12, the vision position and yaw noise of ``Apparatus.sensors``. The likelihood is conditioned
on u: with the torque known, the feedback law that produced it does not enter p(y | u, p), so the
estimate is valid under any controller (the nominal design, a robust one, a saturated transient).

Nuisance: the whole state x_0 at the first sample of the record (the excitation's size and timing, the
pendulum's state at the excitation, the arm's transient and the vision delay chain all end up there).
It enters (1) linearly,

    y_k = C A^k x_0 + Σ_{j<k} C A^{k−1−j} B u_j  =  O_k x_0 + y_u,k                             (2)

so for each p it is eliminated by weighted linear least squares (variable projection, Golub & Pereyra
1973), leaving the profile likelihood of p alone:

    ℓ(p) = −½ min_{x_0} Σ_k |W (y_k − O_k x_0 − y_u,k)|²  − Σ log σ − (m/2) log 2π              (3)

with W = diag(1/σ) and m the number of valid scalar measurements (NaN frames are skipped). The search
is a coarse grid in f (spacing ``grid_cycles`` / record length, narrower than the likelihood's main lobe)
followed by Gauss–Newton (Fisher scoring) on the projected residual (Kaufman 1975). The Cramér–Rao σ
comes from the Fisher information at the estimate, J̃ᵀ J̃, J̃ = (I − P_O) W ∂ŷ/∂p, i.e. with x_0
marginalised.

Large swings. The truth's pendulum terms that the linearisation drops (sin φ − φ, the cos φ coupling of
the mass matrix, the centripetal and gyroscopic forces of physics.md §3.2) bias a linear fit low by
≈ A²/16 for a swing of amplitude A (−2 % at the 30° that the 0.5 N·s impulse leaves at 2.5 Hz). They are
put back as generalised forces r_k evaluated along the fitted trajectory (``ArmModel.remainder``), which
keeps (2) linear in x_0 (a known input, first-order hold); the fit is repeated with r_k under-relaxed
(r ← r + α (R(x̂) − r), α = 1 halved whenever a refit fits worse) until f settles. On the disturbance test this leaves
< 0.1 % of bias; on the 45° release at 1.2 Hz the iteration stops short of its fixed point (≈ −0.6 % on a
2 s record, beyond the Cramér–Rao σ there).

The record's first sample must be at or after the end of the excitation (any state there is allowed):
the first sample at which the regulator's disturbance gate sees the impulse qualifies.

Cost: one evaluation of (3) on a 1–3 s record is 0.3–0.5 ms (2-core x86_64, one BLAS thread); a whole
estimate 50–90 evaluations, 20–45 ms of CPU (``benchmarks/information_limit.py`` prints it).

Rooms: the model (1) is ``flexarm.plant.arm_model.ArmModel``; the search is ``flexarm.adapt.search``; the
result and the job in progress are ``flexarm.adapt.estimate``. ``PayloadEstimator.start`` returns an
``EstimateJob`` whose ``advance(n)`` does ``n`` work units (one model evaluation each, ≤ 1.1 ms), so that a
loop can spread an estimate over control periods deterministically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

from ..control.design import LQGDesign
from ..errors import DataError, ParameterError
from ..params import Apparatus
from ..plant.arm_model import ArmModel, check_record, sensor_noise
from .estimate import EstimateJob, PayloadEstimate
from .search import maximum_likelihood

__all__ = ["EXTRA_PARAMETERS", "ArmModel", "EstimateJob", "PayloadEstimate", "PayloadEstimator"]

EXTRA_PARAMETERS = ("ei", "pad_mass", "hub_inertia")
"""Optional nuisance parameters: relative errors of beam stiffness EI, pad mass M_p and hub inertia J_h."""


def _observability(a: np.ndarray, c: np.ndarray, n: int) -> np.ndarray:
    """O_k = C A^k for k = 0 … n−1, shape (n, p, n_x), by doubling (O_{m+k} = O_k A^m)."""
    out = np.empty((n, *c.shape))
    out[0] = c
    filled, power = 1, a.copy()
    while filled < n:
        take = min(filled, n - filled)
        out[filled: filled + take] = out[:take] @ power
        filled += take
        if filled < n:
            power = power @ power
    return out


@dataclass(frozen=True, eq=False)
class _Record:
    """Validated data: weighted, flattened, with the mask of valid entries."""

    u: np.ndarray          # (n,)
    yw: np.ndarray         # (m,) W y at the valid entries
    mask: np.ndarray       # (n, 3) bool
    weights: np.ndarray    # (3,)
    n: int


@dataclass(frozen=True, eq=False)
class _Fit:
    """One evaluation of the profile likelihood at p."""

    p: np.ndarray
    cost: float            # min over x_0 of Σ |W r|²
    x0: np.ndarray
    residual: np.ndarray   # (m,)
    basis: np.ndarray      # (m, n_x) W O at the valid entries


class PayloadEstimator:
    """Maximum-likelihood estimator of the pendulum's floating frequency (module docstring, eq. (1)–(3)).

    Parameters
    ----------
    apparatus : Apparatus
        The known arm (sensor noise levels and vision latency are read from ``apparatus.sensors``).
    design : LQGDesign, optional
        The controller that ran the loop while the record was taken. The likelihood is conditioned on the
        applied torque, so it does not need the control law; the design is checked for the sample period
        (it must match the apparatus's) and kept for reference.
    band_hz : (float, float), optional
        Search band of the floating frequency (Hz); default (1.0, 3.0) clipped to the lengths the
        pendulum geometry allows.
    extras : tuple of str
        Also estimate these (any of ``EXTRA_PARAMETERS``: relative EI, pad mass, hub inertia errors).
    noise : (float, float, float), optional
        Measurement σ of [hub angle (rad), payload position (m), yaw (rad)]; default: the encoder quantum/√12
        and the vision noise of ``apparatus.sensors``.
    n_modes : int
        Beam modes of the model.
    grid_cycles : float
        Coarse grid spacing in cycles over the record: Δf = grid_cycles / T (Hz).
    max_iterations : int
        Gauss–Newton iterations after the grid.
    rtol : float
        Stop when the Gauss–Newton step in f is below rtol · f.
    nonlinear : bool
        Include the truth model's nonlinear pendulum terms (large swing: sin φ, cos φ coupling, centripetal
        and gyroscopic forces) as generalised forces evaluated along the fitted trajectory
        (``ArmModel.remainder``), refitting until f settles (a fixed-point iteration; each pass keeps x_0
        linear). Without them a 30° swing biases f̂ low by about 2 %.
    picard_iterations : int
        Largest number of those refits.

    Examples
    --------
    In a regulator: keep y (the measurements as received, NaN for a lost frame) and the applied torque
    (after the motor's limit) from the first sample the disturbance gate flags; once a candidate appears,
    start a job on the record so far and give it a slice of each control period:

    >>> est = PayloadEstimator(arm, design)                      # doctest: +SKIP
    >>> job = est.start(y_since_gate, u_since_gate)              # doctest: +SKIP
    >>> result = job.advance(1)                                  # each period, until not None  # doctest: +SKIP
    >>> if result.ready(0.03): swap_to(result.frequency_hz)      # doctest: +SKIP

    then restart on the longer record with ``start_hz=result.frequency_hz`` (no grid, fewer evaluations).
    """

    def __init__(self, apparatus: Apparatus, design: LQGDesign | None = None, *,
                 band_hz: tuple[float, float] | None = None, extras: tuple[str, ...] = (),
                 noise: tuple[float, float, float] | None = None, n_modes: int = 4, grid_cycles: float = 0.25,
                 max_iterations: int = 30, rtol: float = 1e-7, nonlinear: bool = True,
                 picard_iterations: int = 8) -> None:
        self.model = ArmModel(apparatus, n_modes=n_modes)
        self.apparatus = apparatus
        if design is not None:
            if not isinstance(design, LQGDesign):
                raise ParameterError(f"design must be an LQGDesign, got {type(design).__name__}")
            if not math.isclose(design.model.dt, self.model.dt, rel_tol=1e-9):
                raise ParameterError(f"design.model.dt = {design.model.dt!r} s differs from the apparatus's control "
                                     f"period {self.model.dt!r} s")
        self.design = design
        geo = (apparatus.floating_frequency_for(apparatus.pendulum.pivot_height_m),
               apparatus.floating_frequency_for(apparatus.pendulum.min_length_m))
        if band_hz is None:
            band = (max(1.0, geo[0] * 1.0001), min(3.0, geo[1]))
        else:
            band = tuple(float(v) for v in band_hz)
            if len(band) != 2 or not (0 < band[0] < band[1]) or not all(map(math.isfinite, band)):
                raise ParameterError(f"band_hz must be (f_lo, f_hi) with 0 < f_lo < f_hi, got {band_hz!r}")
        self.band_hz: tuple[float, float] = (band[0], band[1])
        unknown = [e for e in extras if e not in EXTRA_PARAMETERS]
        if unknown or len(set(extras)) != len(extras):
            raise ParameterError(f"extras must be distinct names from {EXTRA_PARAMETERS}, got {extras!r}")
        self.extras = tuple(extras)
        self._extra_index = [EXTRA_PARAMETERS.index(e) for e in self.extras]
        self.noise = sensor_noise(apparatus, noise)
        for name, v, lo in (("grid_cycles", grid_cycles, 0.0), ("rtol", rtol, 0.0)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > lo):
                raise ParameterError(f"{name} must be a positive number, got {v!r}")
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, int) or max_iterations < 1:
            raise ParameterError(f"max_iterations must be a positive integer, got {max_iterations!r}")
        if isinstance(picard_iterations, bool) or not isinstance(picard_iterations, int) or picard_iterations < 0:
            raise ParameterError(f"picard_iterations must be a non-negative integer, got {picard_iterations!r}")
        self.nonlinear = bool(nonlinear)
        self.picard_iterations = picard_iterations
        self.grid_cycles = float(grid_cycles)
        self.max_iterations = max_iterations
        self.rtol = float(rtol)

    @property
    def dt(self) -> float:
        return self.model.dt

    # -- data --------------------------------------------------------------------------------------------------
    def _record(self, y, u) -> _Record:
        y, u = check_record(y, u)
        if not np.all(np.isfinite(u)):
            raise DataError("u (applied torque) must be finite at every sample")
        if not np.all(np.isfinite(y[:, 0])):
            raise DataError("y[:, 0] (hub angle) must be finite at every sample; only vision may be NaN")
        mask = np.isfinite(y)
        if np.any(np.isinf(y)):
            raise DataError("y must not contain inf (use NaN for a dropped vision frame)")
        if np.count_nonzero(mask) <= self.model.n_states + 1 + len(self.extras):
            raise DataError(f"the record is too short: {np.count_nonzero(mask)} valid values for "
                            f"{self.model.n_states + 1 + len(self.extras)} parameters")
        w = 1.0 / np.asarray(self.noise)
        return _Record(u=u, yw=(y * w)[mask], mask=mask, weights=w, n=y.shape[0])

    # -- the model ---------------------------------------------------------------------------------------------
    def _extras_tuple(self, p: np.ndarray) -> tuple[float, float, float]:
        e = [0.0, 0.0, 0.0]
        for j, i in enumerate(self._extra_index):
            e[i] = float(p[1 + j])
        return (e[0], e[1], e[2])

    def _response(self, p: np.ndarray, rec: _Record, rem: np.ndarray | None
                  ) -> tuple[np.ndarray, np.ndarray]:
        """(W O at valid entries (m, n_x), W y_forced at valid entries (m,)) of eq. (2) at p.

        ``rem`` (n, n_q): the nonlinear generalised forces (``ArmModel.remainder``), or None.
        """
        a, b, c, g0, g1 = self.model.discrete(float(p[0]), self._extras_tuple(p))
        n = rec.n
        obs = _observability(a, c, n)                          # O_k = C A^k
        markov = obs[:-1] @ b                                  # h_k = C A^(k−1) B, k = 1 … n−1
        yu = np.zeros((n, 3))
        for ch in range(3):                                    # y_u,k = Σ_{j<k} h_(k−j) u_j
            yu[1:, ch] = np.convolve(rec.u[:-1], markov[:, ch])[: n - 1]
        if rem is not None:
            drive = rem[:-1] @ g0.T + rem[1:] @ g1.T           # d_k = G0 r_k + G1 r_(k+1)
            # y_r,k = Σ_{j<k} C A^(k−1−j) d_j = Σ_j O_(k−1−j) d_j
            conv = scipy.signal.fftconvolve(obs[: n - 1], drive[:, None, :], axes=0)[: n - 1]
            yu[1:] += conv.sum(axis=2)
        w = rec.weights
        basis = (obs * w[None, :, None])[rec.mask]
        return basis, (yu * w)[rec.mask]

    def _fit(self, p: np.ndarray, rec: _Record, rem: np.ndarray | None = None) -> _Fit:
        basis, yuw = self._response(p, rec, rem)
        target = rec.yw - yuw
        scale = np.linalg.norm(basis, axis=0)
        scale[scale == 0] = 1.0
        coef, *_ = np.linalg.lstsq(basis / scale, target, rcond=1e-12)
        x0 = coef / scale
        r = target - basis @ x0
        return _Fit(p=p.copy(), cost=float(r @ r), x0=x0, residual=r, basis=basis)

    def _trajectory(self, fit: _Fit, rec: _Record, rem: np.ndarray | None) -> np.ndarray:
        """The fitted state x_k, shape (n, n_x): x_{k+1} = A x_k + B u_k (+ G0 r_k + G1 r_{k+1})."""
        a, b, _, g0, g1 = self.model.discrete(float(fit.p[0]), self._extras_tuple(fit.p))
        xs = np.empty((rec.n, a.shape[0]))
        x = fit.x0.copy()
        xs[0] = x
        for k in range(rec.n - 1):
            x = a @ x + b * rec.u[k]
            if rem is not None:
                x = x + g0 @ rem[k] + g1 @ rem[k + 1]
            xs[k + 1] = x
        return xs

    def _log_likelihood(self, cost: float, rec: _Record) -> float:
        m = rec.yw.size
        log_sig = float(np.sum(np.log(1.0 / rec.weights) * np.count_nonzero(rec.mask, axis=0)))
        return -0.5 * cost - log_sig - 0.5 * m * math.log(2.0 * math.pi)

    def log_likelihood(self, y, u, frequency_hz: float, extras: tuple[float, ...] = ()) -> float:
        """The profile log-likelihood ℓ(p) of eq. (3) at ``frequency_hz`` (Hz) and the relative ``extras``.

        Parameters
        ----------
        y : array_like, shape (n, 3)
            [hub angle (rad), payload position (m), payload yaw (rad)] per sample since the excitation,
            NaN in the vision columns for a dropped frame.
        u : array_like, shape (n,)
            Torque applied over each sample period (N·m).
        """
        rec = self._record(y, u)
        p = self._params(frequency_hz, extras)
        rem = None
        fit = self._fit(p, rec, rem)
        for _ in range(self.picard_iterations if self.nonlinear else 0):
            rem = self.model.remainder(float(p[0]), self._extras_tuple(p), self._trajectory(fit, rec, rem), rec.u)
            fit = self._fit(p, rec, rem)
        return self._log_likelihood(fit.cost, rec)

    def _params(self, frequency_hz: float, extras: tuple[float, ...]) -> np.ndarray:
        if len(extras) not in (0, len(self.extras)):
            raise ParameterError(f"extras must have {len(self.extras)} values {self.extras}, got {extras!r}")
        if not (math.isfinite(frequency_hz) and frequency_hz > 0):
            raise ParameterError(f"frequency_hz must be positive, got {frequency_hz!r}")
        p = np.zeros(1 + len(self.extras))
        p[0] = frequency_hz
        p[1:] = extras if extras else 0.0
        return p

    # -- the search --------------------------------------------------------------------------------------------

    def start(self, y, u, *, start_hz: float | None = None) -> EstimateJob:
        """Begin an estimate on the record (y, u); advance it with ``EstimateJob.step``.

        Parameters
        ----------
        y : array_like, shape (n, 3)
            [hub angle (rad), payload position (m), payload yaw (rad)] as the controller received them,
            from the first sample after the excitation; NaN in the vision columns for a dropped frame.
            The data are copied: the caller may keep appending to its own buffer.
        u : array_like, shape (n,)
            Torque applied over each sample period (N·m, after the motor's limit).
        start_hz : float, optional
            Start Gauss–Newton here (e.g. the previous estimate on a shorter record, or the ESPRIT
            candidate's lookup) instead of searching the coarse grid over the band.
        """
        rec = self._record(np.array(y, dtype=float), np.array(u, dtype=float))
        if start_hz is not None and not (isinstance(start_hz, int | float) and math.isfinite(start_hz)
                                         and start_hz > 0):
            raise ParameterError(f"start_hz must be a positive frequency (Hz), got {start_hz!r}")
        return EstimateJob(maximum_likelihood(self, rec, start_hz))

    def estimate(self, y, u, *, start_hz: float | None = None) -> PayloadEstimate:
        """The whole estimate at once (``start(y, u).run()``); see ``start`` for the arguments."""
        return self.start(y, u, start_hz=start_hz).run()
