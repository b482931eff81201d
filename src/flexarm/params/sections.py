"""The apparatus's sections (``Beam``, ``Hub``, ``Pad``, ``Pendulum``, ``Sensors``, ``Timing``): frozen dataclasses
in SI units with R1's values (physics.md §1.2), each key checked against its physical ``Range``; the TOML
reader they share."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from ..errors import ConfigError, ParameterError

__all__ = ["GRAVITY", "PAPER_FREQUENCY_RANGE_HZ", "Beam", "Hub", "Pad", "Pendulum", "Range", "Sensors", "Timing",
           "read_toml"]


GRAVITY = 9.81
"""Gravitational acceleration used throughout, m/s² (physics.md §1.2)."""

PAPER_FREQUENCY_RANGE_HZ = (1.2, 2.5)
"""The paper's payloads: floating frequencies from 1.2 to 2.5 Hz (the controller bank's and Figure 4's span)."""



def _check_number(owner: str, name: str, value: Any, *, positive: bool = False, nonneg: bool = False,
                  error: type[ParameterError] = ParameterError) -> float:
    """Return ``value`` as a float, or raise naming ``owner.name`` and the offending value."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise error(f"{owner}.{name} must be a number, got {value!r} ({type(value).__name__})")
    v = float(value)
    if not math.isfinite(v):
        raise error(f"{owner}.{name} must be finite, got {v!r}")
    if positive and v <= 0.0:
        raise error(f"{owner}.{name} must be > 0, got {v!r}")
    if nonneg and v < 0.0:
        raise error(f"{owner}.{name} must be >= 0, got {v!r}")
    return v


@dataclass(frozen=True)
class Range:
    """The physical range of one parameter: ``lo <= value <= hi`` in ``unit``, and why (a short phrase).

    The ranges are laboratory ranges, generous but finite: a value outside one is not a mistake of degree
    but of kind (a pendulum pivot of 1e308 m is not a pendulum), and is refused where it enters, naming the
    key, the range and the value, before any design or simulation can overflow on it.
    """

    lo: float
    hi: float
    unit: str
    why: str

    def text(self) -> str:
        """The range as written in messages and docstrings, e.g. ``[0.001, 100] kg``."""
        return f"[{self.lo:g}, {self.hi:g}]{' ' + self.unit if self.unit else ''}"


def _document_ranges(cls: type) -> type:
    """Append the class's physical ranges (``cls.ranges``) to its docstring, so that the two cannot differ."""
    lines = [f"- ``{name}``: {r.text()} ({r.why})" for name, r in cls.ranges.items()]  # type: ignore[attr-defined]
    head = "\n\n    Physical ranges (refused outside, naming the key):\n\n    "
    cls.__doc__ = (cls.__doc__ or "").rstrip() + head + "\n    ".join(lines) + "\n"
    return cls


class _Section:
    """Shared behaviour of the parameter groups: validation on construction, replace, dict round trip.

    Every field has a physical range in ``ranges`` (a ``Range``); a value outside it raises
    ``ParameterError`` naming ``table.key``, the range and the value.
    """

    _table: ClassVar[str] = ""
    _positive: ClassVar[tuple[str, ...]] = ()
    _nonneg: ClassVar[tuple[str, ...]] = ()
    _integers: ClassVar[tuple[str, ...]] = ()
    ranges: ClassVar[dict[str, Range]] = {}

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if f.name in self._integers:
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ParameterError(f"{self._table}.{f.name} must be an integer, got {value!r}")
                if value < 0 or (f.name in self._positive and value == 0):
                    raise ParameterError(f"{self._table}.{f.name} must be positive, got {value!r}")
                v: float = value
            else:
                v = _check_number(self._table, f.name, value, positive=f.name in self._positive,
                                  nonneg=f.name in self._nonneg)
                object.__setattr__(self, f.name, v)
            r = self.ranges[f.name]
            if not r.lo <= v <= r.hi:
                unit = f" {r.unit}" if r.unit else ""
                raise ParameterError(f"{self._table}.{f.name} = {value!r}{unit} is outside its physical range "
                                     f"{r.text()} ({r.why})")

    def replace(self, **changes: Any):
        """A copy with the given fields changed (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def to_dict(self) -> dict[str, Any]:
        # the fields are scalars: a flat copy (dataclasses.asdict's recursive deep copy cost the uncertainty
        # checks a third of a millisecond per plant)
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        """Build from a (partial) mapping; unknown keys and wrong types raise ``ConfigError``."""
        if not isinstance(data, dict):
            raise ConfigError(f"[{cls._table}] must be a table, got {data!r}")
        names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        for key in data:
            if key not in names:
                raise ConfigError(
                    f"unknown key {cls._table}.{key} (= {data[key]!r}); known keys: {', '.join(sorted(names))}"
                )
        try:
            return cls(**data)
        except ParameterError as exc:
            raise ConfigError(str(exc)) from None


def read_toml(path: Path, error: type[ConfigError], what: str) -> dict[str, Any]:
    """The parsed TOML file at ``path``; an unreadable, binary (not UTF-8) or malformed file raises ``error``
    naming the file (``what`` says what kind of file it is)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"cannot read {what} {str(path)!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise error(f"{what} {str(path)!r} is not a UTF-8 text file (TOML): byte {exc.object[exc.start]:#04x} "
                    f"at offset {exc.start}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: malformed TOML: {exc}") from None


