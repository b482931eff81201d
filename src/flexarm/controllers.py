"""The controller registry: a name -> a fresh controller for an apparatus; the one design cache.

Names (``CONTROLLERS``):

- ``"nominal"``: the rigid-payload LQG (``flexarm.control.nominal_design``, physics.md §6.2);
- ``"oracle"``: the LQG designed for the true pendulum (``pendulum_design`` at the true floating frequency,
  physics.md §7), for comparison; the nominal design when the pendulum is not free (or the payload rigid);
- ``"adaptive"``: the self-tuning regulator ``flexarm.adapt.SelfTuningRegulator`` in its real-time wrapper
  (``flexarm.adapt.RealTime``);
- ``"rls-str"``, ``"multiple-model"``: the baselines (``flexarm.adapt.baselines``).

The designs that every controller of an apparatus shares (the nominal design, the payload locus, the
controller bank, whose designs are cached per frequency, the multiple-model filters) are built once per
apparatus and process (``design_parts``). ``flexarm.sim.run`` runs controller objects and knows no names;
this module's ``run`` (``flexarm.run``) resolves a name for the run (the true floating frequency for the
oracle, the scenario's slew duration) and then calls it.

    >>> import flexarm as fa
    >>> ctrl = fa.controllers.make_controller("adaptive", fa.Apparatus.reference())   # doctest: +SKIP
    >>> result = fa.run("disturbance", controller="adaptive", seed=0)                 # doctest: +SKIP
"""

from __future__ import annotations

import functools
import warnings
from typing import Any

from .adapt import RealTime, RegulatorSettings, SelfTuningRegulator, baselines, payload_locus
from .control.bank import ControllerBank
from .control.controller import LQGController
from .control.design import nominal_design
from .control.designfile import DESIGN_DIR_ENV, find_designs, fingerprint
from .errors import ParameterError
from .params import Apparatus
from .sim import runner as _runner

__all__ = ["CONTROLLERS", "UnverifiedDesignWarning", "design_parts", "make_controller", "run"]

CONTROLLERS = ("nominal", "oracle", "adaptive", "rls-str", "multiple-model")
"""The registry's names."""


class UnverifiedDesignWarning(UserWarning):
    """The apparatus has no synthesised design file: its designs are the 'robust' recipe, verified on R1 only."""


@functools.lru_cache(maxsize=8)
def design_parts(apparatus: Apparatus) -> dict[str, Any]:
    """``{"nominal": LQGDesign, "locus": PayloadLocus, "bank": ControllerBank}`` for ``apparatus``, built once
    per process (about 1 s, the locus).

    The designs are those of the apparatus's design file on the default uncertainty set
    (``flexarm.control.designfile.find_designs``: ``$FLEXARM_DESIGN_DIR``, then the files shipped with flexarm,
    R1's among them), written by ``flexarm design``. Without one, the 'robust' recipe's LQGs are used, and
    for an apparatus other than R1 an ``UnverifiedDesignWarning`` says once, in one line, that they have not
    been checked on its set (the experiments still run: the policy is a warning, not a refusal).
    """
    found = find_designs(apparatus)
    if found is None:
        if apparatus != Apparatus.reference():
            warnings.warn(f"no synthesised designs for this apparatus (fingerprint {fingerprint(apparatus)}): the "
                          f"'robust' recipe is verified on R1 only; run 'flexarm design --out DIR' and set "
                          f"{DESIGN_DIR_ENV}=DIR", UnverifiedDesignWarning, stacklevel=2)
        nominal = nominal_design(apparatus)
        bank = ControllerBank(apparatus)
    else:
        nominal = found.nominal
        bank = ControllerBank(apparatus, synthesised=found)
    return {"nominal": nominal, "locus": payload_locus(apparatus, design=nominal), "bank": bank}


@functools.lru_cache(maxsize=4)
def _mm_filters(apparatus: Apparatus):
    return baselines.multiple_model_filters(apparatus)


def make_controller(name: str, apparatus: Apparatus, *, floating_frequency_hz: float | None = None,
                    pendulum_free: bool = True, slew_duration_s: float = 3.0,
                    settings: RegulatorSettings | None = None):
    """A fresh controller by name (see the module docstring), designed for ``apparatus``.

    Parameters
    ----------
    name : {'nominal', 'oracle', 'adaptive', 'rls-str', 'multiple-model'}
    apparatus : Apparatus
        The apparatus the controller believes in (a campaign's design apparatus, never the perturbed truth).
    floating_frequency_hz : float or None
        The true pendulum's floating frequency, for the oracle (None: a rigid payload, nominal design).
    pendulum_free : bool
        Whether the pendulum is released in the run (the oracle is the nominal LQG otherwise).
    slew_duration_s : float
        Duration of the quintic slew started by a set-point change (s).
    settings : RegulatorSettings, optional
        For 'adaptive' only.
    """
    if not isinstance(apparatus, Apparatus):
        raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
    if name not in CONTROLLERS:
        raise ParameterError(f"controller must be one of {', '.join(map(repr, CONTROLLERS))} or a controller "
                             f"object, got {name!r}")
    if settings is not None and name != "adaptive":
        raise ParameterError(f"settings apply to the 'adaptive' controller only, not {name!r}")
    limit = apparatus.hub.torque_limit_n_m
    parts = design_parts(apparatus)
    if name == "nominal" or (name == "oracle" and (floating_frequency_hz is None or not pendulum_free)):
        return LQGController(parts["nominal"], torque_limit=limit, slew_duration_s=slew_duration_s, name="nominal")
    if name == "oracle":
        f = float(floating_frequency_hz)  # type: ignore[arg-type]
        return LQGController(parts["bank"].design(f), torque_limit=limit, slew_duration_s=slew_duration_s,
                             name=f"oracle {f:.2f} Hz")
    if name == "adaptive":
        return RealTime(SelfTuningRegulator(apparatus, settings=settings, locus=parts["locus"], bank=parts["bank"],
                                            nominal=parts["nominal"], slew_duration_s=slew_duration_s,
                                            name="adaptive"))
    if name == "rls-str":
        return baselines.RLSSelfTuningRegulator(apparatus, locus=parts["locus"], bank=parts["bank"],
                                                nominal=parts["nominal"], slew_duration_s=slew_duration_s)
    return baselines.MultipleModelController(apparatus, bank=parts["bank"], nominal=parts["nominal"],
                                             filters=_mm_filters(apparatus), slew_duration_s=slew_duration_s)


def run(scenario="disturbance", *, controller="nominal", apparatus=None, payload=None, duration_s=None,
        payload_locked=False, vision_dropouts=(), **kwargs):
    """``flexarm.sim.run`` with the controller given by name (``make_controller``) or as an object.

    The name is resolved for the run's apparatus, with the true floating frequency (the oracle) and the
    scenario's slew duration, and names the controller in the result; every other argument is
    ``flexarm.sim.run``'s.
    """
    common = {"apparatus": apparatus, "payload": payload, "duration_s": duration_s,
              "payload_locked": payload_locked, "vision_dropouts": vision_dropouts}
    if isinstance(controller, str):
        prep = _runner.prepare(scenario, **common)
        name = controller
        controller = make_controller(name, prep.apparatus,
                                     floating_frequency_hz=(prep.floating_frequency_hz if prep.scenario.releases
                                                            else None),
                                     pendulum_free=prep.pendulum_free,
                                     slew_duration_s=prep.scenario.slew_duration_s)
        kwargs.setdefault("name", name)
    return _runner.run(scenario, controller=controller, **common, **kwargs)
