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
    "Sensors",
    "Timing",
]

GRAVITY = 9.81
"""Gravitational acceleration used throughout, m/s² (physics.md §1.2)."""

PAPER_FREQUENCY_RANGE_HZ = (1.2, 2.5)
"""The paper's payloads: floating frequencies from 1.2 to 2.5 Hz (the controller bank's and Figure 4's span)."""

SLEW_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)
"""Peak acceleration of a minimum-jerk (quintic) slew of size 1 over a duration of 1, 5.7735 (at
t/T = 1/2 ∓ sqrt(3)/6)."""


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


class _Section:
    """Shared behaviour of the parameter groups: validation on construction, replace, dict round trip."""

    _table: ClassVar[str] = ""
    _positive: ClassVar[tuple[str, ...]] = ()
    _nonneg: ClassVar[tuple[str, ...]] = ()
    _integers: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if f.name in self._integers:
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ParameterError(f"{self._table}.{f.name} must be an integer, got {value!r}")
                if value < 0 or (f.name in self._positive and value == 0):
                    raise ParameterError(f"{self._table}.{f.name} must be positive, got {value!r}")
                continue
            v = _check_number(self._table, f.name, value, positive=f.name in self._positive,
                              nonneg=f.name in self._nonneg)
            object.__setattr__(self, f.name, v)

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


@dataclass(frozen=True)
class Hub(_Section):
    """Hub and motor: rotor + clamp inertia, viscous friction, torque limit, beam-root radius."""

    _table: ClassVar[str] = "hub"
    _positive: ClassVar[tuple[str, ...]] = ("inertia_kg_m2", "torque_limit_n_m")
    _nonneg: ClassVar[tuple[str, ...]] = ("friction_n_m_s", "radius_m")

    inertia_kg_m2: float = 0.05
    friction_n_m_s: float = 0.0
    torque_limit_n_m: float = 10.0
    radius_m: float = 0.0


@dataclass(frozen=True)
class Pad(_Section):
    """The payload pad on its air bearing, clamped to the beam tip.

    ``cg_offset_m`` (c) and ``pivot_offset_m`` (a_x) are measured from the beam tip along the beam axis
    (physics.md §1.2; both 0 in R1). ``mass_kg`` excludes the pendulum bob.
    """

    _table: ClassVar[str] = "pad"
    _positive: ClassVar[tuple[str, ...]] = ("mass_kg", "yaw_inertia_kg_m2")
    _nonneg: ClassVar[tuple[str, ...]] = ()

    mass_kg: float = 2.0
    yaw_inertia_kg_m2: float = 0.015
    cg_offset_m: float = 0.0
    pivot_offset_m: float = 0.0


@dataclass(frozen=True)
class Pendulum(_Section):
    """The pendulum hardware on the pad: a point bob on a light rod, hung from a pivot on a mast.

    ``time_constant_s`` is the free-decay envelope time constant on a fixed pivot (30 s, PAPER); the pivot
    damper is c_phi = 2 J_o / tau. The adjustable length must lie in [``min_length_m``,
    ``pivot_height_m``): the bob must clear the pad, which sits on the table (ASSUMED geometry).
    """

    _table: ClassVar[str] = "pendulum"
    _positive: ClassVar[tuple[str, ...]] = ("bob_mass_kg", "time_constant_s", "pivot_height_m", "min_length_m")
    _nonneg: ClassVar[tuple[str, ...]] = ()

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


