"""Real time as a wrapper: the regulator's work spread over control periods within a budget, BLAS held.

The self-tuning regulator alone (``SelfTuningRegulator``) does each ESPRIT fit whole in the period it is due
and runs each payload estimate to its end in the period it works: the decisions come as early as the data
allow, and the worst step holds a whole estimate (tens of milliseconds). ``RealTime`` runs the same algorithm
in a loop with a deadline:

- each ESPRIT fit is spread over two periods (the window's subspace in the period the fit is due, the order,
  shift solve and poles in the next);
- the payload estimate does ``budget_units`` model evaluations in a period, less the two units that a period
  feeding the detectors or finishing a fit spends on them (at least one);
- BLAS is held to ``blas_threads`` while a period identifies and estimates.

The budget is counted in work units (a model evaluation, half a fit), not in time, so that a run stays
deterministic: the same inputs give the same torques and decisions on any machine. Its decisions are those of
the algorithm alone on the evidence it has, each one later by the latency of the spread work.
"""

from __future__ import annotations

import contextlib

import numpy as np

from .._threads import one_blas_thread
from ..errors import ParameterError
from .regulator import SelfTuningRegulator

__all__ = ["IDENTIFICATION_UNITS", "RealTime"]

IDENTIFICATION_UNITS = 2
"""Work units of a period that feeds the detectors (rank-one updates and a due fit's first half) or finishes a
fit: at most about a model evaluation's time each."""


class RealTime:
    """A self-tuning regulator in a real-time loop (see the module notes).

    Follows the controller protocol (``dt``, ``reset()``, ``step(y, r) -> torque``); every other attribute
    (``events``, ``history``, ``mode``, ``drain_events()``, ...) is the regulator's.

    Parameters
    ----------
    regulator : SelfTuningRegulator
    budget_units : int, default 3
        Work units per control period (one model evaluation of the payload estimate each).
    blas_threads : int or None, default 1
        BLAS threads while a period identifies (small matrices; None: the process's setting).
    """

    split_fits = True

    def __init__(self, regulator: SelfTuningRegulator, *, budget_units: int = 3, blas_threads: int | None = 1) -> None:
        if not isinstance(regulator, SelfTuningRegulator):
            raise ParameterError(f"regulator must be a SelfTuningRegulator, got {type(regulator).__name__}")
        for name, v in (("budget_units", budget_units), ("blas_threads", blas_threads)):
            if v is None and name == "blas_threads":
                continue
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParameterError(f"{name} must be a positive integer, got {v!r}")
        self.regulator = regulator
        self.budget_units = budget_units
        self.blas_threads = blas_threads

    def __getattr__(self, name: str):
        if name == "regulator":  # not set yet (unpickling)
            raise AttributeError(name)
        return getattr(self.regulator, name)

    @property
    def dt(self) -> float:
        return self.regulator.dt

    def reset(self) -> None:
        self.regulator.reset()

    def step(self, y: np.ndarray, r: float = 0.0) -> float:
        """The regulator's torque (N·m) for this sample, its work within the budget."""
        return self.regulator.step(y, r, schedule=self)

    # -- the schedule the regulator asks ---------------------------------------------------------------------
    def estimate_units(self, busy: bool) -> int | None:
        """Model evaluations of the payload estimate this period."""
        return max(1, self.budget_units - IDENTIFICATION_UNITS) if busy else self.budget_units

    def working(self) -> contextlib.AbstractContextManager:
        """BLAS held to ``blas_threads``."""
        return one_blas_thread(self.blas_threads)
