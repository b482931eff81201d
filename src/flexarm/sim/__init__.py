"""The closed-loop engine, the scenarios and their metrics."""

from . import metrics

__all__ = ["metrics"]
