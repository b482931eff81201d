"""The plants a design must hold on: ``UncertaintySet`` (ranges of relative errors, friction and latency; its
corners and seeded draws; read from TOML), and the truth apparatus of one of its points."""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..params import Apparatus

__all__ = ["DEFAULT_FRICTION_SPAN_N_M_S", "UncertaintySet", "perturbed_apparatus"]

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


def _point_text(point: dict) -> str:
    names = {"beam_stiffness": "EI", "pad_mass": "pad", "hub_inertia": "J_h", "bob_mass": "bob"}
    parts = [f"{names[k]} {100 * v:+.0f} %" for k, v in point.items() if k in names and v]
    if point.get("hub_friction_n_m_s"):
        parts.append(f"friction {point['hub_friction_n_m_s']:.3g} N·m·s")
    if "vision_latency_frames" in point:
        parts.append(f"latency {int(point['vision_latency_frames'])}")
    return ", ".join(parts) or "the design point"
