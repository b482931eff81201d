"""Discrete LQG design, the LQG controller, slew profiles and the controller bank."""

from .analysis import ClosedLoop, closed_loop, s_from_z
from .controller import LQGController
from .design import (
    DesignModel,
    EstimatorNoise,
    LQGDesign,
    RegulatorWeights,
    design_lqg,
    design_model,
    nominal_design,
    pendulum_design,
)
from .profiles import QuinticProfile

__all__ = [
    "ClosedLoop",
    "DesignModel",
    "EstimatorNoise",
    "LQGController",
    "LQGDesign",
    "QuinticProfile",
    "RegulatorWeights",
    "closed_loop",
    "design_lqg",
    "design_model",
    "nominal_design",
    "pendulum_design",
    "s_from_z",
]
