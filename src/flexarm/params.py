"""Parameters of the apparatus and of the payload.

Everything is a frozen dataclass in SI units. ``Apparatus.reference()`` is the reference apparatus R1 of
``physics.md`` §1.2 (ASSUMED numbers: the hardware ones are unpublished). A TOML file holds the same tables
and keys as the dataclasses (see ``Apparatus.from_toml``); every key is optional and defaults to R1.

The payload is described by ``Payload``: rigid, or a pendulum of given *floating* frequency (the frequency of
the pendulum with the pad detached from the arm and floating on the air bearing, physics.md §2 item 3),
locked at an angle or free. The pendulum length follows from that frequency by the recoil formula

    omega_f**2 = (g / l) * (1 + m / M_eff),   1 / M_eff = 1 / M_p + d**2 / I_p     (physics.md §2, item 3)

with d the moment arm of the swing line about the pad CG (d = pivot offset along the pad axis).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from .errors import ConfigError, ParameterError

__all__ = [
    "GRAVITY",
    "PAPER_FREQUENCY_RANGE_HZ",
    "Apparatus",
    "Beam",
    "Hub",
    "Pad",
    "Payload",
    "Pendulum",
    "Range",
    "Sensors",
    "Timing",
]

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
        return dataclasses.asdict(self)  # type: ignore[call-overload]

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


@dataclass(frozen=True)
class Apparatus:
    """The whole apparatus: beam, hub/motor, pad, pendulum hardware, sensors, timing.

    Examples
    --------
    >>> arm = Apparatus.reference()
    >>> round(arm.beam.flexural_rigidity, 2)
    375.1
    >>> stiffer = arm.replace(beam={"thickness_m": 0.012})
    """

    beam: Beam = field(default_factory=Beam)
    hub: Hub = field(default_factory=Hub)
    pad: Pad = field(default_factory=Pad)
    pendulum: Pendulum = field(default_factory=Pendulum)
    sensors: Sensors = field(default_factory=Sensors)
    timing: Timing = field(default_factory=Timing)

    def __post_init__(self) -> None:
        for name, cls in _SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise ParameterError(f"Apparatus.{name} must be a {cls.__name__}, got {getattr(self, name)!r}")

    @classmethod
    def reference(cls) -> Apparatus:
        """The reference apparatus R1 of physics.md §1.2."""
        return cls()

    def replace(self, **changes: Any) -> Apparatus:
        """A copy with whole sections replaced, or partly updated from a mapping.

        ``arm.replace(pad={"mass_kg": 3.0})`` changes one key; ``arm.replace(pad=Pad(...))`` a whole section.
        """
        new: dict[str, Any] = {}
        for name, value in changes.items():
            if name not in _SECTIONS:
                raise ParameterError(f"Apparatus has no section {name!r}; sections: {', '.join(_SECTIONS)}")
            if isinstance(value, dict):
                current = getattr(self, name).to_dict()
                unknown = set(value) - set(current)
                if unknown:
                    raise ParameterError(f"unknown key(s) {sorted(unknown)} for section {name!r}")
                current.update(value)
                value = _SECTIONS[name](**current)
            new[name] = value
        return dataclasses.replace(self, **new)

    # -- dict / TOML -------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {name: getattr(self, name).to_dict() for name in _SECTIONS}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Apparatus:
        """Build from nested tables; every table and key optional (R1 defaults)."""
        if not isinstance(data, dict):
            raise ConfigError(f"configuration must be a table of tables, got {data!r}")
        sections = {}
        for name, table in data.items():
            if name not in _SECTIONS:
                raise ConfigError(f"unknown table [{name}]; known tables: {', '.join(_SECTIONS)}")
            sections[name] = _SECTIONS[name].from_dict(table)
        return cls(**sections)

    @classmethod
    def from_toml(cls, path: str | Path, *, check: bool = True) -> Apparatus:
        """Read a TOML file with tables ``[beam] [hub] [pad] [pendulum] [sensors] [timing]``.

        Parameters
        ----------
        path : str or Path
        check : bool, default True
            Also check that the pendulum's geometry reaches the paper's frequencies (``check_pendulum_range``,
            parameters alone). Reading a file designs nothing: whether the apparatus can run the experiments
            (torque limit, control rate) is ``flexarm.feasibility.check_usable``, which the CLI calls.

        Raises
        ------
        ConfigError
            An unreadable, binary or malformed file, an unknown table or key, a wrong type, an unphysical
            value, keys that contradict each other, or (with ``check``) a pendulum range that cannot set the
            paper's frequencies; the message names the file, the key(s) and the value(s).
        """
        path = Path(path)
        data = read_toml(path, ConfigError, "configuration file")
        try:
            arm = cls.from_dict(data)
            if check:
                arm.check_pendulum_range()
        except ParameterError as exc:
            raise ConfigError(f"{path}: {exc}") from None
        return arm

    def to_toml(self, path: str | Path) -> None:
        """Write every parameter to a TOML file that ``from_toml`` reads back identically."""
        import tomli_w

        Path(path).write_text(tomli_w.dumps(self.to_dict()), encoding="utf-8")

    # -- the pendulum's range (parameters alone) ------------------------------------------------------------
    def check_pendulum_range(self) -> None:
        """Raise ``ParameterError`` if a floating frequency of the paper's range ``PAPER_FREQUENCY_RANGE_HZ``
        (1.2–2.5 Hz, the span of the controller bank and of the critical region) needs a length outside
        [``pendulum.min_length_m``, ``pendulum.pivot_height_m``); the message says which frequencies cannot be
        set. The checks that need a design and the scenarios (torque limit, control rate) are
        ``flexarm.feasibility.check_usable``'s, which calls this one first.
        """
        f_lo, f_hi = PAPER_FREQUENCY_RANGE_HZ
        p = self.pendulum
        reach_lo, reach_hi = self.floating_frequency_for(p.pivot_height_m), self.floating_frequency_for(p.min_length_m)
        if not (reach_lo < f_lo and f_hi <= reach_hi):
            missing = [f"{f_lo:g}–{min(reach_lo, f_hi):.3g} Hz" if reach_lo >= f_lo else "",
                       f"{max(reach_hi, f_lo):.3g}–{f_hi:g} Hz" if reach_hi < f_hi else ""]
            raise ParameterError(
                f"pendulum.pivot_height_m = {p.pivot_height_m:g} m and pendulum.min_length_m = {p.min_length_m:g} m "
                f"allow floating frequencies of {reach_lo:.3f}–{reach_hi:.3f} Hz only (with pendulum.bob_mass_kg = "
                f"{p.bob_mass_kg:g}, pad.mass_kg = {self.pad.mass_kg:g}); the paper's payloads at "
                f"{' and '.join(m for m in missing if m)} cannot be set (the range used is {f_lo:g}–{f_hi:g} Hz)")

    # -- derived quantities --------------------------------------------------------------------------------
    @property
    def effective_pad_mass(self) -> float:
        """M_eff with 1/M_eff = 1/M_p + d²/I_p, d = pivot offset (physics.md §2 item 3), kg."""
        d = self.pad.pivot_offset_m
        return 1.0 / (1.0 / self.pad.mass_kg + d * d / self.pad.yaw_inertia_kg_m2)

    def pendulum_length_for(self, floating_frequency_hz: float) -> float:
        """Point-bob length l that floats at ``floating_frequency_hz`` (physics.md §2 item 3), m.

        Raises ``ParameterError`` if the length falls outside [min_length_m, pivot_height_m).
        """
        f = _check_number("Payload", "floating_frequency_hz", floating_frequency_hz, positive=True)
        omega = 2.0 * math.pi * f
        length = GRAVITY / omega**2 * (1.0 + self.pendulum.bob_mass_kg / self.effective_pad_mass)
        lo, hi = self.pendulum.min_length_m, self.pendulum.pivot_height_m
        if not lo <= length < hi:
            f_lo = self.floating_frequency_for(hi)
            f_hi = self.floating_frequency_for(lo)
            raise ParameterError(
                f"floating_frequency_hz={f!r} needs a pendulum length of {length:.4g} m, outside what the "
                f"geometry allows [{lo:g}, {hi:g}) m (pendulum.min_length_m, pendulum.pivot_height_m); "
                f"allowed floating frequencies are ({f_lo:.3f}, {f_hi:.3f}] Hz"
            )
        return length

    def floating_frequency_for(self, length_m: float) -> float:
        """Inverse of ``pendulum_length_for``: floating frequency of a point bob of length ``length_m``, Hz."""
        length = _check_number("Payload", "length_m", length_m, positive=True)
        omega2 = GRAVITY / length * (1.0 + self.pendulum.bob_mass_kg / self.effective_pad_mass)
        return math.sqrt(omega2) / (2.0 * math.pi)


@dataclass(frozen=True)
class Payload:
    """What the pad carries: a rigid payload, or a pendulum (locked at an angle, or free).

    Use the constructors: ``Payload.rigid()``, ``Payload.pendulum(floating_frequency_hz=1.8)`` (or
    ``length_m=...``), then ``.locked(angle_rad)`` / ``.released()``. The pendulum length is resolved against
    an apparatus (``length(apparatus)``), because the floating frequency depends on the bob and pad masses.

    Attributes
    ----------
    kind : {'rigid', 'pendulum'}
    floating_frequency_hz : float or None
        The payload parameter of the paper: frequency with the pad detached and floating, Hz.
    length_m : float or None
        Alternatively, the pendulum length itself, m.
    is_locked : bool
        Locked pendulum: a rigid payload with the bob held at ``lock_angle_rad`` from the vertical.
    lock_angle_rad : float
    """

    kind: str = "rigid"
    floating_frequency_hz: float | None = None
    length_m: float | None = None
    is_locked: bool = True
    lock_angle_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("rigid", "pendulum"):
            raise ParameterError(f"Payload.kind must be 'rigid' or 'pendulum', got {self.kind!r}")
        if self.kind == "pendulum":
            if (self.floating_frequency_hz is None) == (self.length_m is None):
                raise ParameterError("a pendulum payload needs exactly one of floating_frequency_hz or length_m, "
                                     f"got floating_frequency_hz={self.floating_frequency_hz!r}, "
                                     f"length_m={self.length_m!r}")
            if self.floating_frequency_hz is not None:
                _check_number("Payload", "floating_frequency_hz", self.floating_frequency_hz, positive=True)
            if self.length_m is not None:
                _check_number("Payload", "length_m", self.length_m, positive=True)
        a = _check_number("Payload", "lock_angle_rad", self.lock_angle_rad)
        if abs(a) >= math.pi / 2:
            raise ParameterError(f"Payload.lock_angle_rad must be within (-pi/2, pi/2), got {a!r}")
        if self.kind == "rigid" and (not self.is_locked or a != 0.0):
            raise ParameterError("a rigid payload has no pendulum to release or tilt; use Payload.pendulum(...)")

    @classmethod
    def rigid(cls) -> Payload:
        """A rigid payload: the bob is part of the pad, held at the pivot (no pendulum degree of freedom)."""
        return cls()

    @classmethod
    def pendulum(cls, floating_frequency_hz: float | None = None, *, length_m: float | None = None) -> Payload:
        """A free pendulum of the given floating frequency (Hz) or length (m)."""
        return cls(kind="pendulum", floating_frequency_hz=floating_frequency_hz, length_m=length_m,
                   is_locked=False)

    def locked(self, angle_rad: float = 0.0) -> Payload:
        """The same pendulum, mechanically locked at ``angle_rad`` from the vertical (rigid payload)."""
        if self.kind != "pendulum":
            raise ParameterError("only a pendulum payload can be locked at an angle")
        return dataclasses.replace(self, is_locked=True, lock_angle_rad=angle_rad)

    def released(self) -> Payload:
        """The same pendulum, free to swing."""
        if self.kind != "pendulum":
            raise ParameterError("a rigid payload cannot be released")
        return dataclasses.replace(self, is_locked=False, lock_angle_rad=0.0)

    @property
    def is_dynamic(self) -> bool:
        """True for a free pendulum (a degree of freedom of its own)."""
        return self.kind == "pendulum" and not self.is_locked

    def length(self, apparatus: Apparatus) -> float:
        """Pendulum length on ``apparatus``, m (0.0 for a rigid payload: bob at the pivot)."""
        if self.kind == "rigid":
            return 0.0
        if self.length_m is not None:
            lo, hi = apparatus.pendulum.min_length_m, apparatus.pendulum.pivot_height_m
            if not lo <= self.length_m < hi:
                raise ParameterError(f"Payload.length_m={self.length_m!r} is outside what the geometry allows "
                                     f"[{lo:g}, {hi:g}) m")
            return float(self.length_m)
        # __post_init__ guarantees exactly one of length_m and floating_frequency_hz for a pendulum
        return apparatus.pendulum_length_for(float(self.floating_frequency_hz))  # type: ignore[arg-type]

    def floating_frequency(self, apparatus: Apparatus) -> float | None:
        """Floating frequency on ``apparatus``, Hz (None for a rigid payload)."""
        if self.kind == "rigid":
            return None
        if self.floating_frequency_hz is not None:
            apparatus.pendulum_length_for(self.floating_frequency_hz)  # validates the geometry
            return float(self.floating_frequency_hz)
        return apparatus.floating_frequency_for(self.length(apparatus))
