"""Figure 2 of the paper: the pendulum's open-loop response."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..params import Apparatus, Payload
from ..plant.truth import TruthPlant
from ..sim.metrics import envelope_decay_rate, envelope_peaks
from ._common import new_figure, save

__all__ = ["figure2", "pendulum_free_decay"]


def pendulum_free_decay(apparatus: Apparatus, payload: Payload, *, amplitude_rad: float = math.radians(10.0),
                        duration_s: float = 60.0) -> tuple[np.ndarray, np.ndarray]:
    """Open-loop free decay: the pendulum released from ``amplitude_rad`` with the motor off.

    Returns time (s) and pendulum angle (rad), each shape (n,), sampled at the control rate.
    """
    plant = TruthPlant(apparatus, payload.locked(amplitude_rad))
    plant.release()
    n = round(duration_s / plant.dt)
    t = np.empty(n + 1)
    phi = np.empty(n + 1)
    t[0], phi[0] = 0.0, amplitude_rad
    for k in range(1, n + 1):
        plant.advance(0.0)
        t[k], phi[k] = plant.t, plant.outputs()["phi"]
    return t, phi


def figure2(apparatus: Apparatus | None = None, *, floating_frequency_hz: float = 1.8,
            out: str | Path = "figure2_pendulum_open_loop.png", duration_s: float = 60.0) -> Path:
    """Draw Figure 2: the pendulum's open-loop response, with its fitted envelope time constant.

    The arm is uncontrolled (zero motor torque, hub free) and the pendulum is released from 10 degrees, as
    the paper measured it: the arm recoils under the swinging pendulum. ``pendulum.time_constant_s`` is
    defined as this decay's time constant (``flexarm.plant.pivot_damper``), so the envelope e^(−t/tau) drawn
    with it and the one fitted to the peaks agree at every length. Returns the path of the PNG written.
    """
    arm = Apparatus.reference() if apparatus is None else apparatus
    payload = Payload.pendulum(floating_frequency_hz)
    t, phi = pendulum_free_decay(arm, payload, duration_s=duration_s)
    sigma = envelope_decay_rate(t, phi)
    tau_fit = 1.0 / sigma if sigma > 0 else math.inf
    tau = arm.pendulum.time_constant_s
    tp, ap = envelope_peaks(t, phi)
    fig = new_figure(9.0, 4.5)
    ax = fig.add_subplot()
    ax.plot(t, np.degrees(phi), lw=0.6, color="C0", label="pendulum angle")
    a0 = np.degrees(phi[0])
    ax.plot(t, a0 * np.exp(-t / tau), "k--", lw=1.0, label=f"e^(-t/{tau:g} s) (pendulum.time_constant_s)")
    ax.plot(t, -a0 * np.exp(-t / tau), "k--", lw=1.0)
    ax.plot(tp, np.degrees(ap) * np.sign(np.interp(tp, t, phi)), ".", ms=2, color="C3",
            label=f"peaks: fitted tau = {tau_fit:.1f} s")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("pendulum angle (deg)")
    ax.set_title(f"Figure 2: pendulum open-loop response (floating frequency {floating_frequency_hz:g} Hz, "
                 f"length {payload.length(arm) * 100:.2f} cm)\non the arm, motor off, hub free")
    ax.legend(loc="upper right")
    ax.grid(alpha=0.3)
    return save(fig, out)
