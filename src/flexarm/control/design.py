"""Discrete LQG design for end-point control (physics.md §6 and §7).

The design model is a modal truncation of the linear arm–payload model (rigid-body mode, the pendulum mode
for a free pendulum, and the lowest flexible modes), discretised with a zero-order hold at the control
rate and augmented with the vision latency: the vision outputs (payload position and yaw) reach the
controller ``vision_latency_frames`` samples late, the encoder at once.

    x_{k+1} = A x_k + B u_k + G w_k,     y_k = C x_k + v_k          (design model, discrete)
    u_k = u_ff,k − K (x̂_k − x_ref,k)                               (regulator)
    x̂_{k+1} = A x̂_k + B u_k + L (y_k − C x̂_k)                     (predictor Kalman filter)

The predictor form means u_k uses measurements up to k − 1 only (the computation delay of physics.md §1.2).
K comes from ``control.dlqr``, L from ``control.dlqe`` (whose estimator is exactly this predictor), with the
Riccati solver named (``RICCATI_METHODS``): SciPy's ``solve_discrete_are`` by default, whether or not slycot is
installed (python-control would otherwise pick slycot when it is importable, and slycot's ``sg02ad`` cannot
order the Schur form of the rate-augmented regulator equation of the robust nominal and most robust bank
designs). ``riccati='slycot'``
asks for slycot's solver where it can solve the equation; both solve the same equation, and the designs agree
to the tolerance ``tests/control/test_design.py`` states.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

import control

from .._threads import single_blas_thread
from ..errors import ParameterError
from ..params import Apparatus, Payload
from ..plant.linear import linearize

__all__ = [
    "NOMINAL_RECIPES",
    "PENDULUM_RECIPES",
    "RICCATI_METHODS",
    "DesignModel",
    "EstimatorNoise",
    "LQGDesign",
    "RegulatorWeights",
    "design_lqg",
    "design_model",
    "nominal_design",
    "pendulum_design",
]

RICCATI_METHODS = ("scipy", "slycot")
"""The Riccati solvers ``design_lqg`` can name (python-control's ``method=``): 'scipy' (the default,
``scipy.linalg.solve_discrete_are``) or 'slycot' (SLICOT's ``sb02od``/``sg02ad``, when slycot is installed)."""

PHYSICAL_NAMES = ("theta", "y_pad", "psi_pad", "theta_dot", "y_pad_dot", "psi_pad_dot")


@dataclass(frozen=True, eq=False)
class DesignModel:
    """A discrete-time design model with named modal states and the vision delay chain.

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, 1)
        Motor torque input (N·m).
    G : ndarray, shape (n, n_w)
        Process-noise inputs, in the order of ``noise_names``: torque (N·m), tip force (N), pivot torque
        (N·m; free pendulum only), then one unit modal force per flexible mode (``flex1``, ``flex2``, …:
        the direction in which an error of the beam's stiffness acts on the modal equations).
    C : ndarray, shape (3, n)
        Measured outputs [hub angle, payload tangential position (delayed), payload yaw (delayed)].
    C_pad, C_phi : ndarray, shape (n,)
        Current (undelayed) payload tangential position and pendulum angle (zero row for a rigid payload),
        for the regulator weights.
    physical : ndarray, shape (6, n)
        Map from the state to [theta, y_pad, psi_pad] and their rates (the basis-independent coordinates
        used for bumpless swaps between designs).
    dt : float
    n_modal : int
        Number of modal (position + rate) states before the delay chain.
    rigid_gain : float
        Φ_r[theta]: hub angle per unit rigid-body modal coordinate (mass-normalised, so the rigid-body
        inertia is 1 / rigid_gain²).
    modal_frequencies_hz : ndarray
        Undamped frequencies of the retained modes (0 for the rigid-body mode).
    payload : Payload
    state_names, noise_names : tuple of str
    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    C: np.ndarray
    C_pad: np.ndarray
    C_phi: np.ndarray
    physical: np.ndarray
    dt: float
    n_modal: int
    rigid_gain: float
    modal_frequencies_hz: np.ndarray
    payload: Payload
    state_names: tuple[str, ...]
    noise_names: tuple[str, ...]

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def rigid_inertia(self) -> float:
        """Rigid-body inertia about the hub, kg·m²."""
        return 1.0 / self.rigid_gain**2

    def to_control(self):
        """The model as a discrete python-control ``StateSpace`` (inputs: torque, then the noise inputs)."""
        return control.ss(self.A, np.hstack([self.B, self.G]), self.C, 0, self.dt,
                          states=list(self.state_names), inputs=["torque", *[f"w_{n}" for n in self.noise_names]],
                          outputs=["theta", "y_pad", "psi_pad"])


@single_blas_thread
def design_model(apparatus: Apparatus, payload: Payload, *, n_flexible: int = 2, n_basis_modes: int = 6,
                 latency_frames: int | None = None) -> DesignModel:
    """The discrete design model of physics.md §6.2 (rigid payload) or §7 (free pendulum).

    Parameters
    ----------
    apparatus, payload : the arm and what it carries (a locked pendulum is designed as locked at its angle).
    n_flexible : int, default 2
        Flexible arm modes kept (hub free: 17.40 and 40.67 Hz in R1).
    n_basis_modes : int, default 6
        Beam modes of the linear model the truncation starts from.
    latency_frames : int, optional
        Vision latency in samples (default: ``apparatus.sensors.vision_latency_frames``).
    """
    if isinstance(n_flexible, bool) or not isinstance(n_flexible, int) or n_flexible < 0:
        raise ParameterError(f"n_flexible must be a non-negative integer, got {n_flexible!r}")
    lat = apparatus.sensors.vision_latency_frames if latency_frames is None else latency_frames
    if isinstance(lat, bool) or not isinstance(lat, int) or lat < 0:
        raise ParameterError(f"latency_frames must be a non-negative integer, got {lat!r}")
    lin = linearize(apparatus, payload, n_modes=max(n_basis_modes, n_flexible + 1))
    model = lin.model
    nq = lin.n_states // 2
    keep = list(range(nq))
    dyn = payload.is_dynamic
    # Second-order matrices of the linearisation (recovered from A: M⁻¹K and M⁻¹C; M from the model).
    mass = model.mass_matrix(0.0) if dyn else model.locked_mass_matrix(payload.lock_angle_rad)
    stiff = -mass @ lin.A[nq:, :nq]
    damp = -mass @ lin.A[nq:, nq:]
    lam, phi = scipy.linalg.eigh(0.5 * (stiff + stiff.T), 0.5 * (mass + mass.T))
    order = np.argsort(lam)
    lam, phi = lam[order], phi[:, order]
    n_keep = 1 + (1 if dyn else 0) + n_flexible
    lam, phi = np.clip(lam[:n_keep], 0.0, None), phi[:, :n_keep]
    lam[0] = 0.0  # the rigid-body mode
    if phi[0, 0] < 0:
        phi[:, 0] *= -1.0
    # Modal second-order system: η̈ + Φᵀ C Φ η̇ + Λ η = Φᵀ F w
    c_modal = phi.T @ damp @ phi
    forces = np.zeros((nq, 3))
    forces[0, 0] = 1.0  # motor or disturbance torque at the hub
    forces[:, 1] = model.p_pad[keep]  # tangential force at the pad CG
    if dyn:
        forces[-1, 2] = 1.0  # disturbance torque about the pendulum pivot
    f_modal = phi.T @ forces
    n = n_keep
    a_c = np.zeros((2 * n, 2 * n))
    a_c[:n, n:] = np.eye(n)
    a_c[n:, :n] = -np.diag(lam)
    a_c[n:, n:] = -c_modal
    n_rigid = 1 + (1 if dyn else 0)
    b_c = np.zeros((2 * n, 3 + n_flexible))
    b_c[n:, :3] = f_modal
    b_c[n + n_rigid:, 3:] = np.eye(n_flexible)  # unit modal forces on the flexible modes
    # Physical outputs of the modal state.
    out_q = np.zeros((4, nq))
    out_q[0, 0] = 1.0
    out_q[1] = model.p_pad[keep]
    out_q[2] = model.g_yaw[keep]
    if dyn:
        out_q[3, -1] = 1.0
    out_modal = out_q @ phi  # (4, n)
    dt = apparatus.timing.dt
    # ZOH discretisation of [A_c, B_c] in one matrix exponential.
    n_in = b_c.shape[1]
    aug = np.zeros((2 * n + n_in, 2 * n + n_in))
    aug[: 2 * n, : 2 * n] = a_c
    aug[: 2 * n, 2 * n:] = b_c
    e = scipy.linalg.expm(aug * dt)
    a_d, b_d = e[: 2 * n, : 2 * n], e[: 2 * n, 2 * n:]
    # Vision delay chain: 2 channels × lat stages appended after the modal states.
    nd = 2 * lat
    nx = 2 * n + nd
    a = np.zeros((nx, nx))
    a[: 2 * n, : 2 * n] = a_d
    c_vis = np.zeros((2, nx))
    c_vis[:, :n] = out_modal[1:3]
    if lat > 0:
        a[2 * n: 2 * n + 2, :] = c_vis  # first stage takes the current vision outputs
        for s in range(1, lat):
            i = 2 * n + 2 * s
            a[i: i + 2, i - 2: i] = np.eye(2)
    b = np.zeros((nx, 1))
    b[: 2 * n, 0] = b_d[:, 0]
    base = [0, 1, 2] if dyn else [0, 1]
    g = np.zeros((nx, len(base) + n_flexible))
    g[: 2 * n] = b_d[:, base + list(range(3, n_in))]
    c = np.zeros((3, nx))
    c[0, :n] = out_modal[0]
    if lat > 0:
        c[1:, nx - 2: nx] = np.eye(2)
    else:
        c[1:] = c_vis
    c_pad = np.zeros(nx)
    c_pad[:n] = out_modal[1]
    c_phi = np.zeros(nx)
    c_phi[:n] = out_modal[3]
    physical = np.zeros((6, nx))
    physical[:3, :n] = out_modal[:3]
    physical[3:, n: 2 * n] = out_modal[:3]
    mode_names = ["rigid", *(["pendulum"] if dyn else []), *[f"flex{i + 1}" for i in range(n_flexible)]]
    names = (*[f"q_{m}" for m in mode_names], *[f"qdot_{m}" for m in mode_names],
             *[f"vision_{ch}_lag{s + 1}" for s in range(lat) for ch in ("y_pad", "psi_pad")])
    return DesignModel(
        A=a, B=b, G=g, C=c, C_pad=c_pad, C_phi=c_phi, physical=physical, dt=dt, n_modal=2 * n,
        rigid_gain=float(out_modal[0, 0]), modal_frequencies_hz=np.sqrt(lam) / (2 * np.pi), payload=payload,
        state_names=names,
        noise_names=(*("torque", "force", "pivot")[: len(base)], *[f"flex{i + 1}" for i in range(n_flexible)]),
    )


@dataclass(frozen=True)
class RegulatorWeights:
    """LQR weights per unit time: J = ∫ (q_y y_P² + q_phi phi² + q_flex Σ η̇_i² + r u²) dt (+ eps |x|²),
    physics.md §6.2, §7.

    ``q_flex`` weighs the flexible modes' modal velocities (mass-normalised modes: Σ η̇_i² is twice their
    kinetic energy), so that the regulator damps the beam rather than only the payload position.
    ``r_rate`` (optional) adds a weight on the torque increment per sample, Σ r_rate T_s (u_k − u_{k−1})²:
    the regulator then carries the last torque as a state, and the controller rolls off at high frequency
    (it no longer passes sensor noise straight to the motor).
    """

    q_y: float = 1e7
    q_phi: float = 0.0
    r: float = 1.0
    eps: float = 1e-9
    r_rate: float | None = None
    q_flex: float = 0.0


@dataclass(frozen=True)
class EstimatorNoise:
    """Kalman-filter noise model (physics.md §6.2, §7).

    Process noise standard deviations of continuous white noise (intensity σ², entering the discrete filter
    as σ²/T_s): hub torque (N·m), tangential tip force (N), pendulum pivot torque (N·m; free pendulum only),
    and a fictitious modal force on each flexible mode (``flex``, mass-normalised units): the beam's
    stiffness error δEI acts on the modal equations as δΛ η, along those same inputs, so noise there keeps
    the estimator from trusting the modes' frequencies (Tahk & Speyer, IEEE TAC 1987).
    Measurement noise standard deviations per sample: hub angle (rad), payload position (m), yaw (rad).
    """

    torque: float = 0.3
    force: float = 0.03
    pivot: float = 0.0
    measurement: tuple[float, float, float] = (1e-3, 2e-3, 1e-2)
    flex: float = 0.0


@dataclass(frozen=True, eq=False)
class LQGDesign:
    """A discrete LQG design: the model, the regulator gain K and the predictor Kalman gain L.

    Attributes
    ----------
    model : DesignModel
    K : ndarray, shape (1, n)
    L : ndarray, shape (n, 3)
    S : ndarray, shape (n, n)       regulator Riccati solution
    P : ndarray, shape (n, n)       estimator Riccati solution (predicted error covariance)
    Q, R, W, V : ndarray            the weights and noise covariances used
    weights : RegulatorWeights
    noise : EstimatorNoise
    estimator : str                 'predictor' (u_k uses measurements up to k − 1)

    With ``weights.r_rate`` set, K has shape (1, n + 1): the law is u_k = u_{k−1} − K [x̂_k; u_{k−1}] in
    deviation from the reference (``rate_state`` is True).
    """

    model: DesignModel
    K: np.ndarray
    L: np.ndarray
    S: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    W: np.ndarray
    V: np.ndarray
    weights: RegulatorWeights
    noise: EstimatorNoise
    estimator: str = "predictor"
    label: str = field(default="")

    @property
    def rate_state(self) -> bool:
        """True when the last torque is a regulator state (input-rate weighting)."""
        return self.K.shape[1] == self.model.n_states + 1

    def regulator_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of the system the regulator was designed for (augmented with u_{k−1} if rate-weighted)."""
        m = self.model
        if not self.rate_state:
            return m.A, m.B
        n = m.n_states
        a = np.block([[m.A, m.B], [np.zeros((1, n)), np.ones((1, 1))]])
        b = np.vstack([m.B, np.ones((1, 1))])
        return a, b

    def regulator_poles(self) -> np.ndarray:
        a, b = self.regulator_matrices()
        return np.linalg.eigvals(a - b @ self.K)

    def estimator_poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.model.A - self.L @ self.model.C)