@_document_ranges
@dataclass(frozen=True)
class Beam(_Section):
    """The flexible link: a uniform Euler–Bernoulli beam bending in the horizontal plane.

    ``thickness_m`` is the in-plane dimension (the one that bends), ``depth_m`` the vertical one.
    Damping is stiffness-proportional, C = beta·K (physics.md §1.2).
    """

    _table: ClassVar[str] = "beam"
    _positive: ClassVar[tuple[str, ...]] = ("length_m", "youngs_modulus_pa", "density_kg_m3", "depth_m",
                                            "thickness_m")
    _nonneg: ClassVar[tuple[str, ...]] = ("damping_beta_s",)
    ranges: ClassVar[dict[str, Range]] = {
        "length_m": Range(0.05, 10.0, "m", "a laboratory link, 5 cm to 10 m"),
        "youngs_modulus_pa": Range(1e-6, 1.2e12, "Pa", "up to diamond; down to 1e-6 Pa to admit the limp-beam "
                                   "limit of physics.md §3.5 item 8"),
        "density_kg_m3": Range(1e-9, 2.3e4, "kg/m³", "up to osmium; down to 1e-9 kg/m³ to admit the massless-beam "
                               "limit of physics.md §3.5 item 8"),
        "depth_m": Range(1e-4, 1.0, "m", "0.1 mm to 1 m"),
        "thickness_m": Range(1e-5, 0.5, "m", "a 10 µm foil to a 0.5 m bar"),
        "damping_beta_s": Range(0.0, 0.1, "s", "stiffness-proportional damping; 0.1 s damps a 1 Hz mode at 31 %"),
    }

    length_m: float = 1.0
    youngs_modulus_pa: float = 70e9
    density_kg_m3: float = 2700.0
    depth_m: float = 0.075
    thickness_m: float = 0.0095
    damping_beta_s: float = 9.15e-5

    @property
    def second_moment_m4(self) -> float:
        """I = b h³ / 12 for bending in the plane of the thickness, m⁴."""
        return self.depth_m * self.thickness_m**3 / 12.0

    @property
    def flexural_rigidity(self) -> float:
        """EI, N·m²."""
        return self.youngs_modulus_pa * self.second_moment_m4

    @property
    def mass_per_length(self) -> float:
        """rho·A, kg/m."""
        return self.density_kg_m3 * self.depth_m * self.thickness_m

    @property
    def mass_kg(self) -> float:
        return self.mass_per_length * self.length_m


