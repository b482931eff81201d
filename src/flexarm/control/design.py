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
from .reduction import DesignModel, design_model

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
