"""The adaptive controllers' decisions as typed, read-only records.

Each event is a frozen dataclass with ``time_s`` (s) and a class-level ``kind``; ``to_dict()`` gives the
JSON-ready dict ``{"time_s", "kind", ...fields}`` that ``flexarm.sim`` logs (``events.json`` keeps its shape),
and an event also reads like that dict (``event["kind"]``, ``event.get("snr")``) for code written against
the dicts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

__all__ = ["ControllerEvent", "Detect", "Disturbance", "Fallback", "Revert", "Swap"]


@dataclass(frozen=True)
class ControllerEvent(Mapping):
    """Base of the decisions: the time (s) and the kind."""

    time_s: float
    kind: ClassVar[str] = "controller"

    def to_dict(self) -> dict[str, Any]:
        """``{"time_s": ..., "kind": ..., <the other fields in order>}``."""
        out: dict[str, Any] = {"time_s": self.time_s, "kind": self.kind}
        for f in dataclasses.fields(self):
            if f.name != "time_s":
                v = getattr(self, f.name)
                out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    def __getitem__(self, key: str) -> Any:
        return self.to_dict()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.to_dict())

    def __len__(self) -> int:
        return len(dataclasses.fields(self)) + 1


@dataclass(frozen=True)
class Disturbance(ControllerEvent):
    """The disturbance gate shut: an unmeasured input, seen at ``innovation_sigma`` running standard deviations."""

    innovation_sigma: float = 0.0
    kind: ClassVar[str] = "disturbance"


@dataclass(frozen=True)
class Detect(ControllerEvent):
    """The payload identified: the estimate f̂ (Hz), its Cramér–Rao σ (Hz), the record it was fitted to (s),
    its cost in model evaluations, and ESPRIT's confirmed candidate: the median pole (rad/s), its damped
    frequency (Hz), damping ratio, the least SNR of the confirming fits, the window (s), the confirming fits'
    times (s), the detector and the pole's floating frequency through the locus (Hz)."""

    identified_frequency_hz: float = 0.0
    sigma_hz: float = 0.0
    record_s: float = 0.0
    estimate_evaluations: int = 0
    pole_re: float = 0.0
    pole_im: float = 0.0
    damped_frequency_hz: float = 0.0
    damping: float = 0.0
    snr: float = 0.0
    window_start_s: float = 0.0
    window_end_s: float = 0.0
    confirming_fit_times_s: tuple[float, ...] = ()
    detector: int = 0
    esprit_frequency_hz: float = 0.0
    kind: ClassVar[str] = "detect"


@dataclass(frozen=True)
class Swap(ControllerEvent):
    """A bank controller swapped in: for f̂ (Hz), designed at ``grid_frequency_hz`` (Hz), named ``controller``."""

    identified_frequency_hz: float = 0.0
    grid_frequency_hz: float = 0.0
    controller: str = ""
    kind: ClassVar[str] = "swap"


@dataclass(frozen=True)
class Revert(ControllerEvent):
    """Policy 'reidentify': the critical pole reappeared after a swap; back to ``controller`` (the nominal).
    ESPRIT's evidence as in ``Detect``, and the order of the deciding fit."""

    controller: str = "nominal"
    pole_re: float = 0.0
    pole_im: float = 0.0
    damped_frequency_hz: float = 0.0
    damping: float = 0.0
    snr: float = 0.0
    window_start_s: float = 0.0
    window_end_s: float = 0.0
    confirming_fit_times_s: tuple[float, ...] = ()
    detector: int = 0
    esprit_frequency_hz: float = 0.0
    order: int = 0
    kind: ClassVar[str] = "revert"


@dataclass(frozen=True)
class Fallback(ControllerEvent):
    """A bank controller at the torque limit for ``saturated_fraction`` of ``window_s`` (s) handed the loop
    back to ``controller``; no swap for ``hold_s`` (s)."""

    controller: str = "nominal"
    from_controller: str = ""
    saturated_fraction: float = 0.0
    window_s: float = 0.0
    hold_s: float = 0.0
    kind: ClassVar[str] = "fallback"
