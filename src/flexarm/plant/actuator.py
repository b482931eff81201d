"""The actuator: the hub motor's torque limit (physics.md §1.2, ``hub.torque_limit_n_m``).

The truth model (``TruthPlant.advance``) applies a command clipped to ±limit, as ``LQGController`` clips its
own; ``at_torque_limit`` says where a torque sits at that limit, for the regulator's saturation watch, the
disturbance gate and the run metrics.
"""

from __future__ import annotations

import numpy as np

__all__ = ["at_torque_limit"]


def at_torque_limit(u, limit: float):
    """True where the torque ``u`` (a number or an array) is at the motor's ``limit``, as the motor clips it
    (to a relative 1e-9, so that a clipped value compares equal)."""
    return np.abs(u) >= limit * (1.0 - 1e-9)
