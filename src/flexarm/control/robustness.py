"""Robustness of an LQG design over a set of plants: closed-loop poles, disk margins, noise-driven torque.

A design is accepted only when it passes on every plant of an uncertainty set, and the check can fail:

    every closed-loop pole strictly stable, |z| < 1, and every pole except the payload branch with
    sigma = Re s <= -sigma_min (default 1/s); the payload branch (a free pendulum's mode under the loop)
    stable, and inside the critical region where one is given; no other pole inside that region; and the
    design's regulator stable when saturation scales its command by any gain in [0.1, 1]
    (``saturation_radius``).

The truth side is always the linearised arm with ``n_modes`` beam modes (rigid + 6 flexible + the
pendulum: 8 modes by default), sampled with a zero-order hold at the control rate, with the truth's own
vision latency (a delay chain that may be longer than the one the design assumes). The set is
``UncertaintySet``: its corners plus seeded random draws.

    x_{k+1} = A_p x_k + B_p u_k,   y_k = C_p x_k + v_k            (truth, discrete, delays included)
    xc_{k+1} = A_c xc_k + B_c y_k,  u_k = C_c xc_k                  (the controller, ``controller_statespace``)

The disk margin is that of the loop broken at the plant input (one torque: a SISO loop, python-control
``disk_margins`` with the balanced skew 0), on the design's own apparatus. The rms torque from sensor
noise is the stationary covariance of the closed loop driven by the simulated sensor noise (encoder
quantum/sqrt(12), vision position and yaw noise), ``scipy.linalg.solve_discrete_lyapunov``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

import control

from .._threads import single_blas_thread
from ..errors import ParameterError
from ..params import Apparatus, Payload
from .design import LQGDesign
from .plantcheck import (
    PlantCheck,
    _batched_checks,
    _closed,
    check_plant,
    controller_statespace,
    discrete_truth,
)
from .plantcheck import _branch_index as _branch_index
from .plantcheck import _sampled_arm as _sampled_arm  # benchmarks/design_speed.py
from .uncertainty import DEFAULT_FRICTION_SPAN_N_M_S as DEFAULT_FRICTION_SPAN_N_M_S
from .uncertainty import UncertaintySet, _point_text, perturbed_apparatus

__all__ = [
    "SECTOR_GAINS",
    "PlantCheck",
    "RobustnessReport",
    "UncertaintySet",
    "check_plant",
    "controller_statespace",
    "discrete_truth",
    "disk_margins_at_input",
    "noise_torque_rms",
    "perturbed_apparatus",
    "robustness",
    "saturation_radius",
]

SECTOR_GAINS = tuple(np.round(np.linspace(0.1, 1.0, 10), 3))
"""The input gains of the saturation check: a motor at its limit passes κ = limit / |command| of the command,
and the regulator must stay stable for every κ from 0.1 (a command ten times the limit) to 1."""


@dataclass(frozen=True, eq=False)
class RobustnessReport:
    """The robustness of one design over an uncertainty set (``robustness``).

    Attributes
    ----------
    label : str
    checks : tuple of PlantCheck
    sigma_min : float
        The required decay rate of every pole but the payload branch (1/s).
    worst_spectral_radius : float
    least_sigma : float                   over the whole set (1/s), with ``least_sigma_point``
    disk_margin, disk_gain_margin_db, disk_phase_margin_deg : float
        At the plant input, on the design's apparatus and the first payload.
    torque_rms_n_m : float
        Closed-loop rms torque from the sensor noise alone (design apparatus, first payload).
    saturation_radius : float
        ``saturation_radius(design)``: below 1 when the regulator holds for any input gain in [0.1, 1].
    passed : bool
    failures : tuple of str               one line per failed requirement (empty when passed)
    """

    label: str
    checks: tuple[PlantCheck, ...] = field(repr=False)
    sigma_min: float
    worst_spectral_radius: float
    least_sigma: float
    least_sigma_point: dict
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float
    torque_rms_n_m: float
    saturation_radius: float
    passed: bool
    failures: tuple[str, ...]

    def to_dict(self) -> dict:
        """JSON-ready summary (without the per-plant checks)."""
        return {"label": self.label, "passed": self.passed, "failures": list(self.failures),
                "n_plants": len(self.checks), "sigma_min": self.sigma_min,
                "worst_spectral_radius": self.worst_spectral_radius, "least_sigma": self.least_sigma,
                "least_sigma_point": self.least_sigma_point, "disk_margin": self.disk_margin,
                "disk_gain_margin_db": self.disk_gain_margin_db, "disk_phase_margin_deg": self.disk_phase_margin_deg,
                "torque_rms_n_m": self.torque_rms_n_m, "saturation_radius": self.saturation_radius}


def saturation_radius(design: LQGDesign, gains=SECTOR_GAINS) -> float:
    """The largest spectral radius of the design's regulator loop with its command scaled by each gain κ.

    ``LQGController`` feeds its estimator the torque really applied, so under saturation the estimate stays
    consistent and the loop is x+ = A x + B κ u_cmd with u_cmd the regulator's law (for a rate-weighted
    design, whose last torque is a state, that state holds the applied torque too). A saturated motor applies
    κ = limit / |u_cmd| < 1: if the loop is stable for every κ in ``gains``, saturation alone cannot hold it
    in a limit cycle (a describing-function argument; ``benchmarks/large_disturbance.py`` measures it).
    """
    m = design.model
    n = m.n_states
    kx = design.K[0, :n]
    worst = 0.0
    for kappa in gains:
        if design.rate_state:
            row = kappa * np.concatenate([-kx, [1.0 - design.K[0, n]]])
            a = np.zeros((n + 1, n + 1))
            a[:n, :n] = m.A
            a[:n] += np.outer(m.B[:, 0], row)
            a[n] = row
        else:
            a = m.A - kappa * m.B @ design.K
        worst = max(worst, float(np.max(np.abs(np.linalg.eigvals(a)))))
    return worst


def _loop_matrices(design: LQGDesign, apparatus: Apparatus, payload: Payload, n_modes: int):
    a_p, b_p, c_p, *_ = discrete_truth(apparatus, payload, design.model.dt, n_modes=n_modes)
    return (a_p, b_p, c_p), controller_statespace(design)


def disk_margins_at_input(design: LQGDesign, apparatus: Apparatus, payload: Payload, *, n_modes: int = 6,
                          n_frequencies: int = 2000) -> tuple[float, float, float]:
    """(disk margin, disk gain margin dB, disk phase margin deg) of the loop broken at the plant input."""
    (a_p, b_p, c_p), (a_c, b_c, c_c) = _loop_matrices(design, apparatus, payload, n_modes)
    dt = design.model.dt
    plant = control.ss(a_p, b_p[:, None], c_p, np.zeros((3, 1)), dt)
    ctrl = control.ss(a_c, b_c, -c_c, np.zeros((1, 3)), dt)  # u = −(−C_c xc): negative feedback convention
    loop = ctrl * plant
    omega = np.linspace(1e-3, np.pi / dt, n_frequencies) * (1 - 1e-9)
    dm, dgm, dpm = control.disk_margins(loop, omega, skew=0.0)
    return float(dm), float(dgm), float(dpm)


def noise_torque_rms(design: LQGDesign, apparatus: Apparatus, payload: Payload, *, n_modes: int = 6) -> float:
    """Stationary rms torque (N·m) of the closed loop driven by the simulated sensor noise alone.

    The noise: the encoder quantum / sqrt(12) on the hub angle, ``vision_position_noise_m`` on the payload
    position and ``vision_yaw_noise_rad`` on its yaw, white, entering y_k = C_p x_k + v_k.
    """
    (a_p, b_p, c_p), (a_c, b_c, c_c) = _loop_matrices(design, apparatus, payload, n_modes)
    a = _closed(a_p, b_p, c_p, a_c, b_c, c_c)
    if np.max(np.abs(np.linalg.eigvals(a))) >= 1.0:
        return math.inf
    sen = apparatus.sensors
    sig = np.array([2 * np.pi / sen.encoder_counts_per_rev / math.sqrt(12.0), sen.vision_position_noise_m,
                    sen.vision_yaw_noise_rad])
    n_p = a_p.shape[0]
    b_v = np.zeros((a.shape[0], 3))
    b_v[n_p:] = b_c * sig  # y = C_p x + v enters only the controller
    x = scipy.linalg.solve_discrete_lyapunov(a, b_v @ b_v.T)
    c_u = np.zeros(a.shape[0])
    c_u[n_p:] = c_c[0]
    return float(math.sqrt(max(c_u @ x @ c_u, 0.0)))


@single_blas_thread
def robustness(design: LQGDesign, apparatus: Apparatus, payload: Payload | tuple[Payload, ...], *,
               uncertainty: UncertaintySet | None = None, region=None, sigma_min: float = 1.0,
               n_modes: int = 6, margins: bool = True) -> RobustnessReport:
    """Check ``design`` on every plant of an uncertainty set (see the module notes).

    Parameters
    ----------
    design : LQGDesign
    apparatus : Apparatus
        The apparatus the design was made for; the set's errors are relative to it.
    payload : Payload or tuple of Payload
        What the truth carries (each plant is checked with each). A free pendulum given by its floating
        frequency keeps that frequency on every plant (its length follows the plant's masses).
    uncertainty : UncertaintySet, optional
        Default ``UncertaintySet()``: beam EI, pad mass, hub inertia, bob mass ±20 %, hub friction 0 to twice
        the apparatus's (0–0.05 N·m·s for R1), vision latency 1–2 frames; the 64 corners plus 32 seeded
        random draws.
    region : object with ``contains(s) -> bool array``, optional
        The critical region (``flexarm.adapt.CriticalRegion``): the payload branch must lie in it, and no
        other pole may.
    sigma_min : float, default 1.0
        Required decay rate (1/s) of every pole except the payload branch.
    n_modes : int, default 6
        Flexible beam modes of the truth.
    margins : bool, default True
        Also compute the disk margin and the noise-driven torque (on the design's apparatus).

    Returns
    -------
    RobustnessReport
    """
    if not isinstance(design, LQGDesign):
        raise ParameterError(f"design must be an LQGDesign, got {type(design).__name__}")
    if not isinstance(apparatus, Apparatus):
        raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
    payloads = (payload,) if isinstance(payload, Payload) else tuple(payload)
    if not payloads or not all(isinstance(p, Payload) for p in payloads):
        raise ParameterError(f"payload must be a Payload or a non-empty tuple of them, got {payload!r}")
    if abs(apparatus.timing.dt - design.model.dt) > 1e-12:
        raise ParameterError(f"the design's sample period {design.model.dt!r} s differs from the apparatus's "
                             f"{apparatus.timing.dt!r} s")
    if not (math.isfinite(sigma_min) and sigma_min >= 0):
        raise ParameterError(f"sigma_min must be >= 0 and finite, got {sigma_min!r}")
    unc = UncertaintySet() if uncertainty is None else uncertainty
    ctrl = controller_statespace(design)
    truths = [(point, perturbed_apparatus(apparatus, point)) for point in unc.points(apparatus)]
    if region is None:  # the same checks, the loops of each payload solved as one batch
        per_payload = [_batched_checks(design, truths, p, n_modes, ctrl) for p in payloads]
        checks = [per_payload[j][i] for i in range(len(truths)) for j in range(len(payloads))]
    else:
        checks = [check_plant(design, truth, p, n_modes=n_modes, region=region, point=point, controller=ctrl)
                  for point, truth in truths for p in payloads]
    failures = []
    worst = max(checks, key=lambda c: c.spectral_radius)
    if worst.spectral_radius >= 1.0:
        n_bad = sum(c.spectral_radius >= 1.0 for c in checks)
        failures.append(f"unstable on {n_bad} of {len(checks)} plants (spectral radius up to "
                        f"{worst.spectral_radius:.4f}, at {_point_text(worst.point)})")
    least = max(checks, key=lambda c: c.least_sigma)
    if least.least_sigma > -sigma_min:
        n_bad = sum(c.least_sigma > -sigma_min for c in checks)
        failures.append(f"a pole other than the payload branch decays slower than {sigma_min:g}/s on {n_bad} of "
                        f"{len(checks)} plants (sigma {least.least_sigma:+.3f}/s at {least.least_sigma_hz:.2f} Hz, "
                        f"{_point_text(least.point)})")
    branches = [c for c in checks if c.branch is not None]
    unstable_branch = [c for c in branches if c.branch.real >= 0]
    if unstable_branch:
        failures.append(f"the payload branch is unstable on {len(unstable_branch)} plants")
    if region is not None:
        out = [c for c in branches if not c.branch_in_region]
        if out:
            failures.append(f"the payload branch leaves the critical region on {len(out)} of {len(branches)} plants "
                            f"(e.g. s = {out[0].branch:.3f} at {_point_text(out[0].point)}, "
                            f"{out[0].payload.floating_frequency_hz} Hz)")
        crowd = [c for c in checks if c.other_in_region]
        if crowd:
            failures.append(f"another pole lies in the critical region on {len(crowd)} plants")
    sat = saturation_radius(design)
    if sat >= 1.0:
        failures.append(f"the regulator goes unstable when saturation scales its command (spectral radius {sat:.4f} "
                        f"for some gain in [{SECTOR_GAINS[0]}, 1])")
    dm = dgm = dpm = rms = math.nan
    if margins:
        dm, dgm, dpm = disk_margins_at_input(design, apparatus, payloads[0], n_modes=n_modes)
        rms = noise_torque_rms(design, apparatus, payloads[0], n_modes=n_modes)
    return RobustnessReport(label=design.label, checks=tuple(checks), sigma_min=float(sigma_min),
                            worst_spectral_radius=worst.spectral_radius, least_sigma=least.least_sigma,
                            least_sigma_point=least.point, disk_margin=dm, disk_gain_margin_db=dgm,
                            disk_phase_margin_deg=dpm, torque_rms_n_m=rms, saturation_radius=sat,
                            passed=not failures,
                            failures=tuple(failures))
