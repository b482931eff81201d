"""The supervisor's modes, its settings and its strategies: the bank, the policies after a swap (``Latch``,
``Reidentify``), the model-free route (``ModelFree``) and the saturation fallback (``SaturationFallback``).
``flexarm.adapt.supervisor.decide`` reads them.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from ..errors import ParameterError

__all__ = ["Bank", "Latch", "Mode", "ModelFree", "Reidentify", "SaturationFallback", "SupervisorSettings",
           "policy_named"]


class Mode(enum.Enum):
    """What the supervisor is doing."""

    NOMINAL = "nominal"
    """The nominal controller runs; no detector holds a candidate."""
    CANDIDATE = "candidate"
    """The nominal controller runs; a detector holds a candidate (the payload estimate and the candidate
    controller's estimator run)."""
    ADAPTED = "adapted"
    """A bank controller runs."""
    HELD = "held"
    """The nominal controller runs after a fallback; no swap until the hold ends."""


class Bank(enum.Enum):
    """Which design a swap brings in."""

    GRID = "grid"
    """The bank design nearest to f̂ (``ControllerBank.nearest``: the paper's gain scheduling)."""
    ON_DEMAND = "on-demand"
    """A design for f̂ itself (``ControllerBank.design``: the paper's gain calculation; about 10 ms in the swap's
    step unless cached)."""


def _positive(owner: str, name: str, v, *, zero: bool = False) -> None:
    ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and (v >= 0 if zero else v > 0)
    if not ok:
        raise ParameterError(f"{owner}.{name} must be {'>= 0' if zero else '> 0'}, got {v!r}")


@dataclass(frozen=True)
class Latch:
    """After a swap keep the identified controller; the fits are recorded and decide nothing."""

    def watches(self) -> bool:
        """Whether fits after a swap can lead to a revert."""
        return False


@dataclass(frozen=True)
class Reidentify:
    """After a swap keep watching: a critical pole confirmed at SNR >= ``min_snr`` reverts to the nominal.

    Attributes
    ----------
    min_snr : float
        Smallest ``ModalFit.snr`` of a critical pole that, after a swap, counts as the pendulum reappearing.
    """

    min_snr: float = 50.0

    def __post_init__(self) -> None:
        _positive("Reidentify", "min_snr", self.min_snr)

    def watches(self) -> bool:
        """Whether fits after a swap can lead to a revert."""
        return True


_POLICIES = {"latch": Latch, "reidentify": Reidentify}


def policy_named(name: str) -> Latch | Reidentify:
    """The policy object of a name ('latch' or 'reidentify', with its defaults), for a command line."""
    if name not in _POLICIES:
        raise ParameterError(f"policy must be one of {tuple(_POLICIES)}, got {name!r}")
    return _POLICIES[name]()


@dataclass(frozen=True)
class ModelFree:
    """The model-free route: when no payload estimate is believed within ``patience_s`` of ESPRIT's
    confirmation (the arm differs from its model too much for the known-arm likelihood), swap on ESPRIT's own
    frequency through the locus, as the paper does, if the last estimate still finds a pendulum near it.

    Attributes
    ----------
    patience_s : float
        How long a confirmed ESPRIT candidate waits for a believed estimate (s).
    min_swing_rad : float
        Smallest swing amplitude of the last estimate, believed or not, for such a swap (rad).
    min_snr : float
        Least SNR of the confirming ESPRIT fits for such a swap.
    """

    patience_s: float = 1.0
    min_swing_rad: float = math.radians(2.0)
    min_snr: float = 10.0

    def __post_init__(self) -> None:
        for name in ("patience_s", "min_swing_rad", "min_snr"):
            _positive("ModelFree", name, getattr(self, name))


@dataclass(frozen=True)
class SaturationFallback:
    """Under a bank controller, the motor at its torque limit in at least ``fraction`` of the last ``window_s``
    hands the loop back to the nominal controller; no swap for ``hold_s``, doubled at each further fallback and
    forgotten after ten holds without one (for bank designs that are not stable under saturation).

    Attributes
    ----------
    window_s : float
        The window of applied torques (s).
    fraction : float
        Share of the window at the limit that falls back, in (0, 1].
    hold_s : float
        No swap for this long after the first fallback (s).
    """

    window_s: float = 0.2
    fraction: float = 0.5
    hold_s: float = 2.0

    def __post_init__(self) -> None:
        _positive("SaturationFallback", "window_s", self.window_s)
        _positive("SaturationFallback", "hold_s", self.hold_s, zero=True)
        if not (isinstance(self.fraction, int | float) and 0 < self.fraction <= 1):
            raise ParameterError(f"SaturationFallback.fraction must be in (0, 1], got {self.fraction!r}")


@dataclass(frozen=True)
class SupervisorSettings:
    """The supervisor's settings (defaults tuned on R1, docs/tuning.md).

    Attributes
    ----------
    bank : Bank
        The design a swap brings in.
    policy : Latch or Reidentify
        What follows a swap.
    dwell_s : float
        Least time between two switches of the controller, except a fallback (s).
    agreement : float
        Largest relative difference between ESPRIT's candidate (through the locus) and f̂ at a swap.
    model_free : ModelFree or None
        The model-free route (None: a swap needs a believed estimate).
    fallback : SaturationFallback or None
        The saturation fallback (None, the default: never).
    """

    bank: Bank = Bank.GRID
    policy: Latch | Reidentify = field(default_factory=Latch)
    dwell_s: float = 1.0
    agreement: float = 0.15
    model_free: ModelFree | None = field(default_factory=ModelFree)
    fallback: SaturationFallback | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.bank, Bank):
            raise ParameterError(f"bank must be a Bank ({', '.join(f'Bank.{b.name}' for b in Bank)}), "
                                 f"got {self.bank!r}")
        if not isinstance(self.policy, Latch | Reidentify):
            raise ParameterError(f"policy must be a Latch or a Reidentify, got {self.policy!r}")
        _positive("SupervisorSettings", "dwell_s", self.dwell_s, zero=True)
        if not (isinstance(self.agreement, int | float) and 0 < self.agreement < 1):
            raise ParameterError(f"SupervisorSettings.agreement must be in (0, 1), got {self.agreement!r}")
        if self.model_free is not None and not isinstance(self.model_free, ModelFree):
            raise ParameterError(f"model_free must be a ModelFree or None, got {self.model_free!r}")
        if self.fallback is not None and not isinstance(self.fallback, SaturationFallback):
            raise ParameterError(f"fallback must be a SaturationFallback or None, got {self.fallback!r}")