@single_blas_thread
def design_lqg(model: DesignModel, weights: RegulatorWeights | None = None, noise: EstimatorNoise | None = None,
               *, label: str = "", riccati: str = "scipy") -> LQGDesign:
    """LQR gain and steady-state predictor Kalman gain for ``model`` (python-control ``dlqr`` / ``dlqe``).

    Parameters
    ----------
    model : DesignModel
    weights : RegulatorWeights, optional
    noise : EstimatorNoise, optional
    label : str
    riccati : {'scipy', 'slycot'}
        The solver of both discrete algebraic Riccati equations (python-control's ``method=``). 'scipy'
        (default) works with or without slycot installed; 'slycot' needs slycot.

    Raises
    ------
    ParameterError
        A bad weight or noise level, or ``riccati`` not one of ``RICCATI_METHODS``.
    ImportError
        ``riccati='slycot'`` without slycot installed.
    """
    if riccati not in RICCATI_METHODS:
        raise ParameterError(f"riccati must be one of {RICCATI_METHODS}, got {riccati!r}")
    if riccati == "slycot":
        import slycot  # noqa: F401  (python-control would otherwise fall back to scipy silently)
    w = RegulatorWeights() if weights is None else weights
    nz = EstimatorNoise() if noise is None else noise
    for name in ("q_y", "q_phi", "r", "eps", "q_flex"):
        v = getattr(w, name)
        if not np.isfinite(v) or v < 0 or (name == "r" and v == 0):
            raise ParameterError(f"weights.{name} must be {'> 0' if name == 'r' else '>= 0'} and finite, got {v!r}")
    meas = np.asarray(nz.measurement, dtype=float)
    if meas.shape != (3,) or not np.all(meas > 0):
        raise ParameterError(f"noise.measurement must be three positive standard deviations, got {nz.measurement!r}")
    dt, n = model.dt, model.n_states
    # Per-sample weights of the per-unit-time cost (physics.md §6.2: Q = q_y T_s C_yPᵀ C_yP, R = r T_s).
    q = dt * (w.q_y * np.outer(model.C_pad, model.C_pad) + w.q_phi * np.outer(model.C_phi, model.C_phi))
    q += w.eps * np.eye(n)
    flex_rates = [i for i, name in enumerate(model.state_names) if name.startswith("qdot_flex")]
    q[flex_rates, flex_rates] += dt * w.q_flex
    r = np.array([[w.r * dt]])
    if w.r_rate is None:
        k, s, _ = control.dlqr(model.A, model.B, q, r, method=riccati)
    else:
        if not (np.isfinite(w.r_rate) and w.r_rate > 0):
            raise ParameterError(f"weights.r_rate must be > 0 and finite, got {w.r_rate!r}")
        # State [x; u_{k−1}], input Δu_k: x+ = A x + B (u_{k−1} + Δu), u_k = u_{k−1} + Δu.
        a_aug = np.block([[model.A, model.B], [np.zeros((1, n)), np.ones((1, 1))]])
        b_aug = np.vstack([model.B, np.ones((1, 1))])
        q = scipy.linalg.block_diag(q, r)  # the torque itself keeps its weight r T_s
        r = np.array([[w.r_rate * dt]])
        k, s, _ = control.dlqr(a_aug, b_aug, q, r, method=riccati)
    per_name = {"torque": nz.torque, "force": nz.force, "pivot": nz.pivot}
    sig = np.array([per_name.get(name, nz.flex) for name in model.noise_names])
    if np.any(sig < 0):
        raise ParameterError(f"process noise standard deviations must be >= 0, got {sig!r}")
    wcov = np.diag(sig**2 / dt)  # continuous intensity σ² → discrete covariance σ²/T_s
    vcov = np.diag(meas**2)
    # dlqe(A, I, C, G W Gᵀ, V): the same filter, with the process covariance symmetrised explicitly
    # (python-control rejects a G W Gᵀ that rounding has left a few ulp from symmetric).
    gwg = model.G @ wcov @ model.G.T
    ell, p, _ = control.dlqe(model.A, np.eye(n), model.C, 0.5 * (gwg + gwg.T), vcov, method=riccati)
    return LQGDesign(model=model, K=np.asarray(k), L=np.asarray(ell), S=np.asarray(s), P=np.asarray(p), Q=q, R=r,
                     W=wcov, V=vcov, weights=w, noise=nz, label=label)


