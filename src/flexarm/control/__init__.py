"""Discrete LQG design, the LQG controller, slew profiles and the controller bank."""

from .analysis import ClosedLoop, closed_loop, s_from_z
from .bank import DEFAULT_GRID_HZ, ControllerBank, cached_pendulum_design
from .conformance import ConformanceError, check_controller
from .controller import LQGController, SwitchingController, TorqueBlend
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
    "DEFAULT_GRID_HZ",
    "ClosedLoop",
    "ConformanceError",
    "ControllerBank",
    "DesignModel",
    "EstimatorNoise",
    "LQGController",
    "LQGDesign",
    "QuinticProfile",
    "RegulatorWeights",
    "SwitchingController",
    "TorqueBlend",
    "cached_pendulum_design",
    "check_controller",
    "closed_loop",
    "design_lqg",
    "design_model",
    "nominal_design",
    "pendulum_design",
    "s_from_z",
]