@_document_ranges
@dataclass(frozen=True)
class Hub(_Section):
    """Hub and motor: rotor + clamp inertia, viscous friction, torque limit, beam-root radius."""

    _table: ClassVar[str] = "hub"
    _positive: ClassVar[tuple[str, ...]] = ("inertia_kg_m2", "torque_limit_n_m")
    _nonneg: ClassVar[tuple[str, ...]] = ("friction_n_m_s", "radius_m")
    ranges: ClassVar[dict[str, Range]] = {
        "inertia_kg_m2": Range(1e-10, 100.0, "kg·m²", "up to a large motor and clamp; down to 1e-10 kg·m² to "
                               "admit the weightless-hub limit"),
        "friction_n_m_s": Range(0.0, 100.0, "N·m·s", "viscous hub friction"),
        "torque_limit_n_m": Range(1e-6, 1e4, "N·m", "a motor's peak torque"),
        "radius_m": Range(0.0, 1.0, "m", "the beam root's distance from the hub axis"),
    }

    inertia_kg_m2: float = 0.05
    friction_n_m_s: float = 0.0
    torque_limit_n_m: float = 10.0
    radius_m: float = 0.0


@_document_ranges
@dataclass(frozen=True)
class Pad(_Section):
    """The payload pad on its air bearing, clamped to the beam tip.

    ``cg_offset_m`` (c) and ``pivot_offset_m`` (a_x) are measured from the beam tip along the beam axis
    (physics.md §1.2; both 0 in R1). ``mass_kg`` excludes the pendulum bob.
    """

    _table: ClassVar[str] = "pad"
    _positive: ClassVar[tuple[str, ...]] = ("mass_kg", "yaw_inertia_kg_m2")
    _nonneg: ClassVar[tuple[str, ...]] = ()
    ranges: ClassVar[dict[str, Range]] = {
        "mass_kg": Range(1e-3, 1e8, "kg", "from 1 g; up to 1e8 kg to admit the clamped-pad limit, a pad that does "
                         "not move"),
        "yaw_inertia_kg_m2": Range(1e-7, 1e8, "kg·m²", "yaw inertia of the pad about its CG, to the clamped-pad "
                                   "limit"),
        "cg_offset_m": Range(-1.0, 1.0, "m", "along the beam axis from the tip"),
        "pivot_offset_m": Range(-1.0, 1.0, "m", "along the beam axis from the tip"),
    }

    mass_kg: float = 2.0
    yaw_inertia_kg_m2: float = 0.015
    cg_offset_m: float = 0.0
    pivot_offset_m: float = 0.0


@_document_ranges
@dataclass(frozen=True)
class Pendulum(_Section):
    """The pendulum hardware on the pad: a point bob on a light rod, hung from a pivot on a mast.

    ``time_constant_s`` is the envelope time constant e^(−t/tau) of the payload's open-loop free decay as
    the paper's Figure 2 measures it: assembled on the arm, motor off, hub free (30 s, PAPER). The pivot
    damper that gives it, c_phi = 2 J_eff / tau with J_eff the pendulum's inertia reduced by the arm's
    recoil, is ``flexarm.plant.pivot_damper``; on a fixed pivot the same damper decays more slowly, by the
    recoil ratio (M + m) / M (32.2 s in R1). The adjustable length must lie in [``min_length_m``,
    ``pivot_height_m``): the bob must clear the pad, which sits on the table (ASSUMED geometry).
    """

    _table: ClassVar[str] = "pendulum"
    _positive: ClassVar[tuple[str, ...]] = ("bob_mass_kg", "time_constant_s", "pivot_height_m", "min_length_m")
    _nonneg: ClassVar[tuple[str, ...]] = ()
    ranges: ClassVar[dict[str, Range]] = {
        "bob_mass_kg": Range(1e-3, 100.0, "kg", "a bob of 1 g to 100 kg"),
        "time_constant_s": Range(0.1, 1e5, "s", "free-decay time constant, from nearly dead to frictionless"),
        "pivot_height_m": Range(0.01, 10.0, "m", "a mast of 1 cm to 10 m above the table"),
        "min_length_m": Range(1e-3, 10.0, "m", "the shortest pendulum the mast allows"),
    }

    bob_mass_kg: float = 0.2
    time_constant_s: float = 30.0
    pivot_height_m: float = 0.30
    min_length_m: float = 0.02

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.min_length_m >= self.pivot_height_m:
            raise ParameterError(
                f"pendulum.min_length_m = {self.min_length_m!r} must be below pendulum.pivot_height_m = "
                f"{self.pivot_height_m!r} (the length is adjusted within [min_length_m, pivot_height_m))"
            )


