"""The controller bank (physics.md §7): one LQG per grid payload frequency, designed once and cached."""

from __future__ import annotations

import functools

import numpy as np

from ..errors import ParameterError
from ..params import Apparatus, Payload
from .design import PENDULUM_RECIPES, LQGDesign, pendulum_design
from .robustness import RobustnessReport, UncertaintySet, robustness

__all__ = ["DEFAULT_GRID_HZ", "ON_DEMAND_SET", "ControllerBank", "cached_pendulum_design"]

ON_DEMAND_SET = UncertaintySet(hub_friction_n_m_s=(0.0, 0.0), n_random=0)
"""The check of a design made on demand: the 32 corners of the default set without hub friction (friction
only damps the hub; the full set, with it and the random draws, is checked offline for the grid designs)."""

DEFAULT_GRID_HZ = tuple(round(1.2 + 0.1 * k, 10) for k in range(14))
"""1.2, 1.3, …, 2.5 Hz: the default bank grid of floating frequencies."""


@functools.lru_cache(maxsize=256)
def cached_pendulum_design(apparatus: Apparatus, floating_frequency_hz: float, recipe: str = "robust") -> LQGDesign:
    """``pendulum_design`` memoised on (apparatus, frequency, recipe): designs are computed once per process."""
    return pendulum_design(apparatus, floating_frequency_hz, recipe=recipe)


@functools.lru_cache(maxsize=256)
def _on_demand_check(apparatus: Apparatus, floating_frequency_hz: float, recipe: str = "robust") -> RobustnessReport:
    """``robustness`` of the cached design on ``ON_DEMAND_SET`` (memoised like the design itself)."""
    return robustness(cached_pendulum_design(apparatus, floating_frequency_hz, recipe), apparatus,
                      Payload.pendulum(floating_frequency_hz), uncertainty=ON_DEMAND_SET, margins=False)


class ControllerBank:
    """LQG designs for a grid of payload floating frequencies, plus on-demand designs off the grid.

    Parameters
    ----------
    apparatus : Apparatus
    frequencies_hz : sequence of float, default ``DEFAULT_GRID_HZ``
        Grid of floating frequencies (Hz), strictly increasing.
    precompute : bool, default False
        Design every grid controller now (otherwise on first use).
    recipe : {'robust', 'rate-weighted', 'physics-md'}, default 'robust'
        The ``pendulum_design`` recipe of every design of the bank.
    synthesised : SynthesisedDesigns, optional
        Designs synthesised for this apparatus (``flexarm.control.designfile``): the bank's designs are then
        its tuned knots and, between them, its interpolated designs (checked on ``ON_DEMAND_SET``; the
        'robust' LQG where the interpolation fails the check). Needs ``recipe='robust'``.

    Examples
    --------
    >>> bank = ControllerBank(Apparatus.reference())
    >>> f, design = bank.nearest(1.83)      # the 1.8 Hz grid design
    >>> exact = bank.design(1.83)           # designed on demand for 1.83 Hz, then cached
    """

    def __init__(self, apparatus: Apparatus, frequencies_hz=DEFAULT_GRID_HZ, *, precompute: bool = False,
                 recipe: str = "robust", synthesised=None) -> None:
        if recipe not in PENDULUM_RECIPES:
            raise ParameterError(f"recipe must be one of {PENDULUM_RECIPES}, got {recipe!r}")
        if synthesised is not None and (recipe != "robust" or synthesised.apparatus != apparatus):
            raise ParameterError("synthesised designs need recipe='robust' and must be those of this apparatus")
        self.recipe = recipe
        self.synthesised = synthesised
        self._checked: dict[float, tuple[LQGDesign, RobustnessReport]] = {}
        grid = np.asarray(frequencies_hz, dtype=float)
        if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(np.diff(grid) <= 0):
            raise ParameterError(f"frequencies_hz must be a non-empty, strictly increasing 1-D sequence, got {grid!r}")
        for f in grid:
            apparatus.pendulum_length_for(float(f))  # every grid frequency must be a valid pendulum
        self.apparatus = apparatus
        self.frequencies_hz = grid
        if precompute:
            for f in grid:
                self.design(float(f))

    def design(self, floating_frequency_hz: float) -> LQGDesign:
        """The LQG designed for exactly this floating frequency (cached; with ``synthesised``, the checked
        synthesised design)."""
        if self.synthesised is not None:
            f = round(float(floating_frequency_hz), 9)
            knot = self.synthesised.knot(f)  # verified on the whole set when synthesised
            return knot if knot is not None else self.checked_design(f)[0]
        return cached_pendulum_design(self.apparatus, round(float(floating_frequency_hz), 9), self.recipe)

    def checked_design(self, floating_frequency_hz: float) -> tuple[LQGDesign, RobustnessReport]:
        """The design for exactly this floating frequency and its robustness check on ``ON_DEMAND_SET``
        (both cached; about 20–40 ms the first time on this project's 2-core machine,
        ``benchmarks/design_speed.py``)."""
        f = round(float(floating_frequency_hz), 9)
        if self.synthesised is not None:
            if f not in self._checked:
                self._checked[f] = self.synthesised.checked(f, ON_DEMAND_SET)
            return self._checked[f]
        return self.design(f), _on_demand_check(self.apparatus, f, self.recipe)

    def nearest(self, floating_frequency_hz: float) -> tuple[float, LQGDesign]:
        """(grid frequency, design) of the grid point nearest to ``floating_frequency_hz``."""
        if not np.isfinite(floating_frequency_hz):
            raise ParameterError(f"floating_frequency_hz must be finite, got {floating_frequency_hz!r}")
        f = float(self.frequencies_hz[np.argmin(np.abs(self.frequencies_hz - floating_frequency_hz))])
        return f, self.design(f)
