"""Can an apparatus run the paper's experiments? The checks that need a design and the scenarios.

``flexarm.params`` decides what parameters alone decide (types, physical ranges, the pendulum's geometry
against the paper's frequencies, ``Apparatus.check_pendulum_range``). Whether the motor and the control
rate can run the disturbance test and the drop and slew needs the nominal LQG, closed loops and the
scenarios' timings, so it sits here, above ``flexarm.control`` and ``flexarm.sim``; the CLI and campaigns
call it after reading a file (``load_apparatus``), and anyone may on request (``check_usable``). Reading
a file with ``Apparatus.from_toml`` designs nothing.

    >>> import flexarm as fa
    >>> from flexarm.feasibility import check_usable
    >>> check_usable(fa.Apparatus.reference())   # doctest: +SKIP
"""

from __future__ import annotations

import math
from pathlib import Path

from .control.analysis import closed_loop
from .control.bank import DEFAULT_GRID_HZ
from .control.design import nominal_design
from .errors import ConfigError, ParameterError
from .params import PAPER_FREQUENCY_RANGE_HZ, Apparatus, Payload
from .sim.scenarios import DISTURBANCE_IMPULSE_N_S, drop_and_slew

__all__ = ["SLEW_PEAK_ACCELERATION", "check_usable", "load_apparatus"]

SLEW_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)
"""Peak acceleration of a minimum-jerk (quintic) slew of size 1 over a duration of 1, 5.7735 (at
t/T = 1/2 ∓ sqrt(3)/6)."""


def check_usable(apparatus: Apparatus) -> None:
    """Raise ``ParameterError`` if ``apparatus`` cannot run the paper's experiments, naming the key(s).

    Checked (the thresholds, and why):

    - **pendulum range** (``Apparatus.check_pendulum_range``): every floating frequency of the paper's range
      ``PAPER_FREQUENCY_RANGE_HZ`` (1.2–2.5 Hz) needs a length within [``pendulum.min_length_m``,
      ``pendulum.pivot_height_m``); the message says which frequencies cannot be set.
    - **torque limit**, two lower bounds; below either, the motor cannot do what the experiments ask
      even with nothing else to do: (a) the feedforward peak of the drop-and-slew's slew,
      J·5.7735·slew/T² (J the rigid-body inertia about the hub of the nominal design model; R1: 0.75 N·m
      for 0.4 rad in 3 s), without which the arm cannot follow the slew's reference at all; (b) the
      torque that takes the angular momentum of the disturbance test's tip impulse (0.5 N·s at the pad,
      times its radius from the hub axis) out within one period of the slowest pendulum of the range
      (1/1.2 Hz; R1: 0.6 N·m): a loop at its limit for longer is not controlling the swing, which
      grows or decays on its own meanwhile.
    - **control rate**: the nominal (rigid-payload) LQG designed at ``timing.control_rate_hz`` must
      stabilise the linearised loop with a rigid payload and with a free pendulum at every 0.1 Hz of
      the range. With R1's default (robust) nominal recipe it does from 15 Hz up (at 14 Hz a pole at
      +0.03/s with a 2.5 Hz pendulum, at 10 Hz +0.20/s with a 1.2 Hz one).

    Costs 0.1-0.4 s (one LQG design, 15 linearisations and closed-loop eigenvalue problems).
    """
    if not isinstance(apparatus, Apparatus):
        raise ParameterError(f"apparatus must be an Apparatus, got {type(apparatus).__name__}")
    apparatus.check_pendulum_range()
    f_lo = PAPER_FREQUENCY_RANGE_HZ[0]
    limit = apparatus.hub.torque_limit_n_m
    try:
        design = nominal_design(apparatus)
    except (ParameterError, ValueError, ArithmeticError) as exc:
        raise ParameterError(f"no nominal LQG can be designed for this apparatus at timing.control_rate_hz = "
                             f"{apparatus.timing.control_rate_hz:g} Hz ({exc})") from None
    slew = drop_and_slew()
    setpoint = next(e.setpoint_rad for e in slew.events if hasattr(e, "setpoint_rad"))
    slew_peak = design.model.rigid_inertia * SLEW_PEAK_ACCELERATION * abs(setpoint) / slew.slew_duration_s**2
    radius = apparatus.hub.radius_m + apparatus.beam.length_m + apparatus.pad.cg_offset_m
    impulse_torque = DISTURBANCE_IMPULSE_N_S * radius * f_lo
    needs = [(slew_peak, f"the drop-and-slew's feedforward peak ({abs(setpoint):g} rad in "
                         f"{slew.slew_duration_s:g} s with J = {design.model.rigid_inertia:.3g} kg·m²)"),
             (impulse_torque, f"the torque that stops the disturbance test's {DISTURBANCE_IMPULSE_N_S:g} N·s "
                              f"tip impulse within one period of a {f_lo:g} Hz pendulum")]
    short = [f"{what}: {need:.3g} N·m" for need, what in needs if limit < need]
    if short:
        raise ParameterError(f"hub.torque_limit_n_m = {limit:g} N·m is too small for the experiments; it is "
                             f"below {' and '.join(short)}")

    rate = apparatus.timing.control_rate_hz
    payloads = [Payload.rigid(), *(Payload.pendulum(float(f)) for f in DEFAULT_GRID_HZ)]
    for payload in payloads:
        cl = closed_loop(design, apparatus, payload)
        if not cl.stable:
            what = ("a rigid payload" if payload.kind == "rigid"
                    else f"a {payload.floating_frequency_hz:g} Hz pendulum")
            raise ParameterError(
                f"timing.control_rate_hz = {rate:g} Hz: the nominal LQG designed at that rate does not stabilise "
                f"the loop with {what} (closed-loop pole at {max(cl.s.real):+.3g}/s); too slow a rate for "
                f"this arm (R1 needs >= 15 Hz; the self-tuning regulator's default settings >= 47 Hz)")


def load_apparatus(path: str | Path) -> Apparatus:
    """``Apparatus.from_toml(path)`` and ``check_usable``: an apparatus file the experiments can run.

    Raises ``ConfigError`` naming the file and the key(s), for a bad file or an apparatus that cannot run
    the experiments.
    """
    arm = Apparatus.from_toml(path)
    try:
        check_usable(arm)
    except ParameterError as exc:
        raise ConfigError(f"{Path(path)}: {exc}") from None
    return arm
