"""The identification figures: singular values of Y U^perp and the poles in the s-plane; the stabilisation diagram."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..ident import ModalFit, StabilisationDiagram
from ..poles import s_from_z
from ._common import new_figure, save

__all__ = ["identification_figure", "stabilisation_figure"]

_DAMPING_RAYS = (0.005, 0.02, 0.05, 0.1, 0.2)


def identification_figure(fit: ModalFit, out: str | Path, *, title: str | None = None) -> Path:
    """Draw a :class:`~flexarm.ident.ModalFit` and write a PNG; returns its path.

    Left: the singular values of Y U^perp (eq. 10, log scale) with the noise threshold and the chosen order.
    Right: the poles in the s-plane, (Re s in 1/s, Im s / 2 pi in Hz), with rays of constant damping;
    confident modes filled, the others hollow, poles near Nyquist crossed; conjugates drawn faint.

    Parameters
    ----------
    fit : ModalFit
        The identification result.
    out : str or path-like
        PNG file to write (its folder is created).
    title : str, optional
        Figure title (default: order, block rows and sample time).
    """
    fig = new_figure(11.0, 4.6)
    ax_sv, ax_s = fig.subplots(1, 2, width_ratios=[1.0, 1.3])
    sv = np.asarray(fit.singular_values)
    k = np.arange(1, sv.size + 1)
    above = sv > fit.noise_floor
    ax_sv.semilogy(k, np.where(sv > 0, sv, np.nan), color="0.6", linewidth=0.8)
    ax_sv.semilogy(k[above], sv[above], "o", color="C0", label="above the noise floor")
    ax_sv.semilogy(k[~above], sv[~above], "o", mfc="none", color="C0", label="noise")
    ax_sv.axhline(fit.noise_floor, color="C3", linestyle="--", linewidth=1.0, label="noise threshold")
    if fit.order:
        ax_sv.axvline(fit.order + 0.5, color="k", linestyle=":", linewidth=1.0, label=f"order {fit.order}")
    ax_sv.set_xlabel("index k")
    ax_sv.xaxis.get_major_locator().set_params(integer=True)
    ax_sv.set_ylabel(r"$\sigma_k$ of $Y\,U^\perp$")
    ax_sv.set_title("singular values (eq. 10)")
    ax_sv.legend(fontsize=8, loc="upper right")
    ax_sv.grid(True, which="both", alpha=0.3)

    s_all = s_from_z(fit.z_all, fit.dt)
    ax_s.plot(s_all.real, s_all.imag / (2 * np.pi), "x", color="0.75", markersize=5, label="all eigenvalues")
    conf, nyq = fit.confident, fit.near_nyquist
    other = ~conf & ~nyq
    ax_s.plot(fit.s.real[conf], fit.s.imag[conf] / (2 * np.pi), "o", color="C0", label="confident")
    ax_s.plot(fit.s.real[other], fit.s.imag[other] / (2 * np.pi), "o", mfc="none", color="C1",
              label="not confident")
    ax_s.plot(fit.s.real[nyq], fit.s.imag[nyq] / (2 * np.pi), "X", color="C3", label="near Nyquist")
    for i in np.flatnonzero(conf):
        ax_s.annotate(f"{fit.frequency_hz[i]:.3g} Hz\n{100 * fit.damping[i]:.2g} %",
                      (fit.s.real[i], fit.s.imag[i] / (2 * np.pi)), textcoords="offset points",
                      xytext=(6, 4), fontsize=7)
    nyquist_hz = 0.5 / fit.dt
    top = max(float(np.max(np.abs(s_all.imag), initial=0.0)) / (2 * np.pi) * 1.35, 0.1 * nyquist_hz)
    top = min(top, nyquist_hz * 1.02)
    ax_s.set_ylim(-0.05 * top, top)
    left = min(float(np.min(fit.s.real, initial=0.0)) * 1.2, -1e-3 / fit.dt)
    right = max(float(np.max(fit.s.real, initial=0.0)) * 1.2, 0.05 * abs(left))
    ax_s.set_xlim(left, right)
    for zeta in _DAMPING_RAYS:
        w = np.array([0.0, 2 * np.pi * top * 2])
        ax_s.plot(-zeta * w, np.sqrt(1 - zeta**2) * w / (2 * np.pi), color="0.85", linewidth=0.7, zorder=0)
        x_end = max(left * 0.98, -zeta * 2 * np.pi * top)
        ax_s.text(x_end, -x_end / zeta * np.sqrt(1 - zeta**2) / (2 * np.pi), f"ζ={zeta:g}", fontsize=6,
                  color="0.5", clip_on=True)
    ax_s.axvline(0.0, color="k", linewidth=0.8)
    ax_s.axhline(nyquist_hz, color="C3", linewidth=0.6, linestyle=":")
    ax_s.set_xlabel("Re s (1/s)")
    ax_s.set_ylabel("Im s / 2π (Hz)")
    ax_s.set_title("poles in the s-plane")
    ax_s.legend(fontsize=8, loc="best", framealpha=0.9)
    ax_s.grid(True, alpha=0.3)
    fig.suptitle(title or f"ESPRIT: order {fit.order}, {fit.block_rows} block rows, dt = {fit.dt:g} s, "
                          f"{fit.n_columns} Hankel columns")
    return save(fig, out)


def stabilisation_figure(diagram: StabilisationDiagram, out: str | Path, *, title: str | None = None) -> Path:
    """Draw a stabilisation diagram (model order against frequency) and write a PNG; returns its path.

    The convention of operational modal analysis tools: every pole of every order is a mark, grey cross for
    a pole that does not persist, hollow circle for one stable in frequency, hollow diamond for frequency and
    damping, hollow square for frequency and mode shape, filled dot for all three; the chosen order's row is
    highlighted, with its poles circled in red.

    Parameters
    ----------
    diagram : StabilisationDiagram
        From :func:`flexarm.ident.stabilisation_diagram`.
    out : str or path-like
        PNG file to write (its folder is created).
    title : str, optional
        Figure title.
    """
    fig = new_figure(9.0, 5.6)
    ax = fig.subplots()
    f, orders = diagram.frequency_hz, np.broadcast_to(diagram.orders[:, None], diagram.frequency_hz.shape)
    real = np.isfinite(f)
    only_f = diagram.stable_frequency & ~diagram.stable_damping & ~diagram.stable_shape
    f_d = diagram.stable_damping & ~diagram.stable_shape
    f_v = diagram.stable_shape & ~diagram.stable_damping
    marks = [
        (real & ~diagram.stable_frequency, {"marker": "x", "color": "0.6", "ms": 4}, "new / unstable"),
        (only_f, {"marker": "o", "mfc": "none", "color": "C0", "ms": 5}, "stable frequency"),
        (f_d, {"marker": "D", "mfc": "none", "color": "C2", "ms": 5}, "frequency + damping"),
        (f_v, {"marker": "s", "mfc": "none", "color": "C4", "ms": 5}, "frequency + mode shape"),
        (diagram.stable, {"marker": "o", "color": "C0", "ms": 5}, "stable (all)"),
    ]
    for mask, style, label in marks:
        ax.plot(f[mask], orders[mask], linestyle="none", label=f"{label} ({int(mask.sum())})", **style)
    chosen = diagram.fit.order
    if chosen:
        ax.axhline(chosen, color="C3", linewidth=6, alpha=0.15)
        row = chosen - 1
        if row < f.shape[0]:
            sel = real[row]
            ax.plot(f[row, sel], np.full(int(sel.sum()), chosen), "o", mfc="none", mec="C3", ms=9, mew=1.5,
                    label=f"chosen order {chosen} ({diagram.fit.order_rule})")
    nyquist = 0.5 / diagram.fit.dt
    ax.set_xlim(0.0, nyquist)
    ax.set_ylim(0.0, diagram.orders[-1] + 1)
    ax.set_xlabel("natural frequency (Hz)")
    ax.set_ylabel("model order")
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper right", framealpha=0.9)
    fig.suptitle(title or f"stabilisation diagram: orders 1-{diagram.orders[-1]}, chosen {chosen}, "
                          f"{diagram.fit.block_rows} block rows, tolerances {100 * diagram.freq_tol:g} % in "
                          f"frequency, {diagram.damping_tol:g} in damping, 1 - MAC <= {diagram.mac_tol:g}")
    return save(fig, out)
