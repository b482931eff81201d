"""One plotting function per figure of the paper. Never imported by the science code."""

from .locus import draw_region, figure4
from .pendulum import figure2, pendulum_free_decay

__all__ = ["draw_region", "figure2", "figure4", "pendulum_free_decay"]