NOMINAL_RECIPES = ("robust", "physics-md")


def nominal_design(apparatus: Apparatus, *, recipe: str = "robust") -> LQGDesign:
    """The nominal controller, designed for a rigid payload (the bob lumped at the pivot).

    Parameters
    ----------
    recipe : {'robust', 'physics-md'}
        'physics-md' is physics.md §6.2 as printed: rigid + 2 flexible modes, the one-frame vision delay,
        q_y = 1e7, r = 1; process noise 0.3 N·m torque and 0.03 N tip force; measurement noise 1e-3 rad,
        2e-3 m, 1e-2 rad. It reproduces §5.2's Figure 4 numbers, but it controls the first beam mode's
        phase through the one-frame-late camera, and a 10 % error of the beam's stiffness moves that mode
        far enough to flip the sign of that feedback: unstable at EI −10 %.

        'robust' (default) holds on the whole default ``flexarm.control.robustness.UncertaintySet`` (EI,
        pad mass, hub inertia, bob mass ±20 %, hub friction 0–0.05 N·m·s, vision latency 1–2 frames): every
        pole decays at 1/s or faster except the payload branch, which stays in the critical region. It
        damps the beam through the hub encoder, which has no latency, and rolls the vision channels off:
        the same design model with a two-frame vision delay (the longer latency; the shorter one is then a
        phase lead the loop tolerates); q_y = 1.5e7, r = 1, a torque-rate weight r_rate = 0.8 (roll-off),
        q_flex = 100 on the flexible modes' modal velocities; process noise 0.6 N·m torque, 0.004 N tip
        force and a fictitious modal force of 6 on each flexible mode (EI uncertainty, Tahk–Speyer);
        measurement noise 1.6e-4 rad, 8e-3 m, 0.7 rad (the yaw channel is practically not used). The
        tuning and its evidence are in docs/robust-designs.md.
    """
    if recipe not in NOMINAL_RECIPES:
        raise ParameterError(f"recipe must be one of {NOMINAL_RECIPES}, got {recipe!r}")
    if recipe == "physics-md":
        return design_lqg(design_model(apparatus, Payload.rigid()), RegulatorWeights(), EstimatorNoise(),
                          label="nominal (rigid payload, physics-md)")
    weights = RegulatorWeights(q_y=1.5e7, r=1.0, r_rate=0.8, q_flex=100.0)
    noise = EstimatorNoise(torque=0.6, force=0.004, measurement=(1.6e-4, 8e-3, 0.7), flex=6.0)
    lat = max(2, apparatus.sensors.vision_latency_frames)
    return design_lqg(design_model(apparatus, Payload.rigid(), latency_frames=lat), weights, noise,
                      label="nominal (rigid payload, robust)")


