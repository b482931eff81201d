"""Exception types of flexarm.

Every error raised on bad input subclasses a built-in (``ValueError`` or ``RuntimeError``), so callers can
catch either the specific flexarm type or the built-in one.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "DataError",
    "FlexarmError",
    "ParameterError",
    "SimulationError",
]


class FlexarmError(Exception):
    """Base class of every flexarm exception."""


class ParameterError(FlexarmError, ValueError):
    """An unphysical or inconsistent parameter (negative mass, zero length, out-of-range frequency)."""


class ConfigError(ParameterError):
    """A malformed configuration file: unknown table or key, wrong type, unphysical value."""


class DataError(FlexarmError, ValueError):
    """Measured data that cannot be used: NaN/inf samples, mismatched lengths, windows too short."""


class SimulationError(FlexarmError, RuntimeError):
    """The simulation cannot continue (diverging state, integrator failure)."""
