"""flexarm: adaptive end-point control of a flexible-link arm with an unknown pendulum payload.

After L. J. Alder and S. M. Rock, "Adaptive Control of a Flexible-Link Robotic Manipulator with Unknown
Payload Dynamics", ACC 1993. Subpackages, in the order data flows round the loop:

- ``flexarm.plant``: beam modes, the linear model, the nonlinear truth model, sensors and actuator;
- ``flexarm.control``: discrete LQG design, the LQG controller, the controller bank, closed-loop analysis;
- ``flexarm.ident``: ESPRIT eigenvalue identification (batch and streaming);
- ``flexarm.adapt``: the payload locus (Figure 4), the critical region, the self-tuning regulator;
- ``flexarm.sim``: the closed-loop engine over controller objects, scenarios and metrics;
- ``flexarm.controllers``: the registry (a name -> a controller for an apparatus) and ``flexarm.run``;
- ``flexarm.sweep``: Monte Carlo campaigns;
- ``flexarm.figures`` (imported on demand): one plotting function per figure of the paper.
"""

from . import adapt, control, controllers, errors, ident, plant, sim, sweep
from .controllers import run
from .errors import ConfigError, DataError, FlexarmError, ParameterError, SimulationError
from .params import Apparatus, Beam, Hub, Pad, Payload, Pendulum, Sensors, Timing

__version__ = "0.1.0"

__all__ = [
    "Apparatus",
    "Beam",
    "ConfigError",
    "DataError",
    "FlexarmError",
    "Hub",
    "Pad",
    "ParameterError",
    "Payload",
    "Pendulum",
    "Sensors",
    "SimulationError",
    "Timing",
    "__version__",
    "adapt",
    "control",
    "controllers",
    "errors",
    "ident",
    "plant",
    "run",
    "sim",
    "sweep",
]
