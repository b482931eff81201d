"""flexarm: adaptive end-point control of a flexible-link arm with an unknown pendulum payload.

After L. J. Alder and S. M. Rock, "Adaptive Control of a Flexible-Link Robotic Manipulator with Unknown
Payload Dynamics", ACC 1993. Subpackages, in the order data flows round the loop:

- ``flexarm.plant``: beam modes, the linear model, the nonlinear truth model, sensors and actuator;
- ``flexarm.control``: discrete LQG design, the LQG controller, the controller bank, closed-loop analysis;
- ``flexarm.ident``: ESPRIT eigenvalue identification (batch and streaming);
- ``flexarm.adapt``: the payload locus (Figure 4), the critical region, the self-tuning regulator;
- ``flexarm.sim``: the closed-loop engine over controller objects, scenarios and metrics;
- ``flexarm.controllers``: the registry (a name -> a controller for an apparatus) and ``flexarm.run``;
- ``flexarm.feasibility``: can an apparatus run the experiments (``check_usable``);
- ``flexarm.sweep``: Monte Carlo campaigns;
- ``flexarm.figures`` (imported on demand): one plotting function per figure of the paper.

Importing ``flexarm`` itself is instant: the names below are loaded on first use, each with the module that
holds it (NumPy, SciPy, python-control and numba take seconds to import), so that ``flexarm --help`` answers
at once. ``fa.Apparatus``, ``fa.sim``, ``from flexarm import run`` and every other public name behave as if
imported eagerly; the controller registry (``flexarm.controllers``) is loaded with any of them. Controller
names are the registry's: ``fa.run(..., controller="adaptive")`` (``flexarm.controllers.run``) resolves a name
and calls ``fa.sim.run``, which takes controller objects only.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from ._version import __version__

_SUBPACKAGES = ("adapt", "control", "controllers", "errors", "feasibility", "ident", "plant", "sim", "sweep")
_NAMES = {"run": "controllers", "ConfigError": "errors", "DataError": "errors", "FlexarmError": "errors",
          "ParameterError": "errors", "SimulationError": "errors", "Apparatus": "params", "Beam": "params",
          "Hub": "params", "Pad": "params", "Payload": "params", "Pendulum": "params", "Sensors": "params",
          "Timing": "params"}

if TYPE_CHECKING:  # pragma: no cover
    from . import adapt, control, controllers, errors, feasibility, ident, plant, sim, sweep
    from .controllers import run
    from .errors import ConfigError, DataError, FlexarmError, ParameterError, SimulationError
    from .params import Apparatus, Beam, Hub, Pad, Payload, Pendulum, Sensors, Timing


def _load(name: str):
    """Import the module that holds ``name`` and the controller registry, and bind ``name``.

    Only what is asked for is imported (with the registry), never every subpackage at once: a subpackage that
    is being imported (``flexarm.envs`` imports the registry, which imports ``flexarm.adapt``) reaches this
    function through ``from . import adapt``, and importing every other subpackage from there would climb back
    into the module whose import is under way."""
    if name in _SUBPACKAGES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        value = getattr(importlib.import_module(f".{_NAMES[name]}", __name__), name)
    importlib.import_module(".controllers", __name__)  # the registry (a module under way is returned as it is)
    globals()[name] = value
    return value


def __getattr__(name: str):
    if name in _SUBPACKAGES or name in _NAMES:
        return _load(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})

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
    "feasibility",
    "ident",
    "plant",
    "run",
    "sim",
    "sweep",
]