@_document_ranges
@dataclass(frozen=True)
class Sensors(_Section):
    """Sensor models (physics.md §4; ASSUMED values).

    Keys of the ``[sensors]`` table:

    - ``encoder_counts_per_rev``: hub encoder resolution (quantisation, no latency).
    - ``vision_position_noise_m``, ``vision_yaw_noise_rad``: white noise (1 sigma) on the pad target's
      inertial x, y and yaw.
    - ``vision_latency_frames``: whole control periods of vision latency (R1: 1).
    - ``vision_bias_x_m``, ``vision_bias_y_m``, ``vision_bias_yaw_rad``: constant vision bias (S2).
    - ``vision_dropout_probability``: probability that a vision frame is lost (reported as NaN).
    - ``pendulum_noise_rad``: potentiometer noise on the logged pendulum angle (never fed back).
    """

    _table: ClassVar[str] = "sensors"
    _positive: ClassVar[tuple[str, ...]] = ("encoder_counts_per_rev",)
    _nonneg: ClassVar[tuple[str, ...]] = ("vision_position_noise_m", "vision_yaw_noise_rad",
                                          "vision_dropout_probability", "pendulum_noise_rad")
    _integers: ClassVar[tuple[str, ...]] = ("encoder_counts_per_rev", "vision_latency_frames")
    ranges: ClassVar[dict[str, Range]] = {
        "encoder_counts_per_rev": Range(1, 2**40, "", "counts per revolution, up to 2^40"),
        "vision_position_noise_m": Range(0.0, 1.0, "m", "1 sigma"),
        "vision_yaw_noise_rad": Range(0.0, math.pi, "rad", "1 sigma"),
        "vision_latency_frames": Range(0, 10, "", "whole control periods"),
        "vision_bias_x_m": Range(-1.0, 1.0, "m", "a constant offset of the vision frame"),
        "vision_bias_y_m": Range(-1.0, 1.0, "m", "a constant offset of the vision frame"),
        "vision_bias_yaw_rad": Range(-math.pi, math.pi, "rad", "a constant offset of the vision frame"),
        "vision_dropout_probability": Range(0.0, 1.0, "", "a probability"),
        "pendulum_noise_rad": Range(0.0, math.pi, "rad", "1 sigma"),
    }

    encoder_counts_per_rev: int = 16384
    vision_position_noise_m: float = 5e-4
    vision_yaw_noise_rad: float = 5e-3
    vision_latency_frames: int = 1
    vision_bias_x_m: float = 0.0
    vision_bias_y_m: float = 0.0
    vision_bias_yaw_rad: float = 0.0
    vision_dropout_probability: float = 0.0
    pendulum_noise_rad: float = 3e-3

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.vision_dropout_probability > 1.0:
            raise ParameterError(
                f"sensors.vision_dropout_probability must be in [0, 1], got {self.vision_dropout_probability!r}"
            )


@_document_ranges
@dataclass(frozen=True)
class Timing(_Section):
    """Sample rate of the controller (and of the sensors) and the truth integrator's largest step."""

    _table: ClassVar[str] = "timing"
    _positive: ClassVar[tuple[str, ...]] = ("control_rate_hz", "max_integration_step_s")
    ranges: ClassVar[dict[str, Range]] = {
        "control_rate_hz": Range(1.0, 1e4, "Hz", "a digital controller's sample rate"),
        "max_integration_step_s": Range(1e-6, 0.1, "s", "the truth integrator's largest step; whether it resolves "
                                        "the beam modes is checked by the truth plant"),
    }

    control_rate_hz: float = 60.0
    max_integration_step_s: float = 1.0e-3

    @property
    def dt(self) -> float:
        """The control period T_s, s."""
        return 1.0 / self.control_rate_hz

    @property
    def substeps(self) -> int:
        """Integrator steps per control period (the step is T_s / substeps <= max_integration_step_s)."""
        return max(1, math.ceil(self.dt / self.max_integration_step_s - 1e-9))


_SECTIONS: dict[str, type[_Section]] = {
    "beam": Beam, "hub": Hub, "pad": Pad, "pendulum": Pendulum, "sensors": Sensors, "timing": Timing,
}
