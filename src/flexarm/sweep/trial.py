"""The trial factory and its scoring: one ``Trial`` in, one flat row out (Drake's Monte Carlo pattern).

``run_trial(trial)`` builds the truth apparatus (design apparatus + the case's model errors and sensor
settings), the payload, the scenario and the controller (always designed for the *design* apparatus:
the model errors are the truth's, unknown to every controller), runs ``flexarm.sim.run`` with the case's
sensor seed and returns the row: the trial's identity and parameters (``param_*``) and every metric of
``RunResult.metrics``. A trial that raises returns a row with ``status = 'error'`` and the error.

The expensive parts shared by the adaptive controllers (nominal design, payload locus, controller bank,
the multiple-model filter bank) are built once per design apparatus and per process (``design_parts``).
"""

from __future__ import annotations

import functools
import time
import traceback
from typing import Any

from ..control.bank import ControllerBank
from ..control.controller import LQGController
from ..control.design import LQGDesign, nominal_design, pendulum_design
from ..params import Apparatus
from .campaign import Trial, build_payload, build_scenario, truth_apparatus

__all__ = ["design_parts", "make_trial_controller", "run_trial"]


@functools.lru_cache(maxsize=4)
def design_parts(design: Apparatus) -> dict[str, Any]:
    """Nominal design, payload locus and controller bank for ``design``, cached per process (~1 s once)."""
    from ..adapt import payload_locus

    nominal = nominal_design(design)
    return {"nominal": nominal, "locus": payload_locus(design, design=nominal), "bank": ControllerBank(design)}


@functools.lru_cache(maxsize=64)
def _oracle_design(design: Apparatus, floating_frequency_hz: float) -> LQGDesign:
    return pendulum_design(design, floating_frequency_hz)


def make_trial_controller(kind: str, design: Apparatus, *, floating_frequency_hz: float | None,
                          pendulum_free: bool, slew_duration_s: float = 3.0):
    """A fresh controller of a campaign, designed for ``design`` (never for the perturbed truth).

    Parameters
    ----------
    kind : {'adaptive', 'nominal', 'oracle', 'rls-str', 'multiple-model'}
    design : Apparatus
        The apparatus the controllers believe in.
    floating_frequency_hz : float or None
        The true pendulum's floating frequency (the oracle's design; None for a rigid payload).
    pendulum_free : bool
        Whether the pendulum is released in this trial (the oracle is the nominal LQG otherwise).
    slew_duration_s : float
    """
    limit = design.hub.torque_limit_n_m
    parts = design_parts(design)
    if kind == "nominal" or (kind == "oracle" and (floating_frequency_hz is None or not pendulum_free)):
        return LQGController(parts["nominal"], torque_limit=limit, slew_duration_s=slew_duration_s, name=kind)
    if kind == "oracle":
        return LQGController(_oracle_design(design, float(floating_frequency_hz)), torque_limit=limit,
                             slew_duration_s=slew_duration_s, name="oracle")
    if kind == "adaptive":
        from ..adapt import SelfTuningRegulator

        return SelfTuningRegulator(design, locus=parts["locus"], bank=parts["bank"], nominal=parts["nominal"],
                                   slew_duration_s=slew_duration_s, name="adaptive")
    from . import baselines

    if kind == "rls-str":
        return baselines.RLSSelfTuningRegulator(design, locus=parts["locus"], bank=parts["bank"],
                                                nominal=parts["nominal"], slew_duration_s=slew_duration_s)
    if kind == "multiple-model":
        return baselines.MultipleModelController(design, bank=parts["bank"], nominal=parts["nominal"],
                                                 filters=_mm_filters(design), slew_duration_s=slew_duration_s)
    raise ValueError(f"unknown controller {kind!r}")


@functools.lru_cache(maxsize=4)
def _mm_filters(design: Apparatus):
    from .baselines import multiple_model_filters

    return multiple_model_filters(design)


def run_trial(trial: Trial) -> dict[str, Any]:
    """Run one trial and score it: a flat, JSON-safe row (see the module docstring). Never raises for a
    failure inside the trial: the row then has ``status = 'error'`` and ``error``."""
    from ..sim import run

    start = time.perf_counter()
    row: dict[str, Any] = {"trial_id": trial.trial_id, "case": trial.case, "controller": trial.controller,
                           "scenario": trial.scenario, "campaign_seed": trial.campaign_seed,
                           "spawn_key": [trial.case, 1]}
    row.update({f"param_{k}": v for k, v in sorted(trial.params.items())})
    try:
        design = Apparatus.from_dict(trial.design)
        params = trial.params
        truth = truth_apparatus(design, params)
        payload = build_payload(params)
        scenario = build_scenario(trial.scenario, params)
        locked = params["payload"] == "locked"
        free = payload.kind == "pendulum" and not locked
        ctrl = make_trial_controller(trial.controller, design, floating_frequency_hz=payload.floating_frequency(truth),
                                     pendulum_free=free, slew_duration_s=scenario.slew_duration_s)
        result = run(scenario, apparatus=truth, payload=payload, controller=ctrl, seed=trial.sensor_seed,
                     payload_locked=locked)
        metrics = dict(result.metrics)
        metrics.pop("controller", None)
        metrics.pop("scenario", None)
        metrics.pop("seed", None)
        row.update(metrics)
        row["status"] = "ok"
        row["error"] = None
    except Exception as exc:  # a failed trial is a result, recorded, and the campaign goes on
        row["status"] = "error"
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" at {tb[-1].filename.rsplit('/', 1)[-1]}:{tb[-1].lineno}" if tb else ""
        row["error"] = f"{type(exc).__name__}: {exc}{where}".replace("\n", " | ")
    row["trial_wall_s"] = time.perf_counter() - start
    return row
