"""Figure 4 of the paper as data: the payload locus under the nominal controller, and the critical region.

For each floating frequency on a grid, the closed loop of the nominal (rigid-payload) LQG with the
linearised truth model carrying a free pendulum is formed (``flexarm.control.closed_loop``); the payload
branch is the closed-loop pole whose eigenvector is dominated by the pendulum angle, followed by
continuity from 2.5 Hz down to 1.2 Hz (physics.md §5.3, recipe step 2). The critical region is then
*derived* from that branch with margins (recipe step 4): a trapezoid of the s-plane bounded by two
frequency lines and two constant-damping rays,

    CR = { s : 2 pi f_lo <= Im s <= 2 pi f_hi  and  zeta_lo <= zeta(s) <= zeta_hi },  zeta = −Re s / |s|

and checked to contain no other pole (recipe step 5). By default (``robust=True``) the margins are taken
around the branch over the whole uncertainty set (``flexarm.control.robustness.UncertaintySet``, its
corners: EI, pad mass, hub inertia, bob mass ±20 %, hub friction, vision latency 1–2 frames), so that the
payload pole of every plant of the set falls inside, and the clearance is checked on every plant of the
set (rigid payload, and the other poles with a pendulum at both ends of the band). With ``robust=False``
the region is the design-point branch with its margins, checked under ±``perturbation`` errors of pad
mass, beam stiffness and hub inertia (physics.md §5.3 as printed). The lookup from an identified pole to
the floating frequency uses Im s only, at the design point (the damping is poorly identified; it is a
plausibility check through the region).
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._threads import single_blas_thread
from ..control.analysis import closed_loop
from ..control.design import LQGDesign, nominal_design
from ..control.robustness import UncertaintySet, check_plant, perturbed_apparatus
from ..errors import ParameterError
from ..params import Apparatus, Payload
from ..poles import damping_ratio, s_from_z

__all__ = ["CriticalRegion", "PayloadLocus", "payload_locus"]


@dataclass(frozen=True)
class CriticalRegion:
    """The trapezoid f_lo <= Im s / 2 pi <= f_hi, zeta_lo <= zeta <= zeta_hi of the s-plane (physics.md §5.3)."""

    f_lo_hz: float
    f_hi_hz: float
    zeta_lo: float
    zeta_hi: float

    def __post_init__(self) -> None:
        if not 0 < self.f_lo_hz < self.f_hi_hz:
            raise ParameterError(f"need 0 < f_lo_hz < f_hi_hz, got {self.f_lo_hz!r}, {self.f_hi_hz!r}")
        if not -1 < self.zeta_lo < self.zeta_hi < 1:
            raise ParameterError(f"need -1 < zeta_lo < zeta_hi < 1, got {self.zeta_lo!r}, {self.zeta_hi!r}")

    def contains(self, s) -> np.ndarray:
        """Boolean mask of the continuous poles ``s`` (rad/s) inside the region (upper half-plane only)."""
        s = np.asarray(s, dtype=complex)
        fd = s.imag / (2 * np.pi)
        z = damping_ratio(s)
        return (fd >= self.f_lo_hz) & (fd <= self.f_hi_hz) & (z >= self.zeta_lo) & (z <= self.zeta_hi)

    def contains_z(self, z, dt: float) -> np.ndarray:
        """The same test for discrete eigenvalues ``z`` at sample period ``dt`` (s = ln z / dt)."""
        return self.contains(s_from_z(z, dt))

    def vertices(self) -> np.ndarray:
        """The four corners (sigma, omega) in s⁻¹ and rad/s, counter-clockwise from (zeta_hi, f_lo)."""
        out = []
        for w, zeta in ((self.f_lo_hz, self.zeta_hi), (self.f_lo_hz, self.zeta_lo), (self.f_hi_hz, self.zeta_lo),
                        (self.f_hi_hz, self.zeta_hi)):
            omega = 2 * np.pi * w
            out.append((-zeta * omega / np.sqrt(1 - zeta * zeta), omega))
        return np.array(out)

    def to_dict(self) -> dict[str, float]:
        return {"f_lo_hz": self.f_lo_hz, "f_hi_hz": self.f_hi_hz, "zeta_lo": self.zeta_lo, "zeta_hi": self.zeta_hi}

    @classmethod
    def from_dict(cls, d: dict) -> CriticalRegion:
        return cls(float(d["f_lo_hz"]), float(d["f_hi_hz"]), float(d["zeta_lo"]), float(d["zeta_hi"]))


@dataclass(frozen=True, eq=False)
class PayloadLocus:
    """The payload locus, the critical region and the lookup table.

    Attributes
    ----------
    frequencies_hz : ndarray, shape (k,)       floating frequencies, ascending
    lengths_m : ndarray, shape (k,)            pendulum lengths
    critical_poles : ndarray, shape (k,)       the payload branch (complex s, rad/s)
    other_poles : ndarray, shape (k, p)        the other closed-loop poles with 0 <= Im s < 2 pi · 10 Hz
                                               (NaN-padded), the "insensitive" set
    nominal_poles : ndarray                    rigid-payload closed-loop poles, Im s >= 0, |s| < 2 pi · 30 Hz
    region : CriticalRegion
    dt : float                                 control period of the nominal design
    region_clear : bool                        no nominal or insensitive pole inside the region, including
                                               the plants of the uncertainty set (or the ±10 % perturbations)
    perturbed_poles : ndarray                  nominal and insensitive poles of the perturbed cases checked
    set_branch_poles : ndarray                 the payload pole on every plant of the set at the band's
                                               ends (empty with ``robust=False``)
    set_unstable : int                         loops of the set on which the nominal design is unstable (they
                                               are left out of the region; ``region_clear`` is then False)
    """

    frequencies_hz: np.ndarray
    lengths_m: np.ndarray
    critical_poles: np.ndarray
    other_poles: np.ndarray
    nominal_poles: np.ndarray
    region: CriticalRegion
    dt: float
    region_clear: bool
    perturbed_poles: np.ndarray = field(repr=False)
    set_branch_poles: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, dtype=complex))
    set_unstable: int = 0

    def lookup(self, s) -> np.ndarray:
        """Floating frequency (Hz) from the imaginary part of identified pole(s) ``s`` (rad/s).

        Linear interpolation in the table (Im s_crit, f); linear extrapolation beyond its ends.
        """
        w = np.asarray(np.imag(np.asarray(s, dtype=complex)), dtype=float)
        x, y = self.critical_poles.imag, self.frequencies_hz
        out = np.interp(w, x, y)
        lo_slope = (y[1] - y[0]) / (x[1] - x[0])
        hi_slope = (y[-1] - y[-2]) / (x[-1] - x[-2])
        out = np.where(w < x[0], y[0] + (w - x[0]) * lo_slope, out)
        out = np.where(w > x[-1], y[-1] + (w - x[-1]) * hi_slope, out)
        return out

    def to_dict(self) -> dict:
        """JSON-ready: the keys of issue 4 (frequencies_hz, critical_poles, nominal_poles, critical_region, lookup)."""
        pair = lambda s: [float(np.real(s)), float(np.imag(s))]  # noqa: E731
        return {
            "frequencies_hz": [float(f) for f in self.frequencies_hz],
            "lengths_m": [float(v) for v in self.lengths_m],
            "critical_poles": [pair(s) for s in self.critical_poles],
            "critical_damping": [float(v) for v in damping_ratio(self.critical_poles)],
            "nominal_poles": [pair(s) for s in self.nominal_poles],
            "insensitive_poles": [[pair(s) for s in row if np.isfinite(s)] for row in self.other_poles],
            "critical_region": {**self.region.to_dict(),
                                "vertices_sigma_omega": self.region.vertices().tolist()},
            "lookup": {"imag_s_rad_s": [float(v) for v in self.critical_poles.imag],
                       "floating_frequency_hz": [float(f) for f in self.frequencies_hz]},
            "region_clear": bool(self.region_clear),
            "dt_s": self.dt,
        }

    def to_json(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=1))
        return path


def _upper(s: np.ndarray, f_max_hz: float) -> np.ndarray:
    s = np.asarray(s)
    keep = (s.imag >= 0) & (np.abs(s) < 2 * np.pi * f_max_hz)
    return np.sort_complex(s[keep])


def _branch_pole(cl, previous: complex | None) -> tuple[complex, np.ndarray]:
    """The payload pole of one closed loop (pendulum participation, then continuity), and the others."""
    part = cl.pendulum_participation()
    upper = (cl.s.imag > 0) & (np.abs(cl.s) < 2 * np.pi * 10.0)
    idx = np.nonzero(upper)[0]
    candidates = idx[part[idx] > 0.5]
    if candidates.size == 0:
        candidates = idx[[int(np.argmax(part[idx]))]]
    if previous is None or candidates.size == 1:
        best = candidates[int(np.argmax(part[candidates]))]
    else:
        best = candidates[int(np.argmin(np.abs(cl.s[candidates] - previous)))]
    others = np.delete(cl.s, best)
    return complex(cl.s[best]), others


@single_blas_thread
def payload_locus(apparatus: Apparatus | None = None, *, frequencies_hz=None, design: LQGDesign | None = None,
                  n_modes: int = 6, margin_low: float = 0.10, margin_high: float = 0.08, zeta_floor: float = -0.05,
                  zeta_margin: float = 0.05, robust: bool = True, uncertainty: UncertaintySet | None = None,
                  perturbation: float = 0.10) -> PayloadLocus:
    """Compute Figure 4: the payload branch, the insensitive poles, the critical region and the lookup.

    Parameters
    ----------
    apparatus : Apparatus, default R1
    frequencies_hz : array_like, default 1.20, 1.25, …, 2.50 Hz
        Floating frequencies of the sweep.
    design : LQGDesign, default ``nominal_design(apparatus)``
        The rigid-payload controller under which the locus is drawn.
    n_modes : int, default 6
        Beam modes of the truth model (rigid + 6 flexible + pendulum: 8 modes).
    margin_low, margin_high : float
        Relative frequency margins of the region below and above the branch (identification error, and the
        up-to-4 % large-amplitude frequency drop of physics.md §2 item 7).
    zeta_floor, zeta_margin : float
        The region's lower damping edge (below zero, so that slightly unstable roots are caught) and the
        margin above the branch's largest damping.
    robust : bool, default True
        Derive the region around the branch over the uncertainty set and check its clearance on the set
        (see the module notes); False: physics.md §5.3 as printed (design point, ±``perturbation``).
    uncertainty : UncertaintySet, optional
        With ``robust``: default ``UncertaintySet(n_random=0)``, the corners of the default set.
    perturbation : float
        With ``robust=False``: relative error of pad mass, beam stiffness and hub inertia for the clearance
        check.
    """
    arm = Apparatus.reference() if apparatus is None else apparatus
    if frequencies_hz is None:
        grid = np.round(np.arange(1.2, 2.5 + 1e-9, 0.05), 10)
    else:
        grid = np.asarray(frequencies_hz, dtype=float)
    if grid.ndim != 1 or grid.size < 2 or np.any(np.diff(grid) <= 0):
        raise ParameterError(f"frequencies_hz must be strictly increasing with >= 2 entries, got {grid!r}")
    ctrl = nominal_design(arm) if design is None else design
    branch = np.empty(grid.size, dtype=complex)
    others: list[np.ndarray] = []
    previous = None
    for i in range(grid.size - 1, -1, -1):  # from 2.5 Hz down, as the paper draws it
        cl = closed_loop(ctrl, arm, Payload.pendulum(float(grid[i])), n_modes=n_modes)
        if not cl.stable:
            raise ParameterError(f"the nominal loop is unstable with a {grid[i]:.3f} Hz pendulum")
        branch[i], rest = _branch_pole(cl, previous)
        previous = branch[i]
        others.append(_upper(rest, 10.0))
    others = others[::-1]
    width = max(o.size for o in others)
    other_arr = np.full((grid.size, width), np.nan + 0j)
    for i, o in enumerate(others):
        other_arr[i, : o.size] = o
    rigid = closed_loop(ctrl, arm, Payload.rigid(), n_modes=n_modes)
    if not rigid.stable:
        raise ParameterError("the nominal loop is unstable with a rigid payload")
    nominal = _upper(rigid.s, 30.0)
    set_branch = np.zeros(0, dtype=complex)
    checked = [nominal, *others]
    unstable = 0
    if robust:
        unc = UncertaintySet(n_random=0) if uncertainty is None else uncertainty
        ends = (Payload.pendulum(float(grid[0])), Payload.pendulum(float(grid[-1])))
        found = []
        for point in unc.points(arm):
            truth = perturbed_apparatus(arm, point)
            for pay in (Payload.rigid(), *ends):
                c, s_all = check_plant(ctrl, truth, pay, n_modes=n_modes, point=point, poles=True)
                if c.spectral_radius >= 1.0:
                    unstable += 1  # no region can describe this loop (flexarm margins says where it fails)
                    continue
                rest = s_all
                if c.branch is not None:
                    found.append(c.branch)
                    rest = s_all[np.abs(s_all - c.branch) > 1e-9]
                checked.append(_upper(rest, 30.0))
        set_branch = np.array(found)
        envelope = np.concatenate([branch, set_branch])
    else:
        envelope = branch
        for dm, de, dj in itertools.product((-perturbation, perturbation), repeat=3):
            truth = arm.replace(pad={"mass_kg": arm.pad.mass_kg * (1 + dm)},
                                beam={"youngs_modulus_pa": arm.beam.youngs_modulus_pa * (1 + de)},
                                hub={"inertia_kg_m2": arm.hub.inertia_kg_m2 * (1 + dj)})
            checked.append(_upper(closed_loop(ctrl, truth, Payload.rigid(), n_modes=n_modes).s, 30.0))
            for f in (grid[0], grid[-1]):
                cl = closed_loop(ctrl, truth, Payload.pendulum(float(f)), n_modes=n_modes)
                _, rest = _branch_pole(cl, None)
                checked.append(_upper(rest, 30.0))
    fd = envelope.imag / (2 * np.pi)
    zeta = damping_ratio(envelope)
    region = CriticalRegion(f_lo_hz=float(fd.min() * (1 - margin_low)), f_hi_hz=float(fd.max() * (1 + margin_high)),
                            zeta_lo=float(min(zeta_floor, zeta.min() - zeta_margin)),
                            zeta_hi=float(zeta.max() + zeta_margin))
    perturbed = np.concatenate(checked)
    clear = not bool(np.any(region.contains(perturbed))) and unstable == 0
    lengths = np.array([arm.pendulum_length_for(float(f)) for f in grid])
    return PayloadLocus(frequencies_hz=grid, lengths_m=lengths, critical_poles=branch, other_poles=other_arr,
                        nominal_poles=nominal, region=region, dt=ctrl.model.dt, region_clear=clear,
                        perturbed_poles=perturbed, set_branch_poles=set_branch, set_unstable=unstable)
