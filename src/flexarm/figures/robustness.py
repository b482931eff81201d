"""The robustness figure: closed-loop pole clouds over the uncertainty set, in Figure 4's style."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._common import new_figure, save
from .locus import draw_region

__all__ = ["margins_figure"]


def margins_figure(reports, *, region=None, sigma_min: float = 1.0, out: str | Path = "margins.png") -> Path:
    """One panel per design: every closed-loop pole of every plant of the set (grey; the payload branch in
    colour), the critical region dotted, the required decay rate as a dashed line. Returns the PNG path.

    Parameters
    ----------
    reports : sequence of ``flexarm.control.robustness.RobustnessReport``
    region : CriticalRegion, optional
        Drawn on the first panel (the nominal design's).
    """
    n = len(reports)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig = new_figure(4.6 * cols, 4.0 * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, rep in zip(axes, reports, strict=False):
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
        ax.set_xlim(-25, 3)
        ax.set_ylim(0, 30)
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
