"""The trial factory and its scoring: one ``Trial`` in, one flat row out (Drake's Monte Carlo pattern).

``run_trial(trial)`` builds the truth apparatus (design apparatus + the case's model errors and sensor
settings), the payload, the scenario and the controller (always designed for the *design* apparatus:
the model errors are the truth's, unknown to every controller), runs ``flexarm.sim.run`` with the case's
sensor seed and returns the row: the trial's identity and parameters (``param_*``) and every metric of
``RunResult.metrics``. A trial that raises returns a row with ``status = 'error'`` and the error.

The controllers come from the registry (``flexarm.controllers``), whose design cache builds the parts they
share (nominal design, payload locus, controller bank, the multiple-model filter bank) once per design
apparatus and per process (``design_parts``).
"""

from __future__ import annotations

import time
import traceback
from typing import Any

from .._threads import single_blas_thread
from ..controllers import design_parts, make_controller
from ..params import Apparatus
from .campaign import Trial
from .cases import build_payload, build_scenario, truth_apparatus

__all__ = ["design_parts", "make_trial_controller", "run_trial"]


def make_trial_controller(kind: str, design: Apparatus, *, floating_frequency_hz: float | None,
                          pendulum_free: bool, slew_duration_s: float = 3.0):
    """A fresh controller of a campaign, designed for ``design`` (never for the perturbed truth): the registry's
    ``flexarm.controllers.make_controller``.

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
    return make_controller(kind, design, floating_frequency_hz=floating_frequency_hz, pendulum_free=pendulum_free,
                           slew_duration_s=slew_duration_s)


@single_blas_thread
def run_trial(trial: Trial) -> dict[str, Any]:
    """Run one trial and score it: a flat, JSON-safe row (see the module docstring). Never raises for a
    failure inside the trial: the row then has ``status = 'error'`` and ``error``.

    The trial runs on one BLAS thread (``flexarm._threads``), in this process as in any worker: the same trial
    gives the same row bit for bit on one machine, wherever it runs."""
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
        metrics = result.metrics.to_dict()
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
