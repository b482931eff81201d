"""Handing the loop from one LQG controller to another: the new estimator's state from the old one's."""

from __future__ import annotations

import numpy as np

from ..control.controller import LQGController

__all__ = ["map_estimate", "transfer_estimate"]


def transfer_estimate(old: LQGController, new: LQGController) -> np.ndarray:
    """Map the old estimate to the new design's coordinates through the physical coordinates.

    The arm's modal coordinates of the new model are fitted (least squares) to the old estimate's hub
    angle, payload position and yaw and their rates; the new model's pendulum coordinates start at zero;
    the vision delay states (same meaning in every design) are copied. Shape (new.design.model.n_states,).
    """
    return map_estimate(old.design.model, old.estimate, new.design.model)


def map_estimate(mo, x_old: np.ndarray, mn) -> np.ndarray:
    """``transfer_estimate`` for an estimate ``x_old`` of design model ``mo``, into design model ``mn``."""
    phys = mo.physical @ x_old
    x = np.zeros(mn.n_states)
    names = mn.state_names[: mn.n_modal]
    arm = [i for i, nm in enumerate(names) if "pendulum" not in nm]
    sol, *_ = np.linalg.lstsq(mn.physical[:, arm], phys, rcond=None)
    x[arm] = sol
    nd_old, nd_new = mo.n_states - mo.n_modal, mn.n_states - mn.n_modal
    if nd_old == nd_new and nd_new > 0:
        x[mn.n_modal:] = x_old[mo.n_modal:]
    return x
