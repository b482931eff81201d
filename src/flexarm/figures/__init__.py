"""One plotting function per figure of the paper. Never imported by the science code."""

from .adaptive import figure5
from .identification import identification_figure, stabilisation_figure
from .locus import draw_region, figure4
from .pendulum import figure2, pendulum_free_decay
from .robustness import margins_figure
from .timeseries import figure6, figure7, timeseries_figure

__all__ = [
    "draw_region",
    "figure2",
    "figure4",
    "figure5",
    "figure6",
    "figure7",
    "identification_figure",
    "margins_figure",
    "pendulum_free_decay",
    "stabilisation_figure",
    "timeseries_figure",
]
