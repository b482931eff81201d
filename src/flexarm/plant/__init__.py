"""The apparatus: beam modes, linear model, nonlinear truth model, sensors and actuator."""

from .linear import OUTPUT_NAMES, SENSOR_OUTPUTS, LinearPlant, linearize, natural_frequencies
from .model import PlantModel, assemble, pivot_damper
from .modes import ModeSet, TipBody, clamped_mass_modes
from .sensors import CONTROLLER_OUTPUT_NAMES, SensorReading, SensorSuite, controller_outputs
from .truth import PlantState, TruthPlant, half_sine_amplitude

__all__ = [
    "CONTROLLER_OUTPUT_NAMES",
    "OUTPUT_NAMES",
    "SENSOR_OUTPUTS",
    "LinearPlant",
    "ModeSet",
    "PlantModel",
    "PlantState",
    "SensorReading",
    "SensorSuite",
    "TipBody",
    "TruthPlant",
    "assemble",
    "clamped_mass_modes",
    "controller_outputs",
    "half_sine_amplitude",
    "linearize",
    "natural_frequencies",
    "pivot_damper",
]