PENDULUM_RECIPES = ("robust", "rate-weighted", "physics-md")
RATE_WEIGHTED_SPLIT_HZ = 1.55
"""Floating frequency (Hz) at which the 'rate-weighted' recipe changes from its low-band to its high-band
setting."""

ROBUST_BANK_BANDS: tuple[tuple[float, float, RegulatorWeights, EstimatorNoise], ...] = (
    (1.2, 1.35,  # tuned at 1.2 Hz
     RegulatorWeights(q_y=3.4e7, q_phi=1.7e5, r_rate=0.28, q_flex=0.012),
     EstimatorNoise(torque=0.036, force=0.012, pivot=0.015, flex=5.1, measurement=(0.00026, 0.018, 0.093))),
    (1.35, 1.85,  # tuned at 1.85 Hz
     RegulatorWeights(q_y=1.4e6, q_phi=2.5e3, r_rate=0.55, q_flex=8.3e4),
     EstimatorNoise(torque=0.09, force=0.044, pivot=0.0086, flex=0.18, measurement=(0.0037, 0.022, 0.92))),
    (1.85, 2.35,  # tuned at 2.3 Hz
     RegulatorWeights(q_y=2.4e6, q_phi=3.8e3, r_rate=1.5e2, q_flex=1.9e4),
     EstimatorNoise(torque=0.11, force=0.79, pivot=0.023, flex=0.082, measurement=(0.0006, 0.0078, 0.074))),
    (2.35, 2.5,  # tuned at 2.5 Hz
     RegulatorWeights(q_y=1e6, q_phi=3.9e3, r_rate=2.8e2, q_flex=3.6e4),
     EstimatorNoise(torque=0.27, force=0.91, pivot=0.017, flex=0.051, measurement=(0.00041, 0.016, 0.07))),
)
"""The 'robust' bank recipe: (lowest Hz, highest Hz, weights, noise) of each band of floating frequencies. Each
band's settings were tuned on R1 by differential evolution at one frequency against the default
``flexarm.control.robustness.UncertaintySet`` and pass it across their band (docs/robust-designs.md)."""


