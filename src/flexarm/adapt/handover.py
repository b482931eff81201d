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
    """``transfer_estimate`` for an estimate ``x_old`` of design model ``mo``, into design model ``mn``.

    When both models have the same modal states (the same payload and truncation, whatever their vision
    delay), the modal coordinates are copied, the pendulum's included; otherwise the arm's are fitted through
    the physical coordinates and the pendulum's start at zero. The vision delay stages (2 channels each, the
    same meaning in every design) are copied as far as both have them; a longer chain repeats the oldest.
    """
    x = np.zeros(mn.n_states)
    n_old, n_new = mo.n_modal, mn.n_modal
    same_basis = (mo.state_names[:n_old] == mn.state_names[:n_new]
                  and np.allclose(mo.physical[:, :n_old], mn.physical[:, :n_new], rtol=1e-9, atol=1e-12))
    if same_basis:
        x[:n_new] = x_old[:n_old]
    else:
        phys = mo.physical @ x_old
        names = mn.state_names[:n_new]
        arm = [i for i, nm in enumerate(names) if "pendulum" not in nm]
        sol, *_ = np.linalg.lstsq(mn.physical[:, arm], phys, rcond=None)
        x[arm] = sol
    stages_old = (mo.n_states - n_old) // 2
    if stages_old:
        for k in range((mn.n_states - n_new) // 2):
            j = min(k, stages_old - 1)
            x[n_new + 2 * k: n_new + 2 * k + 2] = x_old[n_old + 2 * j: n_old + 2 * j + 2]
    return x
