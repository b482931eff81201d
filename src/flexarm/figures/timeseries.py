"""Figures 6 and 7 of the paper: the disturbance response and the drop-and-slew test against time.

Stacked panels sharing the time axis: payload tangential position with its reference, its tracking error,
hub angle, the TRUE pendulum angle (logged, never fed back) and the motor torque. Scenario events
(impulses, release, slew start) and controller decisions (detection, swap) are vertical lines with labels;
lost vision frames are shaded.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from ..controllers import run
from ..params import Apparatus, Payload
from ..sim.runner import RunResult
from ..sim.signals import RunEvent
from ._common import new_figure, save

__all__ = ["figure6", "figure7", "timeseries_figure"]

_EVENT_STYLE = {
    "impulse": ("C3", "--"),
    "release": ("C2", "--"),
    "lock": ("C2", ":"),
    "slew_start": ("C0", "--"),
    "detection": ("C1", ":"),
    "swap": ("C4", "-"),
    "revert": ("C5", "-."),
    "fallback": ("C5", "-"),
}


def _scaled(x: np.ndarray, unit: str, small: float) -> tuple[np.ndarray, str]:
    """x in milli-units if it stays below ``small`` (so a few mm are readable), else as is."""
    if np.nanmax(np.abs(x)) < small:
        return 1e3 * x, "m" + unit
    return x, unit


def _event_label(ev: RunEvent) -> str:
    kind, details = ev.kind, ev.details
    if kind == "impulse":
        return f"impulse {details.get('impulse_n_s', math.nan):g} N·s"
    if kind == "slew_start":
        return f"slew to {details.get('setpoint_rad', math.nan):g} rad"
    if kind == "swap":
        f = details.get("identified_frequency_hz")
        return f"swap → {f:.2f} Hz" if isinstance(f, int | float) else "swap"
    if kind in ("revert", "fallback"):
        return f"{kind} → nominal"
    return kind


def _fmt(value, fmt: str, unit: str = "", none: str = "—") -> str:
    return none if value is None else f"{value:{fmt}}{unit}"


def _title(result: RunResult, figure_name: str) -> str:
    m = result.metrics.to_dict()
    f = m.get("pendulum_frequency_hz")
    payload = (f"pendulum {f:.2f} Hz" + (" (locked)" if m.get("payload_locked") else "")) if f else "rigid payload"
    head = f"{figure_name}: {result.scenario.name} — controller {result.controller}, {payload}, seed {m.get('seed')}"
    parts = [f"swaps {len(m.get('swaps') or [])}"]
    if m.get("swaps"):
        parts.append(f"identified {_fmt(m.get('identified_frequency_hz'), '.3f', ' Hz')} "
                     f"({_fmt(m.get('frequency_error_pct'), '+.1f', ' %')})")
        parts.append(f"detection delay {_fmt(m.get('detection_delay_s'), '.2f', ' s')}")
    if m.get("pendulum_peak_rad") is not None:
        parts.append(f"pendulum peak {math.degrees(m['pendulum_peak_rad']):.1f}°")
        parts.append("over the top (past ±90°), never settled" if m.get("pendulum_over_the_top") else
                     f"10 % settling {_fmt(m.get('pendulum_settling_time_s'), '.1f', ' s', 'not within run')}")
        parts.append(f"decay {_fmt(m.get('pendulum_decay_rate_per_s'), '.2f', ' /s')}")
    parts.append(f"payload rms error {1e3 * m['payload_rms_error_m']:.1f} mm")
    if m.get("slew_final_error_m") is not None:
        parts.append(f"slew-end error {1e3 * m['slew_final_error_m']:+.1f} mm")
    parts.append(f"peak torque {m['peak_torque_n_m']:.2f} N·m")
    return head + "\n" + textwrap.fill(", ".join(parts), width=135)


def timeseries_figure(result: RunResult, out: str | Path, *, figure_name: str = "closed-loop run") -> Path:
    """Draw the stacked time histories of a run (``flexarm.sim.run``) and write a PNG; returns its path."""
    s = result.signals
    t = s.t
    tracking = bool(np.any(s["payload_reference_m"] != 0.0) or np.any(s["payload_setpoint_m"] != 0.0))
    ratios = [1.3, 1.0, 1.0, 1.3, 1.0] if tracking else [1.3, 1.0, 1.3, 1.0]
    fig = new_figure(10.0, 10.5 if tracking else 9.0)
    axes = list(fig.subplots(len(ratios), 1, sharex=True, gridspec_kw={"height_ratios": ratios}))
    if tracking:
        ax_pos, ax_err, ax_hub, ax_phi, ax_u = axes
    else:  # regulation about 0: the position is its own error
        ax_pos, ax_hub, ax_phi, ax_u = axes
        ax_err = None

    pos, unit = _scaled(np.asarray(s["payload_position_m"]), "m", 0.05)
    scale = 1e3 if unit == "mm" else 1.0
    ax_pos.plot(t, pos, color="C0", lw=1.0, label="payload position (true)")
    ax_pos.plot(t, scale * s["payload_reference_m"], color="k", lw=0.9, ls="--", label="shaped reference")
    if np.any(s["payload_setpoint_m"] != s["payload_reference_m"]):
        ax_pos.plot(t, scale * s["payload_setpoint_m"], color="0.6", lw=0.8, ls=":", label="set point")
    ax_pos.set_ylabel(f"payload tangential\nposition ({unit})")

    if ax_err is not None:
        ax_err.plot(t, 1e3 * s["payload_error_m"], color="C0", lw=0.8)
        ax_err.axhline(0.0, color="k", lw=0.5)
        ax_err.set_ylabel("payload error\nfrom reference (mm)")

    hub, hub_unit = _scaled(np.asarray(s["hub_angle_rad"]), "rad", 0.05)
    ax_hub.plot(t, hub, color="C5", lw=0.9)
    ax_hub.set_ylabel(f"hub angle ({hub_unit})")

    phi = np.degrees(s["pendulum_angle_rad"])
    ax_phi.plot(t, phi, color="C2", lw=0.8, label="true pendulum angle (logged only, NOT fed back)")
    locked = s["pendulum_locked"] > 0.5
    if locked.any() and not locked.all():
        ax_phi.fill_between(t, 0, 1, where=locked, transform=ax_phi.get_xaxis_transform(), color="0.85",
                            alpha=0.6, lw=0, label="pendulum locked")
    elif locked.all():
        ax_phi.text(0.01, 0.9, "pendulum locked all run", transform=ax_phi.transAxes, fontsize=8, va="top")
    ax_phi.set_ylabel("pendulum\nangle (deg)")
    ax_phi.legend(loc="upper right", fontsize=7)

    limit = result.apparatus.hub.torque_limit_n_m
    ax_u.plot(t, s["torque_applied_n_m"], color="C3", lw=0.7, label="applied (saturated)")
    if np.max(np.abs(s["torque_applied_n_m"])) > 0.8 * limit:
        for sign in (-1, 1):
            ax_u.axhline(sign * limit, color="k", lw=0.6, ls=":")
    ax_u.set_ylabel("hub torque (N·m)")
    ax_u.set_xlabel("time (s)")

    # Lost vision frames.
    lost = s["vision_valid"] < 0.5
    if lost.any():
        for ax in axes:
            ax.fill_between(t, 0, 1, where=lost, transform=ax.get_xaxis_transform(), color="C1", alpha=0.15, lw=0,
                            label=f"lost vision frames ({int(lost.sum())})" if ax is ax_pos else None)
    ax_pos.legend(loc="best", fontsize=7, ncols=2)

    # Events: lines on every panel, labels on the top one (staggered so coincident events stay legible).
    marks = [e for e in result.events if e.kind in _EVENT_STYLE]
    for i, ev in enumerate(marks):
        color, ls = _EVENT_STYLE[ev.kind]
        for ax in axes:
            ax.axvline(ev.time_s, color=color, ls=ls, lw=0.9, alpha=0.8)
        ax_pos.annotate(_event_label(ev), xy=(ev.time_s, 1.0), xycoords=("data", "axes fraction"),
                        xytext=(3, -10 - 10 * (i % 3)), textcoords="offset points", fontsize=7, color=color,
                        ha="left", va="top")

    for ax in axes:
        ax.grid(alpha=0.3)
    ax_u.set_xlim(float(t[0]), float(t[-1]))
    fig.suptitle(_title(result, figure_name), fontsize=9)
    return save(fig, out)


def _result(scenario: str, result: RunResult | None, apparatus: Apparatus | None, floating_frequency_hz: float,
            controller: str, seed: int) -> RunResult:
    if result is not None:
        return result
    return run(scenario, apparatus=apparatus, payload=Payload.pendulum(floating_frequency_hz), controller=controller,
               seed=seed)


def figure6(result: RunResult | None = None, *, apparatus: Apparatus | None = None,
            floating_frequency_hz: float = 1.8, controller: str = "adaptive", seed: int = 0,
            out: str | Path = "figure6_disturbance.png") -> Path:
    """Figure 6: the disturbance-response test (a ``flexarm.sim.run("disturbance", ...)`` result, or run one).

    Returns the path of the PNG written.
    """
    res = _result("disturbance", result, apparatus, floating_frequency_hz, controller, seed)
    return timeseries_figure(res, out, figure_name="Figure 6")


def figure7(result: RunResult | None = None, *, apparatus: Apparatus | None = None,
            floating_frequency_hz: float = 1.8, controller: str = "adaptive", seed: int = 0,
            out: str | Path = "figure7_drop_and_slew.png") -> Path:
    """Figure 7: the drop-and-slew test (a ``flexarm.sim.run("drop-and-slew", ...)`` result, or run one).

    Returns the path of the PNG written.
    """
    res = _result("drop-and-slew", result, apparatus, floating_frequency_hz, controller, seed)
    return timeseries_figure(res, out, figure_name="Figure 7")
