"""Figure 5 of the paper: the eigenvalues reported by the identifier over a run, with the critical region."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._common import new_figure, save
from .locus import draw_region

__all__ = ["figure5"]


def figure5(history, region, *, events=(), out: str | Path = "figure5_identification.png",
            title: str = "", f_max_hz: float = 5.0, snr_threshold: float = 5.0) -> Path:
    """Draw Figure 5: every closed-loop eigenvalue the identifier reported, in the s-plane.

    Parameters
    ----------
    history : sequence of ``flexarm.adapt.FitRecord``
        The regulator's identifications (``SelfTuningRegulator.history``).
    region : ``flexarm.adapt.CriticalRegion``
        Drawn as a dotted trapezoid.
    events : sequence of RunEvent
        Run events (``RunResult.events``). A 'detect' event's pole (the closed-loop pole the regulator
        confirmed) is marked with a star, labelled with its own frequency and damping and the floating
        frequency looked up from it; the first 'swap' event splits the fits into before (circles) and after
        (diamonds: the bank loop's poles).
    f_max_hz : float
        Upper limit of the plot (Im s / 2 pi).
    snr_threshold : float
        Poles at or above this ``ModalFit.snr`` are drawn filled (coloured by time): the regulator's
        candidates when they fall in the region.
    """
    fig = new_figure(9.0, 6.0)
    ax = fig.add_subplot()
    swaps = [ev.time_s for ev in events if ev.kind == "swap"]
    t_swap = min(swaps) if swaps else np.inf
    t_all, s_all, conf_all = [], [], []
    for rec in history:
        keep = (rec.s.imag >= 0) & (rec.s.imag < 2 * np.pi * f_max_hz * 1.1)
        t_all.append(np.full(int(keep.sum()), rec.time_s))
        s_all.append(rec.s[keep])
        strong = getattr(rec, "snr", None)
        conf_all.append((rec.snr[keep] >= snr_threshold) if strong is not None else rec.confident[keep])
    if s_all:
        t = np.concatenate(t_all)
        s = np.concatenate(s_all)
        c = np.concatenate(conf_all).astype(bool)
        ax.scatter(s[~c].real, s[~c].imag / (2 * np.pi), s=6, facecolors="none", edgecolors="0.7", linewidths=0.5,
                   label=f"identified, SNR < {snr_threshold:g}")
        norm = None
        if c.any():
            from matplotlib.colors import Normalize

            norm = Normalize(float(t[c].min()), float(t[c].max()))
        sc = None
        for part, marker, size, when in ((c & (t < t_swap), "o", 10, "before the swap" if swaps else ""),
                                         (c & (t >= t_swap), "D", 9, "after the swap (the bank loop's poles)")):
            if part.any() or (marker == "o" and not swaps):
                sc = ax.scatter(s[part].real, s[part].imag / (2 * np.pi), c=t[part], s=size, marker=marker,
                                cmap="plasma", norm=norm,
                                label=f"identified, SNR >= {snr_threshold:g}" + (f", {when}" if when else ""))
        if c.any() and sc is not None:
            fig.colorbar(sc, ax=ax).set_label("time of the fit (s)")
    draw_region(ax, region)
    ax.plot([], [], ":", color="k", label="critical region")
    for ev in events:
        if ev.kind == "detect":
            pole = complex(ev.details["pole_re"], ev.details["pole_im"])
            zeta = -pole.real / abs(pole)
            ax.plot(pole.real, pole.imag / (2 * np.pi), "*", ms=16, mfc="gold", mec="k", zorder=5,
                    label=f"detected at {ev.time_s:.2f} s: closed-loop pole {pole.imag / (2 * np.pi):.2f} Hz, "
                          f"ζ {zeta:.3f}\n→ payload floating frequency {ev.details['identified_frequency_hz']:.3f} Hz "
                          "(Figure 4's lookup)")
    ax.axvline(0.0, color="0.3", lw=0.6)
    ax.set_xlim(-12.0, 2.0)
    ax.set_ylim(0.0, f_max_hz)
    ax.set_xlabel("Re s (1/s)")
    ax.set_ylabel("Im s / 2π (Hz)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title or f"Figure 5: closed-loop eigenvalues reported by ESPRIT ({len(history)} fits)")
    return save(fig, out)