def robust_bank_settings(floating_frequency_hz: float) -> tuple[RegulatorWeights, EstimatorNoise]:
    """The 'robust' recipe's (weights, noise) for one floating frequency: its band's (the nearest band's
    outside them)."""
    f = float(floating_frequency_hz)
    inside = [band for band in ROBUST_BANK_BANDS if band[0] - 1e-9 <= f <= band[1] + 1e-9]
    band = inside[0] if inside else min(ROBUST_BANK_BANDS, key=lambda b: min(abs(f - b[0]), abs(f - b[1])))
    return band[2], band[3]


def pendulum_design(apparatus: Apparatus, floating_frequency_hz: float, *, recipe: str = "robust") -> LQGDesign:
    """The LQG for a free pendulum of the given floating frequency (physics.md §7).

    Parameters
    ----------
    recipe : {'robust', 'rate-weighted', 'physics-md'}
        'physics-md' is the recipe of physics.md §7 as printed: q_y = 1e7, q_phi = 1e6 per rad², r = 1;
        process noise 0.3 N·m torque, 0.3 N tip force, 0.03 N·m about the pivot; the measurement noise
        of §6.2. Its linear closed loop reproduces the §7 robustness table, but its gain at the Nyquist
        frequency is about 25,000 N·m/rad on the encoder, so the encoder's quantum (3.8e-4 rad) and the
        vision noise alone drive the torque to its ±10 N·m limit.

        'rate-weighted' (the default before the robust designs) adds a weight on the torque increment
        (``RegulatorWeights.r_rate``) to roll the controller off; design measurement noise 3e-3 rad,
        6e-3 m, 3e-2 rad; process noise 0.3 N·m torque, 0.03 N tip force; below 1.55 Hz q_y = 1e7,
        q_phi = 1e5, r_rate = 100, pivot noise 0.1 N·m; from 1.55 Hz q_y = 3e7, q_phi = 1e5, r_rate = 10,
        pivot noise 0.03 N·m. It is unstable on part of the default uncertainty set (a 10–20 % softer beam).

        'robust' (default) is designed, like the robust nominal, with a two-frame vision delay, weights on
        the flexible modes' modal velocities (q_flex) and fictitious modal forces on them (Tahk–Speyer),
        and its settings are set per band of floating frequencies (``ROBUST_BANK_BANDS``). Every design of
        the default grid passes ``flexarm.control.robustness.robustness`` on the default uncertainty set,
        and its regulator stays stable when the motor's saturation scales its command by any factor in
        [0.1, 1] (so saturation alone cannot turn the loop into a limit cycle).
    """
    if recipe not in PENDULUM_RECIPES:
        raise ParameterError(f"recipe must be one of {PENDULUM_RECIPES}, got {recipe!r}")
    payload = Payload.pendulum(floating_frequency_hz)
    if recipe == "robust":
        weights, noise = robust_bank_settings(floating_frequency_hz)
        lat = max(2, apparatus.sensors.vision_latency_frames)
        return design_lqg(design_model(apparatus, payload, latency_frames=lat), weights, noise,
                          label=f"pendulum {floating_frequency_hz:.2f} Hz (robust)")
    model = design_model(apparatus, payload)
    if recipe == "physics-md":
        weights = RegulatorWeights(q_y=1e7, q_phi=1e6)
        noise = EstimatorNoise(torque=0.3, force=0.3, pivot=0.03)
    elif floating_frequency_hz < RATE_WEIGHTED_SPLIT_HZ:
        weights = RegulatorWeights(q_y=1e7, q_phi=1e5, r=1.0, r_rate=100.0)
        noise = EstimatorNoise(torque=0.3, force=0.03, pivot=0.1, measurement=(3e-3, 6e-3, 3e-2))
    else:
        weights = RegulatorWeights(q_y=3e7, q_phi=1e5, r=1.0, r_rate=10.0)
        noise = EstimatorNoise(torque=0.3, force=0.03, pivot=0.03, measurement=(3e-3, 6e-3, 3e-2))
    return design_lqg(model, weights, noise, label=f"pendulum {floating_frequency_hz:.2f} Hz ({recipe})")
