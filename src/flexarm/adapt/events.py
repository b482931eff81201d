"""The adaptive controllers' decisions as typed, read-only records.

Each event is a frozen dataclass with ``time_s`` (s) and a class-level ``kind``; ``to_dict()`` gives the
JSON-ready dict ``{"time_s", "kind", ...fields}`` that ``flexarm.sim`` logs (``events.json`` keeps its shape).
Read an event by attribute (``event.kind``, ``event.snr``); an event is not a mapping.

The regulator emits ``Disturbance``, ``Detect``, ``Swap``, ``Revert`` and ``Fallback``; the baselines
(``flexarm.adapt.baselines``) emit ``RlsDetect`` and ``Swap`` (RLS) or ``ModelDetect``, ``ModelSwap`` and
``ModelRevert`` (multiple model), whose fields are their own evidence.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

__all__ = ["ControllerEvent", "Detect", "Disturbance", "Fallback", "ModelDetect", "ModelRevert", "ModelSwap",
           "Revert", "RlsDetect", "Swap"]


@dataclass(frozen=True)
class ControllerEvent:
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


@dataclass(frozen=True)
class RlsDetect(ControllerEvent):
    """The recursive-ARX baseline identified the payload: f̂ (Hz) from the median confirmed pole (rad/s), its
    damping ratio, the order of the deciding fit and the sliding window (s)."""

    identified_frequency_hz: float = 0.0
    pole_re: float = 0.0
    pole_im: float = 0.0
    damping: float = 0.0
    order: int = 0
    window_s: float = 0.0
    kind: ClassVar[str] = "detect"


@dataclass(frozen=True)
class ModelDetect(ControllerEvent):
    """The multiple-model baseline left the nominal: the leading model's frequency (Hz) and its posterior."""

    identified_frequency_hz: float = 0.0
    probability: float = 0.0
    kind: ClassVar[str] = "detect"


@dataclass(frozen=True)
class ModelSwap(Swap):
    """The multiple-model baseline swapped to a bank model (as ``Swap``), with the model's posterior."""

    probability: float = 0.0


@dataclass(frozen=True)
class ModelRevert(ControllerEvent):
    """The multiple-model baseline went back to ``controller`` (the nominal model), with its posterior."""

    controller: str = "nominal"
    probability: float = 0.0
    kind: ClassVar[str] = "revert"
