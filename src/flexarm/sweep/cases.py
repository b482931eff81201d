"""One case of a campaign made concrete: the true apparatus (the design's with the case's errors), the
scenario and the payload, and the check that the case can run."""

from __future__ import annotations

import math
from typing import Any

from ..params import Apparatus, Payload


# -- one case's objects ----------------------------------------------------------------------------------------
def truth_apparatus(design: Apparatus, params: dict[str, Any]) -> Apparatus:
    """The simulated apparatus of a case: the design apparatus with the model errors and sensor settings applied."""
    sensors = {k: params[k] for k in ("vision_position_noise_m", "vision_yaw_noise_rad", "encoder_counts_per_rev",
                                      "vision_dropout_probability", "vision_latency_frames") if k in params}
    changes: dict[str, Any] = {}
    if sensors:
        changes["sensors"] = sensors
    if params.get("pad_mass_error"):
        changes["pad"] = {"mass_kg": design.pad.mass_kg * (1 + params["pad_mass_error"])}
    if params.get("beam_stiffness_error"):
        changes["beam"] = {"youngs_modulus_pa": design.beam.youngs_modulus_pa * (1 + params["beam_stiffness_error"])}
    hub: dict[str, float] = {}
    if params.get("hub_inertia_error"):
        hub["inertia_kg_m2"] = design.hub.inertia_kg_m2 * (1 + params["hub_inertia_error"])
    if "hub_friction_factor" in params:
        hub["friction_n_m_s"] = design.hub.friction_n_m_s * params["hub_friction_factor"]
    if "hub_friction_n_m_s" in params:
        hub["friction_n_m_s"] = params["hub_friction_n_m_s"]
    if hub:
        changes["hub"] = hub
    if params.get("bob_mass_error"):
        changes["pendulum"] = {"bob_mass_kg": design.pendulum.bob_mass_kg * (1 + params["bob_mass_error"])}
    return design.replace(**changes) if changes else design


def build_scenario(name: str, params: dict[str, Any]):
    """The ``flexarm.sim`` scenario of a case."""
    from ..sim.scenarios import disturbance, drop_and_slew

    if name == "disturbance":
        keys = ("impulse_n_s", "second_impulse_n_s", "first_impulse_s", "release_s", "second_impulse_s",
                "impulse_duration_s", "duration_s")
        return disturbance(**{k: params[k] for k in keys if k in params})
    kw = {k: params[k] for k in ("release_s", "slew_rad", "slew_duration_s", "duration_s") if k in params}
    if "hold_angle_deg" in params:
        kw["hold_angle_rad"] = math.radians(params["hold_angle_deg"])
    return drop_and_slew(**kw)


def build_payload(params: dict[str, Any]) -> Payload:
    return Payload.rigid() if params["payload"] == "rigid" else Payload.pendulum(params["pendulum_hz"])


def check_case(design: Apparatus, name: str, params: dict[str, Any]) -> None:
    """Build everything a case needs without running it; raises ``FlexarmError`` if the case is impossible."""
    truth = truth_apparatus(design, params)
    sc = build_scenario(name, params)
    if params["payload"] != "rigid":
        f = params["pendulum_hz"]
        truth.pendulum_length_for(f)  # the pendulum exists on the simulated arm
        design.pendulum_length_for(f)  # and the oracle can be designed for it
    sc.check_duration()  # every event before the end, and no longer than flexarm.sim.run accepts
