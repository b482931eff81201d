"""The robustness figure: closed-loop pole clouds over the uncertainty set, in Figure 4's style."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._common import new_figure, save
from .locus import draw_region

__all__ = ["margins_figure"]


def margins_figure(reports, *, region=None, sigma_min: float = 1.0, out: str | Path = "margins.png",
                   worst_poles=None) -> Path:
    """One panel per design: every closed-loop pole of every plant of the set (grey; the payload branch in
    colour), the critical region dotted, the required decay rate as a dashed line. Returns the PNG path.

    The axes reach every pole that decays slower than ``sigma_min`` (so that no failing pole is clipped):
    Re s from −25/s to past the largest, Im s / 2π from 0 to 30 Hz or past the highest of them.

    Parameters
    ----------
    reports : sequence of ``flexarm.control.robustness.RobustnessReport``
    region : CriticalRegion, optional
        Drawn on the first panel (the nominal design's).
    sigma_min : float
        The required decay rate (1/s), drawn as a dashed line.
    worst_poles : sequence of (complex or None), optional
        One per report: a pole s (rad/s) to mark with a star, such as the least stable pole of a failing
        design's worst plant (``flexarm margins``); None marks nothing on that panel.
    """
    n = len(reports)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig = new_figure(4.6 * cols, 4.0 * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    marks = [None] * n if worst_poles is None else list(worst_poles)
    if len(marks) != n:
        raise ValueError(f"worst_poles must hold one entry per report ({n}), got {len(marks)}")
    for ax, rep, mark in zip(axes, reports, marks, strict=False):
        poles = np.concatenate([c.poles for c in rep.checks]) if rep.checks else np.zeros(0, complex)
        ax.plot(poles.real, poles.imag / (2 * np.pi), ".", ms=1.5, color="0.55", label="closed-loop poles")
        br = np.array([c.branch for c in rep.checks if c.branch is not None])
        if br.size:
            ax.plot(br.real, br.imag / (2 * np.pi), ".", ms=3, color="C3", label="payload branch")
        ax.axvline(-sigma_min, color="C0", ls="--", lw=1.0, label=f"σ = −{sigma_min:g}/s")
        ax.axvline(0.0, color="0.2", lw=0.6)
        if region is not None and ax is axes[0]:
            draw_region(ax, region)
            ax.plot([], [], ":", color="k", label="critical region")
        slow = poles[poles.real > -sigma_min]
        if mark is not None:
            mark = complex(mark.real, abs(mark.imag))
            ax.plot(mark.real, mark.imag / (2 * np.pi), "*", ms=13, mfc="gold", mec="k", zorder=5,
                    label=f"least stable pole of the worst plant, {mark.imag / (2 * np.pi):.2f} Hz")
            slow = np.append(slow, mark)
        right = max(3.0, 1.15 * float(slow.real.max()) + 0.5) if slow.size else 3.0
        top = max(30.0, 1.05 * float(slow.imag.max()) / (2 * np.pi)) if slow.size else 30.0
        ax.set_xlim(-25, right)
        ax.set_ylim(0, top)
        ax.set_xlabel("Re s (1/s)")
        ax.set_ylabel("Im s / 2π (Hz)")
        ax.grid(alpha=0.3)
        verdict = "passes" if rep.passed else "FAILS"
        ax.set_title(f"{rep.label}, {len(rep.checks)} loops\n{verdict}: ρ_max {rep.worst_spectral_radius:.4f}, "
                     f"least σ {rep.least_sigma:+.2f}/s, DM {rep.disk_margin:.2f}", fontsize=8)
        ax.legend(loc="upper left", fontsize=7)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle("closed-loop poles over the uncertainty set (every plant, with each payload checked)")
    return save(fig, out)
