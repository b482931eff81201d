"""What ``flexarm.control.synthesis.synthesize`` asks and returns: its settings, its result, its error."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import FlexarmError, ParameterError
from ..params import Payload
from .design import LQGDesign
from .robustness import RobustnessReport

__all__ = ["SynthesisError", "SynthesisResult", "SynthesisSettings"]


class SynthesisError(FlexarmError, RuntimeError):
    """No design of the family passes the uncertainty set; the message says why and what would work."""


@dataclass(frozen=True)
class SynthesisSettings:
    """What ``synthesize`` asks of a design and how hard it searches.

    Attributes
    ----------
    sigma_min : float, default 1.0
        Every pole but the payload branch at σ ≤ −sigma_min (1/s) on the whole set (``robustness``'s check).
    sigma_margin : float, default 0.1
        Extra decay asked on the tuning plants (1/s), so that the draws and the continuous set's interior
        keep σ ≤ −sigma_min.
    branch_sigma : float, default 0.2
        The payload branch at σ ≤ −branch_sigma on every tuning plant (1/s).
    controller_radius : float, default 0.999
        The controller's own poles at |z| ≤ controller_radius.
    saturation_limit : float, default 0.999
        ``saturation_radius`` ≤ saturation_limit.
    min_disk_margin : float or None
        Disk margin (balanced, at the plant input, design point) at least this. None: for the nominal, its
        LQG start's; for a bank design, the least of the 'robust' LQG bank's over ``DEFAULT_GRID_HZ``
        (``bank_bounds``: the tuned bank is no worse than the worst design of the bank it starts from).
    max_noise_torque_n_m : float or None
        Noise-driven rms torque (design point) at most this, N·m. None: the nominal's start's; for a bank
        design, the largest of the 'robust' LQG bank's (``bank_bounds``).
    penalty : float, default 20.0
        μ of the exact penalty (per unit of constraint violation, 1/s).
    max_iter : int, default 400
        BFGS iterations per tuning round.
    worst_case_rounds : int, default 2
        Rounds of (tuning, worst-case search); the plants found join the tuning set.
    worst_case_starts : int, default 4
        Corners the worst-case search starts from (the worst ones), per latency.
    backtrack_halvings : int, default 10
        When the tuned gains fail the acceptance and the start passes it: halvings of the bisection for the
        largest step from the start towards them that passes (0: keep the start).
    """

    sigma_min: float = 1.0
    sigma_margin: float = 0.1
    branch_sigma: float = 0.2
    controller_radius: float = 0.999
    saturation_limit: float = 0.999
    min_disk_margin: float | None = None
    max_noise_torque_n_m: float | None = None
    penalty: float = 20.0
    max_iter: int = 400
    worst_case_rounds: int = 2
    worst_case_starts: int = 4
    backtrack_halvings: int = 10

    def __post_init__(self) -> None:
        for name in ("sigma_min", "sigma_margin", "branch_sigma", "penalty"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"SynthesisSettings.{name} must be >= 0 and finite, got {v!r}")
        for name in ("controller_radius", "saturation_limit"):
            v = getattr(self, name)
            if not 0 < v <= 1:
                raise ParameterError(f"SynthesisSettings.{name} must be in (0, 1], got {v!r}")
        for name in ("min_disk_margin", "max_noise_torque_n_m"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ParameterError(f"SynthesisSettings.{name} must be > 0 and finite (or None), got {v!r}")
        for name in ("max_iter", "worst_case_rounds", "worst_case_starts", "backtrack_halvings"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ParameterError(f"SynthesisSettings.{name} must be a non-negative integer, got {v!r}")


@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """A verified design (``synthesize``).

    Attributes
    ----------
    design : LQGDesign          the accepted design (the start's family, tuned gains)
    start : LQGDesign           the LQG it started from
    payload : Payload           what it was designed for (rigid: the nominal)
    report : RobustnessReport   ``robustness`` on the whole set (passed)
    start_report : RobustnessReport
    objective, start_objective : float
        −Re s of the payload branch at the design point (a bank design) or the loop's least decay (nominal),
        1/s, of the design and of its start.
    worst_case : tuple of dict  plants found by the worst-case search and added to the tuning set
    worst_case_margin : float   the least constraint slack the final worst-case search found (1/s; ≥ 0)
    seconds : float             wall time of the synthesis
    log : tuple of str          one line per round
    """

    design: LQGDesign
    start: LQGDesign
    payload: Payload
    report: RobustnessReport
    start_report: RobustnessReport
    objective: float
    start_objective: float
    worst_case: tuple[dict, ...]
    worst_case_margin: float
    seconds: float
    log: tuple[str, ...] = field(default=())
