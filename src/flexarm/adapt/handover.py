"""The hand-over, the last room of Figure 3: the loop from one LQG controller to another.

``hand_over`` is the one swap of every switching controller (the self-tuning regulator, both baselines):
the new controller continues the old one's slew, its estimator starts from the old one's estimate mapped
through the physical coordinates (``transfer_estimate``), and the torque is blended. A candidate controller
(``CandidateController``) can run in the background before the swap, so that its estimator already knows the
swing when it takes over.
"""

from __future__ import annotations

import numpy as np

from ..control.controller import LQGController, TorqueBlend
from ..control.design import LQGDesign

__all__ = ["CandidateController", "hand_over", "lqg_controller", "map_estimate", "transfer_estimate"]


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


def lqg_controller(design: LQGDesign, name: str, *, torque_limit: float, slew_duration_s: float) -> LQGController:
    """A fresh ``LQGController`` of ``design`` for a switching controller's loop."""
    return LQGController(design, torque_limit=torque_limit, slew_duration_s=slew_duration_s, name=name)


def hand_over(old: LQGController, new: LQGController, blend: TorqueBlend, *, blend_samples: int,
              estimate: np.ndarray | None = None, warm: bool = False) -> LQGController:
    """The one swap: hand the loop from ``old`` to ``new``, bumpless; returns ``new``, the controller to run.

    Unless ``warm`` (``new``'s estimator has run on the loop's measurements and applied torques, see
    ``CandidateController``), ``new`` continues ``old``'s slew (``set_tracking_state``) and starts from
    ``estimate`` (default ``transfer_estimate(old, new)``: through the physical coordinates). The torque is
    blended from ``old``'s to ``new``'s over ``blend_samples`` samples (``TorqueBlend``).

    Parameters
    ----------
    old, new : LQGController
    blend : TorqueBlend
        The switching controller's blend (started here).
    blend_samples : int
    estimate : ndarray, shape (new.design.model.n_states,), optional
        The state estimate ``new`` starts from.
    warm : bool
        ``new`` already runs with the loop: keep its estimate and reference.
    """
    if not warm:
        new.set_tracking_state(old.tracking_state())
        new.set_estimate(transfer_estimate(old, new) if estimate is None else estimate)
    blend.start(old, blend_samples)
    return new


class CandidateController:
    """The candidate bank controller, run in the background while a detector holds a candidate.

    It starts from the nominal estimate of the moment, mapped through the physical coordinates, and its
    estimator then runs on the loop's measurements and applied torques, so that at the swap it already knows
    the pendulum's swing.

    Parameters
    ----------
    torque_limit : float
        Motor limit (N·m).
    slew_duration_s : float
    """

    def __init__(self, *, torque_limit: float, slew_duration_s: float) -> None:
        self.torque_limit = torque_limit
        self.slew_duration_s = slew_duration_s
        self.drop()

    def drop(self) -> None:
        """Stop the background controller."""
        self.controller: LQGController | None = None
        self.frequency_hz: float | None = None

    def step(self, y: np.ndarray, r: float, u: float) -> None:
        """Run the background controller's estimator on this sample, with the torque ``u`` really applied."""
        if self.controller is not None:
            self.controller.step(y, r)
            self.controller.correct_last_input(u)

    def watch(self, design: LQGDesign, frequency_hz: float, name: str, active: LQGController) -> None:
        """Run ``design``'s controller (for ``frequency_hz``) in the background from now on, unless it runs."""
        if self.controller is not None and self.frequency_hz == frequency_hz:
            return
        self.controller, self.frequency_hz = self._started(design, name, active), frequency_hz

    def _started(self, design: LQGDesign, name: str, active: LQGController) -> LQGController:
        new = lqg_controller(design, name, torque_limit=self.torque_limit, slew_duration_s=self.slew_duration_s)
        new.set_tracking_state(active.tracking_state())
        new.set_estimate(transfer_estimate(active, new))
        return new

    def take(self, frequency_hz: float, design: LQGDesign, name: str, active: LQGController) -> LQGController:
        """The controller to swap in for ``frequency_hz``: the background one if it is for that frequency (it
        is then dropped here), else one started now from the active controller."""
        warm = self.controller if self.controller is not None and self.frequency_hz == frequency_hz else None
        self.drop()
        return warm if warm is not None else self._started(design, name, active)
