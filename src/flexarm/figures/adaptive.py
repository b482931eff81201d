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
    events : sequence of dict
        Run events; a 'detect' event's pole is marked with a star.
    f_max_hz : float
        Upper limit of the plot (Im s / 2 pi).
    snr_threshold : float
        Poles at or above this ``ModalFit.snr`` are drawn filled (coloured by time): the regulator's
        candidates when they fall in the region.
    """
    fig = new_figure(9.0, 6.0)
    ax = fig.add_subplot()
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
        sc = ax.scatter(s[c].real, s[c].imag / (2 * np.pi), c=t[c], s=10, cmap="plasma",
                        label=f"identified, SNR >= {snr_threshold:g}")
        if c.any():
            fig.colorbar(sc, ax=ax).set_label("time of the fit (s)")
    draw_region(ax, region)
    ax.plot([], [], ":", color="k", label="critical region")
    for ev in events:
        if ev.get("kind") == "detect":
            ax.plot(ev["pole_re"], ev["pole_im"] / (2 * np.pi), "*", ms=16, mfc="gold", mec="k", zorder=5,
                    label=f"detected at {ev['time_s']:.2f} s → {ev['identified_frequency_hz']:.3f} Hz")
    ax.axvline(0.0, color="0.3", lw=0.6)
    ax.set_xlim(-12.0, 2.0)
    ax.set_ylim(0.0, f_max_hz)
    ax.set_xlabel("Re s (1/s)")
    ax.set_ylabel("Im s / 2π (Hz)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title or f"Figure 5: closed-loop eigenvalues reported by ESPRIT ({len(history)} fits)")
    return save(fig, out)
