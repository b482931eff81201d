"""Figure 4 of the paper: closed-loop roots against payload frequency, and the critical region."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.patches import Polygon

from ..adapt.locus import PayloadLocus
from ._common import new_figure, save

__all__ = ["draw_region", "figure4"]


def draw_region(ax, region, **kwargs) -> None:
    """Draw the critical region as a dotted trapezoid in (sigma, omega / 2 pi) axes."""
    v = region.vertices()
    poly = Polygon(np.column_stack([v[:, 0], v[:, 1] / (2 * np.pi)]), closed=True, fill=False,
                   linestyle=":", linewidth=1.6, edgecolor=kwargs.pop("color", "k"), **kwargs)
    ax.add_patch(poly)


def figure4(locus: PayloadLocus, out: str | Path = "figure4_locus.png") -> Path:
    """Draw Figure 4 from a ``PayloadLocus``: x's for the rigid payload, lines for the roots as the floating
    frequency goes from 2.5 to 1.2 Hz, the payload branch coloured by frequency, the critical region dotted.
    Returns the PNG path."""
    fig = new_figure(11.0, 5.2)
    ax_all, ax_zoom = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 1.25]})
    f = locus.frequencies_hz
    for ax, lim in ((ax_all, 10.0), (ax_zoom, 4.0)):
        nom = locus.nominal_poles[np.abs(locus.nominal_poles) < 2 * np.pi * lim * 1.2]
        # insensitive poles: one line per pole index across the sweep
        for j in range(locus.other_poles.shape[1]):
            col = locus.other_poles[:, j]
            ok = np.isfinite(col) & (np.abs(col) < 2 * np.pi * lim * 1.2)
            if ok.any():
                ax.plot(col[ok].real, col[ok].imag / (2 * np.pi), ".", ms=2.5, color="0.55")
        ax.plot(locus.critical_poles.real, locus.critical_poles.imag / (2 * np.pi), "-", color="C3", lw=1.2)
        sc = ax.scatter(locus.critical_poles.real, locus.critical_poles.imag / (2 * np.pi), c=f, cmap="viridis",
                        s=14, zorder=3)
        ax.plot(nom.real, nom.imag / (2 * np.pi), "x", color="k", ms=8, mew=1.6, label="rigid payload", zorder=4)
        draw_region(ax, locus.region)
        ax.axvline(0.0, color="0.3", lw=0.6)
        ax.set_xlabel("Re s (1/s)")
        ax.set_ylabel("Im s / 2π (Hz)")
        ax.grid(alpha=0.3)
    ax_all.set_ylim(0, 10.0)
    ax_all.set_xlim(-35, 3)
    ax_all.set_title("closed-loop roots below 10 Hz")
    ax_zoom.set_ylim(0.8, 3.8)
    ax_zoom.set_xlim(-4.5, 1.0)
    ax_zoom.set_title("zoom: payload branch and critical region (dotted)")
    ax_zoom.plot([], [], "-", color="C3", label="payload branch")
    ax_zoom.plot([], [], ".", color="0.55", label="other roots (insensitive)")
    ax_zoom.plot([], [], ":", color="k", label="critical region")
    ax_zoom.legend(loc="upper left", fontsize=8)
    cb = fig.colorbar(sc, ax=ax_zoom)
    cb.set_label("payload floating frequency (Hz)")
    r = locus.region
    fig.suptitle(f"Figure 4: nominal (rigid-payload) LQG, payload frequency swept {f[-1]:.1f} → {f[0]:.1f} Hz; "
                 f"critical region {r.f_lo_hz:.2f}–{r.f_hi_hz:.2f} Hz, ζ {r.zeta_lo:+.2f}…{r.zeta_hi:+.2f}")
    return save(fig, out)
