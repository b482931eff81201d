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
``PayloadEstimator.start`` returns an ``EstimateJob`` whose ``advance(n)`` does ``n`` work units (one model
evaluation each, ≤ 1.1 ms), so that a loop can spread an estimate over control periods deterministically.
"""

from __future__ import annotations

import math
from collections.abc import Generator
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal

from ..control.design import LQGDesign
from ..errors import DataError, ParameterError
from ..params import GRAVITY, Apparatus, Payload
from ..plant.model import assemble

__all__ = ["EXTRA_PARAMETERS", "ArmModel", "EstimateJob", "PayloadEstimate", "PayloadEstimator"]

_MIN_RELAXATION = 0.1
"""The nonlinear-terms refit halves its step α (from 1) each time a refit fits worse, and stops below this."""

EXTRA_PARAMETERS = ("ei", "pad_mass", "hub_inertia")
"""Optional nuisance parameters: relative errors of beam stiffness EI, pad mass M_p and hub inertia J_h."""


class ArmModel:
    """The discrete model (1) of the known arm with a free pendulum, as a fast function of p.

    The clamped–mass beam basis of ``flexarm.plant.assemble`` does not depend on the pendulum length (the
    bob is lumped at the pivot), so the second-order matrices are affine in m ℓ, m ℓ² and m g ℓ; EI,
    pad mass and hub inertia errors enter them linearly in this fixed basis (Rayleigh–Ritz).

    Parameters
    ----------
    apparatus : Apparatus
    n_modes : int, default 4
        Beam modes of the basis (the truth model's default).
    """

    def __init__(self, apparatus: Apparatus, *, n_modes: int = 4) -> None:
        if not isinstance(apparatus, Apparatus):
            raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
        ell = 0.5 * (apparatus.pendulum.min_length_m + apparatus.pendulum.pivot_height_m)
        base = assemble(apparatus, Payload.pendulum(length_m=ell), n_modes)
        nq = base.n_q
        self.apparatus = apparatus
        self.n_q = nq
        self.dt = apparatus.timing.dt
        self.latency = apparatus.sensors.vision_latency_frames
        self.n_states = 2 * nq + 2 * self.latency
        m = apparatus.pendulum.bob_mass_kg
        self._m = m
        self._tau = apparatus.pendulum.time_constant_s
        self._pad_mass = apparatus.pad.mass_kg
        self._hub_inertia = apparatus.hub.inertia_kg_m2
        self._pivot = apparatus.pad.pivot_offset_m
        self._pad_yaw_inertia = apparatus.pad.yaw_inertia_kg_m2
        mass = base.mass_const.copy()
        mass[-1, -1] = 0.0
        self._mass0 = mass
        self._pad_part = np.outer(base.p_pad, base.p_pad)
        e = np.zeros(nq)
        e[-1] = 1.0
        self._coupling = np.outer(base.h_pivot, e) + np.outer(e, base.h_pivot)  # × m ℓ
        self._k_beam = base.stiffness.copy()
        self._c_beam = base.damping.copy()
        self._c_beam[-1, -1] = 0.0
        self._c_beam[0, 0] = 0.0
        self._friction = apparatus.hub.friction_n_m_s
        self._forces = np.zeros((nq, 2))
        self._forces[0, 0] = 1.0
        self._forces[:, 1] = base.p_pad
        self._out = np.zeros((3, nq))
        self._out[0, 0] = 1.0
        self._out[1] = base.p_pad
        self._out[2] = base.g_yaw
        self._out[:, -1] = 0.0
        self._g = base.g_yaw.copy()
        self._h = base.h_pivot.copy()

    def length(self, frequency_hz: float, pad_mass_scale: float = 1.0) -> float:
        """Point-bob length (m) floating at ``frequency_hz`` (physics.md §2 item 3), no geometry check."""
        mp = self._pad_mass * pad_mass_scale
        d = self._pivot
        m_eff = 1.0 / (1.0 / mp + d * d / self._pad_yaw_inertia)
        return GRAVITY / (2.0 * math.pi * frequency_hz) ** 2 * (1.0 + self._m / m_eff)

    def second_order(self, frequency_hz: float, extras: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> dict:
        """The matrices of M q̈ + C q̇ + K q = F at p (physics.md §3.2–§3.3, the truth model's form).

        Returns a dict: ``mass`` M(0) (n_q, n_q), ``mass_const`` M_c, ``stiffness`` (with m g l_c at phi),
        ``stiffness_beam`` (without), ``damping``, ``forces`` (n_q, 2) [torque, pad force], ``g``, ``h``
        (yaw-rate and pivot velocity vectors), ``ml_c``, ``j_o``, ``mgl``.
        """
        d_ei, d_mp, d_jh = extras
        ell = self.length(frequency_hz, 1.0 + d_mp)
        m = self._m
        mass_c = self._mass0 + d_mp * self._pad_mass * self._pad_part
        mass_c[0, 0] += d_jh * self._hub_inertia
        mass_c[-1, -1] = m * ell * ell
        beam = (1.0 + d_ei) * self._k_beam
        stiff = beam.copy()
        stiff[-1, -1] = m * GRAVITY * ell
        damp = (1.0 + d_ei) * self._c_beam
        damp[0, 0] = self._friction
        damp[-1, -1] = 2.0 * m * ell * ell / self._tau
        return {"mass": mass_c + m * ell * self._coupling, "mass_const": mass_c, "stiffness": stiff,
                "stiffness_beam": beam, "damping": damp, "forces": self._forces, "g": self._g, "h": self._h,
                "ml_c": m * ell, "j_o": m * ell * ell, "mgl": m * GRAVITY * ell}

    def continuous(self, frequency_hz: float, extras: tuple[float, float, float] = (0.0, 0.0, 0.0)):
        """(A_c, B_c, C_q): dx/dt = A_c x + B_c [torque, pad force, generalised forces], outputs C_q q.

        ``extras`` are the relative errors (EI, pad mass, hub inertia); the state is [q, q̇],
        q = [theta, eta_1..eta_n, phi]; B_c has 2 + n_q columns (the last n_q: a force on each q).
        """
        so = self.second_order(frequency_hz, extras)
        nq = self.n_q
        rhs = np.hstack([so["stiffness"], so["damping"], so["forces"], np.eye(nq)])
        minv_k, minv_c, minv_f = np.split(np.linalg.solve(so["mass"], rhs), [nq, 2 * nq], axis=1)
        a = np.zeros((2 * nq, 2 * nq))
        a[:nq, nq:] = np.eye(nq)
        a[nq:, :nq] = -minv_k
        a[nq:, nq:] = -minv_c
        b = np.zeros((2 * nq, 2 + nq))
        b[nq:] = minv_f
        return a, b, self._out

    def discrete(self, frequency_hz: float, extras: tuple[float, float, float] = (0.0, 0.0, 0.0)):
        """The discrete model (1) at p: ZOH torque, first-order-hold generalised forces, vision delay chain.

        Returns
        -------
        A : ndarray, shape (n, n)
        B : ndarray, shape (n,)
            Torque input (N·m), held over the period.
        C : ndarray, shape (3, n)
            [hub angle (rad), payload tangential position (m, delayed), payload yaw (rad, delayed)].
        G0, G1 : ndarray, shape (n, n_q)
            A generalised force r(t) on q, linear between samples: x_{k+1} = A x_k + B u_k + G0 r_k + G1 r_{k+1}.
        """
        a_c, b_c, out = self.continuous(frequency_hz, extras)
        nq = self.n_q
        n0 = 2 * nq
        # Van Loan: expm([[A, B_u, B_r, 0], [0, 0, 0, 0], [0, 0, 0, I/dt], [0, 0, 0, 0]] dt)
        size = n0 + 1 + 2 * nq
        aug = np.zeros((size, size))
        aug[:n0, :n0] = a_c
        aug[:n0, n0] = b_c[:, 0]
        aug[:n0, n0 + 1: n0 + 1 + nq] = b_c[:, 2:]
        aug[n0 + 1: n0 + 1 + nq, n0 + 1 + nq:] = np.eye(nq) / self.dt
        e = scipy.linalg.expm(aug * self.dt)
        n = self.n_states
        a = np.zeros((n, n))
        a[:n0, :n0] = e[:n0, :n0]
        b = np.zeros(n)
        b[:n0] = e[:n0, n0]
        f1 = e[:n0, n0 + 1: n0 + 1 + nq]          # ∫ e^{A(dt−s)} B_r ds
        f2 = e[:n0, n0 + 1 + nq:]                  # ∫ e^{A(dt−s)} B_r s/dt ds
        g0 = np.zeros((n, nq))
        g1 = np.zeros((n, nq))
        g0[:n0] = f1 - f2
        g1[:n0] = f2
        c = np.zeros((3, n))
        c[0, :nq] = out[0]
        lat = self.latency
        if lat == 0:
            c[1:, :nq] = out[1:]
        else:
            a[n0: n0 + 2, :nq] = out[1:]  # the first stage takes the current vision outputs
            for s in range(1, lat):
                i = n0 + 2 * s
                a[i: i + 2, i - 2: i] = np.eye(2)
            c[1:, n - 2:] = np.eye(2)
        return a, b, c, g0, g1

    def remainder(self, frequency_hz: float, extras: tuple[float, float, float], states: np.ndarray,
                  u: np.ndarray) -> np.ndarray:
        """The truth model's nonlinear terms as generalised forces along a state trajectory.

        With them the linear model is exact: M(0) q̈ + C q̇ + K q = F + r, where (physics.md §3.2, the
        truth model's equations)

            r = f_gyro − m g l_c (sin φ − φ) e_φ − (M(φ) − M(0)) q̈,    q̈ from M(φ) q̈ = F − K_b q − C q̇
                + f_gyro − m g l_c sin φ e_φ.

        Parameters
        ----------
        states : ndarray, shape (n, ≥ 2 n_q)
            [q, q̇] per sample (extra columns, e.g. the delay chain, are ignored).
        u : ndarray, shape (n,)
            Torque at each sample (N·m).

        Returns
        -------
        ndarray, shape (n, n_q)
        """
        so = self.second_order(frequency_hz, extras)
        nq = self.n_q
        q, qd = states[:, :nq], states[:, nq: 2 * nq]
        phi, phid = q[:, -1], qd[:, -1]
        sp, cp = np.sin(phi), np.cos(phi)
        g, h = so["g"], so["h"]
        ml_c, j_o, mgl = so["ml_c"], so["j_o"], so["mgl"]
        omega = qd @ g                                                  # Ω = gᵀ q̇
        gyro = (-2.0 * j_o * sp * cp * phid * omega)[:, None] * g + (ml_c * sp * phid**2)[:, None] * h
        gyro[:, -1] = j_o * sp * cp * omega**2
        force = np.zeros((q.shape[0], nq))
        force[:, 0] = u
        force += gyro - q @ so["stiffness_beam"].T - qd @ so["damping"].T
        force[:, -1] -= mgl * sp
        e = np.zeros(nq)
        e[-1] = 1.0
        coupling = np.outer(h, e) + np.outer(e, h)
        mk = (so["mass_const"][None] + (j_o * sp**2)[:, None, None] * np.outer(g, g)[None]
              + (ml_c * cp)[:, None, None] * coupling[None])
        qdd = np.linalg.solve(mk, force[:, :, None])[:, :, 0]          # M(φ) q̈ = F − K q − C q̇ + f_gyro − …
        r = gyro.copy()
        r[:, -1] -= mgl * (sp - phi)
        r -= (j_o * sp**2)[:, None] * (qdd @ g)[:, None] * g[None, :]
        r -= (ml_c * (cp - 1.0))[:, None] * (qdd @ coupling.T)
        return r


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


@dataclass(frozen=True)
class PayloadEstimate:
    """A maximum-likelihood payload estimate and its Cramér–Rao bound (read-only).

    Attributes
    ----------
    frequency_hz : float
        Estimated floating frequency f̂ (Hz).
    sigma_hz : float
        Cramér–Rao σ of f̂ (Hz) from the Fisher information at f̂ (x_0 and the extras marginalised).
    log_likelihood : float
        ℓ(p̂) of eq. (3).
    chi2 : float
        Σ |W residual|² at the estimate (expected ≈ n_residuals − n_parameters if the model holds).
    n_residuals : int
        Valid scalar measurements used (3 per sample, 1 per sample with a dropped vision frame).
    n_parameters : int
        Nonlinear parameters + nuisance initial state dimension.
    n_samples : int
    duration_s : float
        Length of the record (s).
    band_hz : tuple of float
        Search band (Hz).
    at_band_edge : bool
        The estimate lies on the band's edge (no interior maximum: not an identification).
    converged : bool
        Gauss–Newton met its tolerance within the iteration limit.
    evaluations : int
        Model evaluations spent.
    names : tuple of str
        Parameters estimated: 'frequency_hz' then any of ``EXTRA_PARAMETERS``.
    values, sigmas : tuple of float
        Their estimates and Cramér–Rao σ (the extras as relative errors).
    pendulum_amplitude_rad : float
        Swing amplitude √(φ_0² + (φ̇_0/ω)²) implied by the estimated state at the record's start (rad).
    """

    frequency_hz: float
    sigma_hz: float
    log_likelihood: float
    chi2: float
    n_residuals: int
    n_parameters: int
    n_samples: int
    duration_s: float
    band_hz: tuple[float, float]
    at_band_edge: bool
    converged: bool
    evaluations: int
    names: tuple[str, ...]
    values: tuple[float, ...]
    sigmas: tuple[float, ...]
    pendulum_amplitude_rad: float

    @property
    def relative_sigma(self) -> float:
        """σ / f̂."""
        return self.sigma_hz / self.frequency_hz

    @property
    def reduced_chi2(self) -> float:
        """chi2 per degree of freedom (≈ 1 when the model and the noise levels hold)."""
        dof = self.n_residuals - self.n_parameters
        return self.chi2 / dof if dof > 0 else math.nan

    def ready(self, rel_3sigma: float = 0.03) -> bool:
        """True when the estimate is an interior, converged maximum with 3σ/f̂ <= ``rel_3sigma``."""
        return bool(self.converged and not self.at_band_edge and math.isfinite(self.sigma_hz)
                    and 3.0 * self.relative_sigma <= rel_3sigma)

    def to_dict(self) -> dict:
        return {"frequency_hz": self.frequency_hz, "sigma_hz": self.sigma_hz,
                "log_likelihood": self.log_likelihood, "chi2": self.chi2, "n_residuals": self.n_residuals,
                "n_parameters": self.n_parameters, "n_samples": self.n_samples, "duration_s": self.duration_s,
                "band_hz": list(self.band_hz), "at_band_edge": self.at_band_edge, "converged": self.converged,
                "evaluations": self.evaluations, "names": list(self.names), "values": list(self.values),
                "sigmas": list(self.sigmas), "pendulum_amplitude_rad": self.pendulum_amplitude_rad}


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


class EstimateJob:
    """A payload estimate in progress: ``advance(n)`` until it returns the result (``done`` is then True).

    Made by ``PayloadEstimator.start``. The work is counted in model evaluations (the unit of
    ``advance``), not in time, so that a loop that spreads an estimate over its control periods stays
    deterministic (``flexarm.adapt.realtime``).
    """

    def __init__(self, work: Generator[int, None, PayloadEstimate]) -> None:
        self._work = work
        self.result: PayloadEstimate | None = None
        self.evaluations = 0

    @property
    def done(self) -> bool:
        return self.result is not None

    def advance(self, evaluations: int | None = 1) -> PayloadEstimate | None:
        """Advance by ``evaluations`` model evaluations (and the cheaper steps between them; None: to the end);
        the result once finished, else None."""
        if self.result is not None:
            return self.result
        if evaluations is not None and (isinstance(evaluations, bool) or not isinstance(evaluations, int)
                                        or evaluations < 1):
            raise ParameterError(f"evaluations must be a positive integer or None, got {evaluations!r}")
        target = math.inf if evaluations is None else self.evaluations + evaluations
        while self.evaluations < target:
            try:
                self.evaluations += next(self._work)
            except StopIteration as stop:
                self.result = stop.value
                return self.result
        return None

    def run(self) -> PayloadEstimate:
        """Finish the job at once."""
        result = self.advance(None)
        if result is None:  # pragma: no cover - advance(None) runs the generator to its end
            raise RuntimeError("the estimate did not finish")
        return result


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
        s = apparatus.sensors
        default = (2.0 * math.pi / s.encoder_counts_per_rev / math.sqrt(12.0), s.vision_position_noise_m,
                   s.vision_yaw_noise_rad)
        sig = np.asarray(default if noise is None else noise, dtype=float)
        if sig.shape != (3,) or not np.all(np.isfinite(sig)) or not np.all(sig > 0):
            raise ParameterError(f"noise must be three positive standard deviations, got {noise!r}")
        self.noise = tuple(float(v) for v in sig)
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
        y = np.asarray(y, dtype=float)
        u = np.asarray(u, dtype=float)
        if y.ndim != 2 or y.shape[1] != 3:
            raise DataError(f"y must have shape (n, 3) [hub angle, payload position, yaw], got {y.shape}")
        if u.shape != (y.shape[0],):
            raise DataError(f"u must have shape ({y.shape[0]},) like y's rows, got {u.shape}")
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
    def _jacobian(self, fit: _Fit, rec: _Record, rem: np.ndarray | None):
        """J̃ = (I − P_O) W ∂ŷ/∂p at fixed x_0 (central differences), shape (m, n_p).

        A generator: yields 1 per model evaluation, returns J̃.
        """
        cols = []
        for i in range(fit.p.size):
            h = 1e-6 * fit.p[0] if i == 0 else 1e-5
            resp = []
            for sgn in (1.0, -1.0):
                q = fit.p.copy()
                q[i] += sgn * h
                basis, yuw = self._response(q, rec, rem)
                resp.append(basis @ fit.x0 + yuw)
                yield 1
            cols.append((resp[0] - resp[1]) / (2.0 * h))
        jac = np.column_stack(cols)
        scale = np.linalg.norm(fit.basis, axis=0)
        scale[scale == 0] = 1.0
        proj, *_ = np.linalg.lstsq(fit.basis / scale, jac, rcond=1e-12)
        return jac - (fit.basis / scale) @ proj

    def _gauss_newton(self, fit: _Fit, rec: _Record, rem: np.ndarray | None, max_step: float):
        """Gauss–Newton on the projected residual from ``fit``; yields evaluation counts, returns (fit, ok)."""
        lo, hi = self.band_hz
        for _ in range(self.max_iterations):
            jac = yield from self._jacobian(fit, rec, rem)
            step, *_ = np.linalg.lstsq(jac, fit.residual, rcond=1e-12)     # J̃ Δp ≈ r
            if abs(step[0]) > max_step:
                step *= max_step / abs(step[0])
            for _ in range(8):                                               # halve until the cost drops
                q = fit.p + step
                q[0] = min(max(q[0], lo), hi)
                trial = self._fit(q, rec, rem)
                yield 1
                if trial.cost <= fit.cost * (1.0 + 1e-12):
                    break
                step *= 0.5
            else:
                return fit, abs(step[0]) <= 1e3 * self.rtol * fit.p[0]
            moved = abs(trial.p[0] - fit.p[0])
            fit = trial
            if moved <= self.rtol * fit.p[0]:
                return fit, True
        return fit, False

    def _work(self, rec: _Record, start_hz: float | None) -> Generator[int, None, PayloadEstimate]:
        lo, hi = self.band_hz
        n_extra = len(self.extras)
        evaluations = 0
        duration = rec.n * self.dt
        max_step = self.grid_cycles / duration
        rem = None
        if start_hz is None:
            grid = np.linspace(lo, hi, max(3, math.ceil((hi - lo) / max_step) + 1))
            costs = np.empty(grid.size)
            for i, f in enumerate(grid):
                costs[i] = self._fit(np.concatenate([[f], np.zeros(n_extra)]), rec).cost
                evaluations += 1
                yield 1
            f0 = float(grid[int(np.argmin(costs))])
            max_step = float(grid[1] - grid[0])
        else:
            f0 = min(max(float(start_hz), lo), hi)
        fit = self._fit(np.concatenate([[f0], np.zeros(n_extra)]), rec)
        evaluations += 1
        yield 1
        converged = False
        best = (fit, rem, False)
        relax = 1.0
        for stage in range((self.picard_iterations if self.nonlinear else 0) + 1):
            previous = fit.p[0]
            if stage > 0:
                # the truth's nonlinear terms along the fitted trajectory: r ← r + α (R(x̂) − r)
                states = self._trajectory(fit, rec, rem)
                yield 0
                new = self.model.remainder(float(fit.p[0]), self._extras_tuple(fit.p), states, rec.u)
                rem = new if rem is None else rem + relax * (new - rem)
                yield 0
                fit = self._fit(fit.p, rec, rem)
                evaluations += 1
                yield 1
            gn = self._gauss_newton(fit, rec, rem, max_step)
            while True:
                try:
                    count = next(gn)
                except StopIteration as stop:
                    fit, converged = stop.value
                    break
                evaluations += count
                yield count
            if stage > 1 and fit.cost > best[0].cost:
                # the refit explains the data worse: back to the best one, with a shorter step
                fit, rem, converged = best
                relax *= 0.5
                if relax < _MIN_RELAXATION:
                    break
                continue
            best = (fit, rem, converged)
            if stage > 0 and abs(fit.p[0] - previous) <= 1e2 * self.rtol * fit.p[0]:
                break
        fit, rem, converged = best
        jac_work = self._jacobian(fit, rec, rem)
        while True:
            try:
                evaluations += next(jac_work)
                yield 1
            except StopIteration as stop:
                jac = stop.value
                break
        fisher = jac.T @ jac                                                 # F = J̃ᵀ J̃
        try:
            cov = np.linalg.inv(fisher)
            sig = np.sqrt(np.clip(np.diag(cov), 0.0, None))
            sig[~np.isfinite(sig)] = math.inf
        except np.linalg.LinAlgError:
            sig = np.full(fit.p.size, math.inf)
        f_hat = float(fit.p[0])
        edge = min(f_hat - lo, hi - f_hat) <= 1e-6 * f_hat
        nq = self.model.n_q
        omega = 2.0 * math.pi * f_hat
        amp = math.hypot(fit.x0[nq - 1], fit.x0[2 * nq - 1] / omega)
        return PayloadEstimate(
            frequency_hz=f_hat, sigma_hz=float(sig[0]), log_likelihood=self._log_likelihood(fit.cost, rec),
            chi2=fit.cost, n_residuals=int(rec.yw.size), n_parameters=int(fit.p.size + self.model.n_states),
            n_samples=rec.n, duration_s=duration, band_hz=self.band_hz, at_band_edge=bool(edge),
            converged=bool(converged), evaluations=evaluations, names=("frequency_hz", *self.extras),
            values=tuple(float(v) for v in fit.p), sigmas=tuple(float(v) for v in sig),
            pendulum_amplitude_rad=float(amp))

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
        return EstimateJob(self._work(rec, start_hz))

    def estimate(self, y, u, *, start_hz: float | None = None) -> PayloadEstimate:
        """The whole estimate at once (``start(y, u).run()``); see ``start`` for the arguments."""
        return self.start(y, u, start_hz=start_hz).run()