@dataclass(frozen=True)
class Timing(_Section):
    """Sample rate of the controller (and of the sensors) and the truth integrator's largest step."""

    _table: ClassVar[str] = "timing"
    _positive: ClassVar[tuple[str, ...]] = ("control_rate_hz", "max_integration_step_s")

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
            Also check that the apparatus can run the paper's experiments (``check_usable``).

        Raises
        ------
        ConfigError
            An unreadable, binary or malformed file, an unknown table or key, a wrong type, an unphysical
            value, keys that contradict each other, or (with ``check``) an apparatus that cannot run the
            experiments; the message names the file, the key(s) and the value(s).
        """
        path = Path(path)
        data = read_toml(path, ConfigError, "configuration file")
        try:
            arm = cls.from_dict(data)
            if check:
                arm.check_usable()
        except ParameterError as exc:
            raise ConfigError(f"{path}: {exc}") from None
        return arm

    def to_toml(self, path: str | Path) -> None:
        """Write every parameter to a TOML file that ``from_toml`` reads back identically."""
        import tomli_w

        Path(path).write_text(tomli_w.dumps(self.to_dict()), encoding="utf-8")

    # -- can it run the experiments? ------------------------------------------------------------------------
    def check_usable(self) -> None:
        """Raise ``ParameterError`` if this apparatus cannot run the paper's experiments, naming the key(s).

        Checked (the thresholds, and why):

        - **pendulum range**: every floating frequency of the paper's range ``PAPER_FREQUENCY_RANGE_HZ``
          (1.2–2.5 Hz, the span of the controller bank and of the critical region) needs a length within
          [``pendulum.min_length_m``, ``pendulum.pivot_height_m``); the message says which frequencies
          cannot be set.
        - **torque limit**, two lower bounds; below either, the motor cannot do what the experiments ask
          even with nothing else to do: (a) the feedforward peak of the drop-and-slew's slew,
          J·5.7735·slew/T² (J the rigid-body inertia about the hub of the nominal design model; R1: 0.75 N·m
          for 0.4 rad in 3 s), without which the arm cannot follow the slew's reference at all; (b) the
          torque that takes the angular momentum of the disturbance test's tip impulse (0.5 N·s at the pad,
          times its radius from the hub axis) out within one period of the slowest pendulum of the range
          (1/1.2 Hz; R1: 0.6 N·m): a loop at its limit for longer is not controlling the swing, which
          grows or decays on its own meanwhile.
        - **control rate**: the nominal (rigid-payload) LQG designed at ``timing.control_rate_hz`` must
          stabilise the linearised loop with a rigid payload and with a free pendulum at every 0.1 Hz of
          the range. With R1's default (robust) nominal recipe it does from 15 Hz up (at 14 Hz a pole at
          +0.03/s with a 2.5 Hz pendulum, at 10 Hz +0.20/s with a 1.2 Hz one).

        Costs 0.1-0.4 s (one LQG design, 15 linearisations and closed-loop eigenvalue problems).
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

        from .control.analysis import closed_loop
        from .control.bank import DEFAULT_GRID_HZ
        from .control.design import nominal_design
        from .sim.scenarios import DISTURBANCE_IMPULSE_N_S, drop_and_slew

        limit = self.hub.torque_limit_n_m
        try:
            design = nominal_design(self)
        except (ParameterError, ValueError, ArithmeticError) as exc:
            raise ParameterError(f"no nominal LQG can be designed for this apparatus at timing.control_rate_hz = "
                                 f"{self.timing.control_rate_hz:g} Hz ({exc})") from None
        slew = drop_and_slew()
        setpoint = next(e.setpoint_rad for e in slew.events if hasattr(e, "setpoint_rad"))
        slew_peak = design.model.rigid_inertia * SLEW_PEAK_ACCELERATION * abs(setpoint) / slew.slew_duration_s**2
        radius = self.hub.radius_m + self.beam.length_m + self.pad.cg_offset_m
        impulse_torque = DISTURBANCE_IMPULSE_N_S * radius * f_lo
        needs = [(slew_peak, f"the drop-and-slew's feedforward peak ({abs(setpoint):g} rad in "
                             f"{slew.slew_duration_s:g} s with J = {design.model.rigid_inertia:.3g} kg·m²)"),
                 (impulse_torque, f"the torque that stops the disturbance test's {DISTURBANCE_IMPULSE_N_S:g} N·s "
                                  f"tip impulse within one period of a {f_lo:g} Hz pendulum")]
        short = [f"{what}: {need:.3g} N·m" for need, what in needs if limit < need]
        if short:
            raise ParameterError(f"hub.torque_limit_n_m = {limit:g} N·m is too small for the experiments; it is "
                                 f"below {' and '.join(short)}")

        rate = self.timing.control_rate_hz
        payloads = [Payload.rigid(), *(Payload.pendulum(float(f)) for f in DEFAULT_GRID_HZ)]
        for payload in payloads:
            cl = closed_loop(design, self, payload)
            if not cl.stable:
                what = ("a rigid payload" if payload.kind == "rigid"
                        else f"a {payload.floating_frequency_hz:g} Hz pendulum")
                raise ParameterError(
                    f"timing.control_rate_hz = {rate:g} Hz: the nominal LQG designed at that rate does not stabilise "
                    f"the loop with {what} (closed-loop pole at {max(cl.s.real):+.3g}/s); too slow a rate for "
                    f"this arm (R1 needs >= 15 Hz; the self-tuning regulator's default settings >= 47 Hz)")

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
