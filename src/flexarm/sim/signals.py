"""The closed loop's log: the signals of every sample (time first, named columns) and the run's events."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from ..errors import ParameterError

__all__ = ["SIGNALS", "ClosedLoopLog", "RunEvent", "Signals"]


SIGNALS: tuple[tuple[str, str, str], ...] = (
    ("time_s", "s", "sample time t_k"),
    ("setpoint_rad", "rad", "payload-angle set point r_k given to the controller"),
    ("reference_rad", "rad", "shaped payload-angle reference of the controller (set point if none)"),
    ("hub_angle_rad", "rad", "true hub angle theta"),
    ("pad_x_m", "m", "true inertial x of the pad CG"),
    ("pad_y_m", "m", "true inertial y of the pad CG"),
    ("payload_position_m", "m", "true payload tangential position, the arc R_c atan2(y, x)"),
    ("payload_setpoint_m", "m", "set point as a payload position, R_c * r"),
    ("payload_reference_m", "m", "reference payload position, R_c * reference"),
    ("payload_error_m", "m", "payload position minus its reference"),
    ("pad_yaw_rad", "rad", "true inertial pad yaw"),
    ("deflection_m", "m", "true tangential deflection of the pad CG in the hub frame"),
    ("pendulum_angle_rad", "rad", "TRUE pendulum angle (logging only, never fed back)"),
    ("potentiometer_rad", "rad", "pendulum potentiometer reading (logging only, never fed back)"),
    ("y_hub_angle_rad", "rad", "measured hub angle given to the controller (encoder)"),
    ("y_payload_position_m", "m", "measured payload position given to the controller (vision, NaN if lost)"),
    ("y_payload_yaw_rad", "rad", "measured payload yaw given to the controller (vision, NaN if lost)"),
    ("torque_command_n_m", "N·m", "torque returned by the controller"),
    ("torque_applied_n_m", "N·m", "torque applied by the motor (saturated), held over the period"),
    ("vision_valid", "1", "1 if the vision frame reached the controller, 0 if lost"),
    ("pendulum_locked", "1", "1 while the pendulum is locked"),
    ("active_controller", "index", "index into Signals.controller_names of the controller in use"),
)
_COL = {name: i for i, (name, _, _) in enumerate(SIGNALS)}


@dataclass(frozen=True, eq=False)
class Signals:
    """Time-first log of a run: ``data`` of shape (n_samples, n_signals) with named columns.

    ``signals["hub_angle_rad"]`` is a column (a read-only view, shape (n_samples,)); ``names``, ``units``
    and ``descriptions`` list them in order (see ``SIGNALS``). ``controller_names`` decodes the
    ``active_controller`` column; ``active_controller()`` gives the names per sample.
    """

    data: np.ndarray
    names: tuple[str, ...]
    units: tuple[str, ...]
    descriptions: tuple[str, ...]
    controller_names: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.data.ndim != 2 or self.data.shape[1] != len(self.names):
            raise ParameterError(f"data must have shape (n_samples, {len(self.names)}), got {self.data.shape}")
        self.data.setflags(write=False)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"no signal {name!r}; signals: {', '.join(self.names)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self.names

    def __len__(self) -> int:
        return self.data.shape[0]

    @property
    def t(self) -> np.ndarray:
        """Sample times, s, shape (n_samples,)."""
        return self["time_s"]

    @property
    def dt(self) -> float:
        t = self.t
        return float(t[1] - t[0]) if t.size > 1 else math.nan

    def active_controller(self) -> np.ndarray:
        """Name of the controller in use at each sample, shape (n_samples,), dtype str."""
        return np.asarray(self.controller_names)[self["active_controller"].astype(int)]

    def unit(self, name: str) -> str:
        return self.units[self.names.index(name)]


_ENVELOPE = ("time_s", "kind", "source", "sample")


@dataclass(frozen=True)
class RunEvent:
    """One entry of a run's event log: a scenario action or a controller's decision, read-only.

    ``time_s`` (s since the start), ``kind`` (``"impulse"``, ``"release"``, ``"slew_start"``, ``"swap"``, ...),
    ``source`` (``"scenario"`` or ``"controller"``), ``sample`` (the sample it acted at; None for an impulse,
    which acts inside the plant's integration), ``details`` (the other fields, a read-only mapping: the
    scenario action's parameters and what the engine measured, or the controller event's evidence) and
    ``event``, the object it records (the scenario ``Event``, the controller's typed event of
    ``flexarm.adapt.events``, or None for a controller's plain dict). ``to_dict()`` is the JSON-ready dict of
    ``events.json``, its keys in the order the engine logged them.
    """

    time_s: float
    kind: str
    source: str
    sample: int | None
    details: Mapping[str, Any]
    event: Any = field(default=None, compare=False, repr=False)
    keys: tuple[str, ...] = field(default=(), compare=False, repr=False)

    @classmethod
    def from_dict(cls, entry: Mapping[str, Any], event: Any = None) -> RunEvent:
        """The record of the logged dict ``entry`` (``time_s`` and ``kind`` required), keeping its key order."""
        missing = [k for k in ("time_s", "kind") if k not in entry]
        if missing:
            raise ParameterError(f"a run event needs {missing[0]!r}, got {dict(entry)!r}")
        sample = entry.get("sample")
        return cls(time_s=float(entry["time_s"]), kind=str(entry["kind"]), source=str(entry.get("source", "")),
                   sample=None if sample is None else int(sample),
                   details=MappingProxyType({k: v for k, v in entry.items() if k not in _ENVELOPE}),
                   event=event, keys=tuple(entry))

    def to_dict(self) -> dict[str, Any]:
        """``{"time_s", "kind", "source", "sample", ...details}`` in the logged order (no ``sample`` if None)."""
        full = {"time_s": self.time_s, "kind": self.kind, "source": self.source, "sample": self.sample,
                **self.details}
        keys = self.keys or tuple(k for k in full if not (k == "sample" and self.sample is None))
        return {k: full[k] for k in keys}


@dataclass(frozen=True, eq=False)
class ClosedLoopLog:
    """What ``simulate`` returns: the signals, the events in time order (``RunEvent``) and the wall time (s)."""

    signals: Signals
    events: list[RunEvent]
    wall_time_s: float
