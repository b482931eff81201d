"""Discrete LQG design, the LQG controller, slew profiles, the controller bank, robustness checks and the
synthesis of robust designs for an apparatus (``synthesize``).

``flexarm.control.robustness`` is the function (``robustness(design, apparatus, payload, *, uncertainty=None)``);
its module's other names import as ``from flexarm.control.robustness import UncertaintySet, ...``.
"""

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
from .robustness import RobustnessReport, UncertaintySet, saturation_radius
from .robustness import robustness as robustness  # the function shadows its module's name (by design)
from .synthesis import SynthesisError, SynthesisResult, SynthesisSettings, synthesize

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
    "RobustnessReport",
    "SwitchingController",
    "SynthesisError",
    "SynthesisResult",
    "SynthesisSettings",
    "TorqueBlend",
    "UncertaintySet",
    "cached_pendulum_design",
    "check_controller",
    "closed_loop",
    "design_lqg",
    "design_model",
    "nominal_design",
    "pendulum_design",
    "robustness",
    "s_from_z",
    "saturation_radius",
    "synthesize",
]
