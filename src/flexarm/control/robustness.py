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

import dataclasses
import functools
import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

import control

from .._threads import single_blas_thread
from ..errors import ParameterError
from ..params import Apparatus, Payload
from ..plant.linear import linearize
from ..poles import s_from_z
from .design import LQGDesign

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

DEFAULT_FRICTION_SPAN_N_M_S = 0.05
"""Upper end of the hub-friction range when the apparatus itself has none (R1): the largest of the
plausible 0.01–0.05 N·m·s of physics.md §1.2."""


@dataclass(frozen=True)
class UncertaintySet:
    """The plants a design must hold on: relative errors of the truth against the design's apparatus.

    Attributes
    ----------
    beam_stiffness, pad_mass, hub_inertia, bob_mass : (float, float)
        Relative error ranges: truth value = design value × (1 + e). Default ±20 % each.
    hub_friction_n_m_s : (float, float) or None
        Absolute range of the truth's viscous hub friction, N·m·s. None: 0 to twice the apparatus's own
        (0 to ``DEFAULT_FRICTION_SPAN_N_M_S`` when the apparatus has none, as R1).
    vision_latency_frames : (int, int)
        Range of the truth's vision latency, whole control periods (default 1–2).
    n_random : int
        Random draws (uniform in every range, latency uniform over its integers) besides the corners.
    seed : int
        Seed of the random draws.
    """

    beam_stiffness: tuple[float, float] = (-0.2, 0.2)
    pad_mass: tuple[float, float] = (-0.2, 0.2)
    hub_inertia: tuple[float, float] = (-0.2, 0.2)
    bob_mass: tuple[float, float] = (-0.2, 0.2)
    hub_friction_n_m_s: tuple[float, float] | None = None
    vision_latency_frames: tuple[int, int] = (1, 2)
    n_random: int = 32
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("beam_stiffness", "pad_mass", "hub_inertia", "bob_mass"):
            lo, hi = _pair(self, name)
            if not (-1 < lo <= hi):
                raise ParameterError(f"UncertaintySet.{name} must be a range (lo, hi) with -1 < lo <= hi, "
                                     f"got {getattr(self, name)!r}")
        if self.hub_friction_n_m_s is not None:
            lo, hi = _pair(self, "hub_friction_n_m_s")
            if not 0 <= lo <= hi:
                raise ParameterError(f"UncertaintySet.hub_friction_n_m_s must be 0 <= lo <= hi, "
                                     f"got {self.hub_friction_n_m_s!r}")
        lat = self.vision_latency_frames
        if (len(lat) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) for v in lat)
                or not 0 <= lat[0] <= lat[1]):
            raise ParameterError(f"UncertaintySet.vision_latency_frames must be integers (lo, hi), 0 <= lo <= hi, "
                                 f"got {lat!r}")
        for name in ("n_random", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ParameterError(f"UncertaintySet.{name} must be a non-negative integer, got {v!r}")

    @classmethod
    def nominal(cls, apparatus: Apparatus) -> UncertaintySet:
        """The one plant the design was made for: no error, the apparatus's own friction and latency."""
        b, lat = apparatus.hub.friction_n_m_s, apparatus.sensors.vision_latency_frames
        return cls(beam_stiffness=(0.0, 0.0), pad_mass=(0.0, 0.0), hub_inertia=(0.0, 0.0), bob_mass=(0.0, 0.0),
                   hub_friction_n_m_s=(b, b), vision_latency_frames=(lat, lat), n_random=0)

    @classmethod
    def from_toml(cls, path) -> UncertaintySet:
        """Read a set from a TOML file: a table ``[uncertainty]`` (or top-level keys) with any of
        ``beam_stiffness``, ``pad_mass``, ``hub_inertia``, ``bob_mass`` (relative ranges [lo, hi]),
        ``hub_friction_n_m_s`` ([lo, hi], N·m·s), ``vision_latency_frames`` ([lo, hi], integers), ``n_random``,
        ``seed``; missing keys keep the defaults.

        Raises
        ------
        ConfigError
            An unreadable or malformed file, an unknown key, or a value out of its range (naming the file and key).
        """
        from pathlib import Path

        from ..errors import ConfigError
        from ..params import read_toml

        path = Path(path)
        data = read_toml(path, ConfigError, "uncertainty file")
        table = data
        if "uncertainty" in data:
            if set(data) != {"uncertainty"} or not isinstance(data["uncertainty"], dict):
                raise ConfigError(f"{path}: expected one table [uncertainty] (or top-level keys), got {sorted(data)}")
            table = data["uncertainty"]
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ConfigError(f"{path}: unknown key(s) {unknown} in [uncertainty]; known keys: "
                              f"{', '.join(sorted(known))}")
        values = {}
        for key, v in table.items():
            if key in ("n_random", "seed"):
                values[key] = v
            elif isinstance(v, list) and len(v) == 2:
                values[key] = tuple(v)
            else:
                raise ConfigError(f"{path}: [uncertainty] {key} must be a pair [lo, hi], got {v!r}")
        try:
            return cls(**values)
        except ParameterError as exc:
            raise ConfigError(f"{path}: {exc}") from None

    def friction_range(self, apparatus: Apparatus) -> tuple[float, float]:
        if self.hub_friction_n_m_s is not None:
            return tuple(map(float, self.hub_friction_n_m_s))  # type: ignore[return-value]
        b = apparatus.hub.friction_n_m_s
        return (0.0, 2.0 * b if b > 0 else DEFAULT_FRICTION_SPAN_N_M_S)

    def points(self, apparatus: Apparatus) -> list[dict[str, float]]:
        """The set's plants as parameter dictionaries: the distinct corners, then the random draws."""
        ranges = {"beam_stiffness": _pair(self, "beam_stiffness"), "pad_mass": _pair(self, "pad_mass"),
                  "hub_inertia": _pair(self, "hub_inertia"), "bob_mass": _pair(self, "bob_mass"),
                  "hub_friction_n_m_s": self.friction_range(apparatus)}
        lat = tuple(self.vision_latency_frames)
        ranges["vision_latency_frames"] = lat
        out: list[dict[str, float]] = []
        seen: set[tuple] = set()
        for corner in itertools.product(*[sorted(set(r)) for r in ranges.values()]):
            if corner not in seen:
                seen.add(corner)
                out.append(dict(zip(ranges, corner, strict=True)))
        rng = np.random.default_rng(self.seed)
        for _ in range(self.n_random):
            p = {k: float(rng.uniform(*r)) for k, r in ranges.items() if k != "vision_latency_frames"}
            p["vision_latency_frames"] = int(rng.integers(lat[0], lat[1] + 1))
            out.append(p)
        return out


def _pair(obj, name: str) -> tuple[float, float]:
    v = getattr(obj, name)
    try:
        lo, hi = (float(x) for x in v)
    except (TypeError, ValueError):
        raise ParameterError(f"UncertaintySet.{name} must be a pair (lo, hi), got {v!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ParameterError(f"UncertaintySet.{name} must be finite, got {v!r}")
    return lo, hi


def perturbed_apparatus(apparatus: Apparatus, point: dict[str, float]) -> Apparatus:
    """The truth apparatus of one point of an ``UncertaintySet``."""
    return apparatus.replace(
        beam={"youngs_modulus_pa": apparatus.beam.youngs_modulus_pa * (1 + point["beam_stiffness"])},
        pad={"mass_kg": apparatus.pad.mass_kg * (1 + point["pad_mass"])},
        hub={"inertia_kg_m2": apparatus.hub.inertia_kg_m2 * (1 + point["hub_inertia"]),
             "friction_n_m_s": point["hub_friction_n_m_s"]},
        pendulum={"bob_mass_kg": apparatus.pendulum.bob_mass_kg * (1 + point["bob_mass"])},
        sensors={"vision_latency_frames": int(point["vision_latency_frames"])},
    )


@functools.lru_cache(maxsize=4096)
def _sampled_arm(beam, hub, pad, pendulum, timing, payload: Payload, dt: float, n_modes: int):
    """The zero-order-hold sample of the linear arm (no sensors: their latency is a delay chain appended by
    ``discrete_truth``): (e, C, energy), e = expm([[A, B_u], [0, 0]] dt). Keyed by the sections the plant
    depends on, so that the plants of a set that differ only in latency share one matrix exponential."""
    lin = linearize(Apparatus(beam=beam, hub=hub, pad=pad, pendulum=pendulum, timing=timing), payload,
                    n_modes=n_modes)
    nt = lin.n_states
    aug = np.zeros((nt + 1, nt + 1))
    aug[:nt, :nt] = lin.A
    aug[:nt, nt] = lin.B[:, 0]
    e = scipy.linalg.expm(aug * dt)
    energy = None
    if payload.is_dynamic:
        model = lin.model
        stiff = model.stiffness.copy()
        stiff[-1, -1] = model.gravity_moment
        energy = (math.sqrt(model.gravity_moment), scipy.linalg.block_diag(stiff, model.mass_matrix(0.0)))
    return e, lin.C[:3].copy(), energy


@functools.lru_cache(maxsize=4096)
def discrete_truth(apparatus: Apparatus, payload: Payload, dt: float, *, n_modes: int = 6
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """The truth as the controller sees it: (A, B, C, pendulum_energy), discrete at ``dt``.

    A (n, n), B (n,) the torque input, C (3, n) the measured [hub angle, payload position, payload yaw]
    with the apparatus's vision latency as a delay chain appended to the state. ``pendulum_energy`` is None
    without a free pendulum; with one, (E_phi, E) of shape (n_q,), (2 n_q, 2 n_q): the pendulum's gravity
    stiffness row and the energy matrix blkdiag(K, M) of the truth's [q, q̇], so that a mode shape v has the
    share |E_phi v|² / (v* E v) of its energy in the pendulum's own potential (``_branch_index``).
    """
    ap = apparatus
    e, c_lin, energy = _sampled_arm(ap.beam, ap.hub, ap.pad, ap.pendulum, ap.timing, payload, float(dt), n_modes)
    nt = e.shape[0] - 1
    lat = apparatus.sensors.vision_latency_frames
    n = nt + 2 * lat
    a = np.zeros((n, n))
    a[:nt, :nt] = e[:nt, :nt]
    b = np.zeros(n)
    b[:nt] = e[:nt, nt]
    c = np.zeros((3, n))
    c[0, :nt] = c_lin[0]
    if lat > 0:
        a[nt: nt + 2, :nt] = c_lin[1:3]
        for s in range(1, lat):
            i = nt + 2 * s
            a[i: i + 2, i - 2: i] = np.eye(2)
        c[1:, n - 2:] = np.eye(2)
    else:
        c[1:, :nt] = c_lin[1:3]
    for arr in (a, b, c):
        arr.setflags(write=False)
    return a, b, c, energy


def controller_statespace(design: LQGDesign) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The predictor LQG as a discrete system from the measurements y (3) to the torque u: (A_c, B_c, C_c).

    Without a rate state, xc = x̂: x̂+ = (A − B K − L C) x̂ + L y, u = −K x̂. With one (``r_rate``),
    xc = [x̂; u_{k−1}] and u_k = −K_x x̂ + (1 − k_u) u_{k−1} (``LQGController.step``).
    """
    m = design.model
    n = m.n_states
    kx = design.K[0, :n]
    if design.rate_state:
        ku = 1.0 - float(design.K[0, n])
        c_c = np.concatenate([-kx, [ku]])[None, :]
        a_c = np.zeros((n + 1, n + 1))
        a_c[:n, :n] = m.A - design.L @ m.C
        a_c[:n] += np.outer(m.B[:, 0], c_c[0])
        a_c[n] = c_c[0]
        b_c = np.vstack([design.L, np.zeros((1, 3))])
    else:
        c_c = -kx[None, :]
        a_c = m.A - design.L @ m.C + m.B @ c_c
        b_c = design.L.copy()
    return a_c, b_c, c_c


def _closed(a_p, b_p, c_p, a_c, b_c, c_c) -> np.ndarray:
    """[x_p; xc] of the loop u = C_c xc, y = C_p x_p."""
    n_p, n_c = a_p.shape[0], a_c.shape[0]
    a = np.zeros((n_p + n_c, n_p + n_c))
    a[:n_p, :n_p] = a_p
    a[:n_p, n_p:] = np.outer(b_p, c_c[0])
    a[n_p:, :n_p] = b_c @ c_p
    a[n_p:, n_p:] = a_c
    return a


@dataclass(frozen=True, eq=False)
class PlantCheck:
    """One plant of the set under the design.

    Attributes
    ----------
    point : dict             the plant's errors (``UncertaintySet.points``)
    payload : Payload
    spectral_radius : float  max |z| of the closed loop
    least_sigma : float      the largest Re s (1/s) of every pole except the payload branch
    least_sigma_hz : float   the frequency (Hz) of that pole
    branch : complex or None the payload branch's pole s (rad/s), for a free pendulum
    branch_in_region : bool or None
    other_in_region : bool   some pole other than the branch lies in the region (False without a region)
    poles : ndarray          the closed-loop poles s with Im s >= 0 and |s| < 2 pi · 30 Hz (rad/s), for figures
    """

    point: dict
    payload: Payload
    spectral_radius: float
    least_sigma: float
    least_sigma_hz: float
    branch: complex | None
    branch_in_region: bool | None
    other_in_region: bool
    poles: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, dtype=complex))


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


def _branch_index(a: np.ndarray, z: np.ndarray, s: np.ndarray, energy: tuple) -> int:
    """The payload branch: of the poles 0 < Im s < 2 pi · 10 Hz, the one whose mode shape holds the largest
    share of its energy in the pendulum's own gravity potential, k_phi |phi|² / (q* K q + q̇* M q̇).

    (A share, not the participation |phi| / (|phi| + |y_P|): above its own frequency a short pendulum's bob
    stays put while the pad moves, so phi is large in every fast pad mode; its potential energy is not.)
    The mode shapes of those few poles only, by two steps of inverse iteration on the closed-loop matrix.
    """
    root_k, e = energy
    n = e.shape[0]
    cand = np.nonzero((s.imag > 0) & (s.imag < 2 * np.pi * 10.0))[0]
    eye = np.eye(a.shape[0])
    share = np.empty(cand.size)
    for k, i in enumerate(cand):
        shifted = a - (z[i] * (1 + 1e-10) + 1e-13) * eye
        v = np.ones(a.shape[0], dtype=complex)
        for _ in range(2):
            v = np.linalg.solve(shifted, v)
            v /= np.linalg.norm(v)
        q = v[:n]
        share[k] = (root_k * abs(q[n // 2 - 1])) ** 2 / max(float(np.real(q.conj() @ e @ q)), 1e-300)
    return int(cand[np.argmax(share)])


def check_plant(design: LQGDesign, truth: Apparatus, payload: Payload, *, n_modes: int = 6, region=None,
                point: dict | None = None, controller: tuple | None = None, poles: bool = False):
    """The closed loop of ``design`` with one truth plant (see ``robustness``): a ``PlantCheck``, or with
    ``poles`` the pair (``PlantCheck``, every closed-loop pole s, rad/s)."""
    dt = design.model.dt
    a_p, b_p, c_p, energy = discrete_truth(truth, payload, dt, n_modes=n_modes)
    a_c, b_c, c_c = controller_statespace(design) if controller is None else controller
    a = _closed(a_p, b_p, c_p, a_c, b_c, c_c)
    z = np.linalg.eigvals(a)
    zc = z.astype(complex)
    s = s_from_z(zc, dt)
    keep = np.ones(z.size, dtype=bool)
    branch = None
    b_in = None
    if energy is not None:
        i = _branch_index(a, zc, s, energy)
        branch = complex(s[i])
        keep[i] = False
        keep[np.argmin(np.abs(s - np.conj(s[i])))] = False  # its conjugate
        if region is not None:
            b_in = bool(region.contains(np.array([branch]))[0])
    j = int(np.argmax(np.where(keep, s.real, -np.inf)))
    other_in = bool(region is not None and np.any(region.contains(s[keep])))
    check = PlantCheck(point=dict(point or {}), payload=payload, spectral_radius=float(np.max(np.abs(z))),
                       least_sigma=float(s[j].real), least_sigma_hz=float(abs(s[j].imag) / (2 * np.pi)),
                       branch=branch, branch_in_region=b_in, other_in_region=other_in,
                       poles=s[(s.imag >= 0) & (np.abs(s) < 2 * np.pi * 30.0)])
    return (check, s) if poles else check


def _batched_checks(design: LQGDesign, truths: list[tuple[dict, Apparatus]], payload: Payload, n_modes: int,
                    controller: tuple) -> list[PlantCheck]:
    """``check_plant`` (without a region) on many plants at once: the closed loops of one size are stacked
    and solved by one batched eigen-decomposition, and the payload branch is found from the exact
    eigenvectors by ``_branch_index``'s energy share. Same checks, same order as ``truths``."""
    dt = design.model.dt
    a_c, b_c, c_c = controller
    loops = []
    for _, truth in truths:
        a_p, b_p, c_p, energy = discrete_truth(truth, payload, dt, n_modes=n_modes)
        loops.append((_closed(a_p, b_p, c_p, a_c, b_c, c_c), energy))
    out: list[PlantCheck | None] = [None] * len(loops)
    for size in sorted({a.shape[0] for a, _ in loops}):
        idx = [i for i, (a, _) in enumerate(loops) if a.shape[0] == size]
        stack = np.stack([loops[i][0] for i in idx])
        if payload.is_dynamic:
            zs, vs = np.linalg.eig(stack)
        else:
            zs, vs = np.linalg.eigvals(stack), None
        for k, i in enumerate(idx):
            z = zs[k].astype(complex)
            s = s_from_z(z, dt)
            keep = np.ones(z.size, dtype=bool)
            branch = None
            energy = loops[i][1]
            if energy is not None:
                root_k, e = energy
                n = e.shape[0]
                cand = np.nonzero((s.imag > 0) & (s.imag < 2 * np.pi * 10.0))[0]
                q = vs[k][:n, cand]
                pot = (root_k * np.abs(q[n // 2 - 1])) ** 2
                tot = np.maximum(np.real(np.einsum("ik,ij,jk->k", q.conj(), e, q)), 1e-300)
                ib = int(cand[np.argmax(pot / tot)])
                branch = complex(s[ib])
                keep[ib] = False
                keep[np.argmin(np.abs(s - np.conj(s[ib])))] = False  # its conjugate
            j = int(np.argmax(np.where(keep, s.real, -np.inf)))
            out[i] = PlantCheck(point=dict(truths[i][0]), payload=payload, spectral_radius=float(np.max(np.abs(z))),
                                least_sigma=float(s[j].real), least_sigma_hz=float(abs(s[j].imag) / (2 * np.pi)),
                                branch=branch, branch_in_region=None, other_in_region=False,
                                poles=s[(s.imag >= 0) & (np.abs(s) < 2 * np.pi * 30.0)])
    return out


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


def _point_text(point: dict) -> str:
    names = {"beam_stiffness": "EI", "pad_mass": "pad", "hub_inertia": "J_h", "bob_mass": "bob"}
    parts = [f"{names[k]} {100 * v:+.0f} %" for k, v in point.items() if k in names and v]
    if point.get("hub_friction_n_m_s"):
        parts.append(f"friction {point['hub_friction_n_m_s']:.3g} N·m·s")
    if "vision_latency_frames" in point:
        parts.append(f"latency {int(point['vision_latency_frames'])}")
    return ", ".join(parts) or "the design point"
