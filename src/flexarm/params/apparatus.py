"""The whole apparatus (``Apparatus``): its sections, the reference R1, dict and TOML, the pendulum's reach."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ConfigError, ParameterError
from .sections import (
    _SECTIONS,
    GRAVITY,
    PAPER_FREQUENCY_RANGE_HZ,
    Beam,
    Hub,
    Pad,
    Pendulum,
    Sensors,
    Timing,
    _check_number,
    read_toml,
)

__all__ = ["Apparatus"]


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
