"""The campaign report: per-controller statistics with 95 % confidence intervals, and a figure.

``summarize(rows)`` reduces the trial rows of a campaign (``flexarm.sweep.run_campaign``) to, per
controller:

- **detection rate**: among the trials with the pendulum free, the fraction with a detection (the
  first 'detect' or 'swap' event) at or after the excitation and no swap before it; Wilson 95 % interval;
- **false-swap rate**: among the trials with the pendulum locked (or a rigid payload), the fraction with any
  swap; Wilson 95 % interval; and the early swaps (before the excitation) of the free trials;
- detection delay (median, quartiles) and frequency error (median of |error|, largest |error|), overall and
  per floating frequency (rounded to 0.1 Hz);
- pendulum settling time (median over the free trials that settle, and the fraction that settle; a trial whose
  pendulum passed ±90° never settles), payload RMS error and peak torque (medians, and the largest peak torque);
- detection apart from control, among the free trials: **correct swaps** (``detected``: a swap at or after the
  excitation, none before, the last one within 5 % of the true frequency), **controlled** (never over the
  top, and the swing below 0.05 rad rms over the last 5 s; ``flexarm.sim.metrics``), and the count that went
  **over the top**; Wilson 95 % intervals.

The Wilson score interval (E. B. Wilson, "Probable inference, the law of succession, and statistical
inference", JASA 22, 1927) keeps its coverage near 0 and 1, where the normal approximation collapses to
a zero-width interval: with 0 false swaps in n trials the 95 % upper bound is z²/(n + z²), 2.7 % at n = 140.

``write_report(rows, out)`` writes ``summary.json``, ``report.png`` and ``report.html`` (the side-by-side
table and the figure).
"""

from __future__ import annotations

import html
import json
import math
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..sim.metrics import CONTROL_WINDOW_S, CONTROLLED_RMS_RAD, DETECTION_TOLERANCE_PCT, OVER_THE_TOP_RAD

__all__ = ["side_by_side", "summarize", "wilson_interval", "write_report"]

ADAPTIVE = ("adaptive", "rls-str", "multiple-model")


def wilson_interval(successes: int, n: int, *, confidence_level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion, (lo, hi); (0, 1) for n = 0.

    ``scipy.stats.binomtest(successes, n).proportion_ci(confidence_level, method="wilson")``:
    lo, hi = (p + z²/2n ∓ z sqrt(p(1 − p)/n + z²/4n²)) / (1 + z²/n), p = successes / n, z the two-sided
    normal quantile (1.95996 at 95 %).
    """
    if isinstance(successes, bool) or isinstance(n, bool) or n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got successes={successes!r}, n={n!r}")
    if n == 0:
        return 0.0, 1.0
    from scipy.stats import binomtest

    ci = binomtest(int(successes), int(n)).proportion_ci(confidence_level=confidence_level, method="wilson")
    return float(ci.low), float(ci.high)


def _rate(k: int, n: int) -> dict[str, Any]:
    lo, hi = wilson_interval(k, n)
    return {"count": k, "n": n, "rate": k / n if n else None, "ci95": [lo, hi]}


def _median(values: Sequence[float]) -> float | None:
    return statistics.median(values) if values else None


def _quartiles(values: Sequence[float]) -> list[float] | None:
    if len(values) < 2:
        return [values[0], values[0]] if values else None
    q = statistics.quantiles(values, n=4, method="inclusive")
    return [q[0], q[2]]


_NUMBERS = ("detection_delay_s", "frequency_error_pct", "pendulum_settling_time_s", "payload_rms_error_m",
            "peak_torque_n_m", "n_swaps", "swaps_before_excitation", "param_pendulum_hz")


def _clean(rows: Sequence[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The rows with every cell the report reads as a number made a finite float or None, and the cells that
    were not (a hand-edited ``trials.csv``: text, ``1e9999``, a bool): trial id, column, value as text."""
    out, bad = [], []
    for r in rows:
        if not isinstance(r, dict):
            bad.append({"trial_id": None, "column": None, "value": repr(r)[:80]})
            continue
        c = dict(r)
        for key in _NUMBERS:
            v = c.get(key)
            if v is None:
                continue
            ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            if not ok:
                bad.append({"trial_id": str(c.get("trial_id")), "column": key, "value": repr(v)[:80]})
            c[key] = float(v) if ok else None
        for key in ("controller", "status", "param_payload"):
            if c.get(key) is not None and not isinstance(c[key], str):
                bad.append({"trial_id": str(c.get("trial_id")), "column": key, "value": repr(c[key])[:80]})
                c[key] = str(c[key])
        c.setdefault("controller", None)
        c["controller"] = c["controller"] or "(none)"
        out.append(c)
    return out, bad


def _free(r: dict[str, Any]) -> bool:
    return r.get("param_payload") == "free"


def _detected(r: dict[str, Any]) -> bool:
    return r.get("detection_delay_s") is not None and not (r.get("swaps_before_excitation") or 0)


def _number(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) else None


def _over_the_top(r: dict[str, Any]) -> bool:
    """The pendulum passed ±90° (``pendulum_over_the_top``; for rows written before that metric existed, the
    peak angle says it)."""
    flag = r.get("pendulum_over_the_top")
    if isinstance(flag, bool):
        return flag
    peak = _number(r.get("pendulum_peak_rad"))
    return peak is not None and abs(peak) > OVER_THE_TOP_RAD


def _settling(r: dict[str, Any]) -> float | None:
    """The settling time of a run that settled: never one whose pendulum went over the top."""
    return None if _over_the_top(r) else _number(r.get("pendulum_settling_time_s"))


def _correct_swap(r: dict[str, Any]) -> bool:
    """``detected``: a swap at or after the excitation, none before, the last one within the tolerance."""
    flag = r.get("detected")
    if isinstance(flag, bool):
        return flag
    err = _number(r.get("frequency_error_pct"))
    return (_number(r.get("swap_delay_s")) is not None and not (r.get("swaps_before_excitation") or 0)
            and err is not None and abs(err) <= DETECTION_TOLERANCE_PCT)


def _controlled(r: dict[str, Any]) -> bool | None:
    flag = r.get("controlled")
    return flag if isinstance(flag, bool) else None


def _controller_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if r.get("status") == "ok"]
    free = [r for r in ok if _free(r)]
    locked = [r for r in ok if not _free(r)]
    det = [r for r in free if _detected(r)]
    delays = [r["detection_delay_s"] for r in det]
    errors = [r["frequency_error_pct"] for r in det if r.get("frequency_error_pct") is not None]
    settle = [x for x in map(_settling, free) if x is not None]
    judged = [c for c in map(_controlled, free) if c is not None]
    by_f: dict[str, dict[str, Any]] = {}
    for f in sorted({round(r["param_pendulum_hz"], 1) for r in free if r.get("param_pendulum_hz") is not None}):
        sel = [r for r in free if r.get("param_pendulum_hz") is not None and round(r["param_pendulum_hz"], 1) == f]
        d = [r for r in sel if _detected(r)]
        errs = [abs(r["frequency_error_pct"]) for r in d if r.get("frequency_error_pct") is not None]
        by_f[f"{f:.1f}"] = {"detection": _rate(len(d), len(sel)),
                            "median_delay_s": _median([r["detection_delay_s"] for r in d]),
                            "median_abs_frequency_error_pct": _median(errs),
                            "median_settling_time_s": _median([x for x in map(_settling, sel) if x is not None])}
    torque = [r["peak_torque_n_m"] for r in ok if r.get("peak_torque_n_m") is not None]
    return {
        "trials": len(rows),
        "failed": len(rows) - len(ok),
        "detection": _rate(len(det), len(free)),
        "false_swaps_locked": _rate(sum(1 for r in locked if (r.get("n_swaps") or 0) > 0), len(locked)),
        "early_swaps_free": _rate(sum(1 for r in free if (r.get("swaps_before_excitation") or 0) > 0), len(free)),
        "detection_delay_s": {"median": _median(delays), "quartiles": _quartiles(delays)},
        "frequency_error_pct": {"median_abs": _median([abs(e) for e in errors]),
                                "median": _median(errors),
                                "max_abs": max((abs(e) for e in errors), default=None)},
        "pendulum_settling_time_s": {"median": _median(settle), "settled": _rate(len(settle), len(free))},
        "detected": _rate(sum(map(_correct_swap, free)), len(free)),
        "controlled": _rate(sum(judged), len(judged)),
        "over_the_top": _rate(sum(map(_over_the_top, free)), len(free)),
        "saturated_at_end": _rate(sum(1 for r in ok if r.get("saturated_at_end") is True),
                                  sum(1 for r in ok if isinstance(r.get("saturated_at_end"), bool))),
        "payload_rms_error_m": {"median": _median([r["payload_rms_error_m"] for r in ok
                                                   if r.get("payload_rms_error_m") is not None])},
        "peak_torque_n_m": {"median": _median(torque), "max": max(torque, default=None)},
        "by_frequency_hz": by_f,
    }


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per-controller statistics of a campaign's rows (see the module docstring), JSON-ready.

    Returns
    -------
    dict
        ``{"trials": n, "failed": n, "controllers": {name: {...}}, "table": [rows of side_by_side],
        "bad_cells": {"count": n, "first": [...]}}``; rates are ``{"count", "n", "rate", "ci95": [lo, hi]}``.
        A cell that should hold a number and does not (text, an infinity, ``1e9999`` in an edited CSV) is
        read as missing and counted in ``bad_cells``; it never raises.
    """
    rows, bad = _clean(rows)
    names = list(dict.fromkeys(r["controller"] for r in rows))
    per = {c: _controller_summary([r for r in rows if r["controller"] == c]) for c in names}
    for c, s in per.items():
        s["adaptive"] = c in ADAPTIVE
    return {"trials": len(rows), "failed": sum(r.get("status") != "ok" for r in rows), "controllers": per,
            "table": side_by_side(per), "bad_cells": {"count": len(bad), "first": bad[:20]}}


def _pct(rate: dict[str, Any]) -> str:
    if not rate["n"]:
        return "—"
    lo, hi = rate["ci95"]
    return f"{rate['count']}/{rate['n']} = {100 * rate['rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def _num(v: float | None, spec: str, scale: float = 1.0) -> str:
    return "—" if v is None else f"{scale * v:{spec}}"


def side_by_side(per: dict[str, dict[str, Any]]) -> list[dict[str, str]]:
    """One row per controller, formatted for a table (the header is the keys)."""
    out = []
    for c, s in per.items():
        ad = s.get("adaptive", c in ADAPTIVE)
        out.append({
            "controller": c,
            "detection (95 % CI)": _pct(s["detection"]) if ad else "not adaptive",
            "false swaps, locked (95 % CI)": _pct(s["false_swaps_locked"]) if ad else "not adaptive",
            "early swaps, free": _pct(s["early_swaps_free"]) if ad else "—",
            "median delay s": _num(s["detection_delay_s"]["median"], ".2f"),
            "median |freq err| %": _num(s["frequency_error_pct"]["median_abs"], ".2f"),
            "median settling s": _num(s["pendulum_settling_time_s"]["median"], ".2f"),
            "settled": _pct(s["pendulum_settling_time_s"]["settled"]),
            "correct swaps, free (95 % CI)": _pct(s["detected"]) if ad else "not adaptive",
            "controlled (95 % CI)": _pct(s["controlled"]),
            "over the top": f"{s['over_the_top']['count']}/{s['over_the_top']['n']}",
            "at the limit in the last 5 s": f"{s['saturated_at_end']['count']}/{s['saturated_at_end']['n']}",
            "median payload rms mm": _num(s["payload_rms_error_m"]["median"], ".2f", 1e3),
            "peak torque N·m (median / max)": f"{_num(s['peak_torque_n_m']['median'], '.2f')} / "
                                              f"{_num(s['peak_torque_n_m']['max'], '.2f')}",
            "failed": str(s["failed"]),
        })
    return out


def format_table(table: list[dict[str, str]]) -> str:
    """The side-by-side table as aligned plain text."""
    if not table:
        return "(no trials)"
    keys = list(table[0])
    width = {k: max(len(k), *(len(r[k]) for r in table)) for k in keys}
    lines = ["  ".join(k.ljust(width[k]) for k in keys)]
    lines += ["  ".join(r[k].ljust(width[k]) for k in keys) for r in table]
    return "\n".join(lines)


def _figure(summary: dict[str, Any], path: Path) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 8.5), layout="constrained")
    axes = fig.subplots(2, 2)
    per = summary["controllers"]
    for c, s in per.items():
        bins = s["by_frequency_hz"]
        if not bins:
            continue
        f = [float(k) for k in bins]
        if s["adaptive"]:
            rate = [b["detection"]["rate"] or 0.0 for b in bins.values()]
            lo = [r - b["detection"]["ci95"][0] for r, b in zip(rate, bins.values(), strict=True)]
            hi = [b["detection"]["ci95"][1] - r for r, b in zip(rate, bins.values(), strict=True)]
            axes[0, 0].errorbar(f, rate, yerr=[lo, hi], marker="o", capsize=3, label=c)
            d = [(x, b["median_delay_s"]) for x, b in zip(f, bins.values(), strict=True)
                 if b["median_delay_s"] is not None]
            if d:
                axes[0, 1].plot(*zip(*d, strict=True), marker="o", label=c)
            e = [(x, b["median_abs_frequency_error_pct"]) for x, b in zip(f, bins.values(), strict=True)
                 if b["median_abs_frequency_error_pct"] is not None]
            if e:
                axes[1, 0].plot(*zip(*e, strict=True), marker="o", label=c)
        st = [(x, b["median_settling_time_s"]) for x, b in zip(f, bins.values(), strict=True)
              if b["median_settling_time_s"] is not None]
        if st:
            axes[1, 1].plot(*zip(*st, strict=True), marker="o", label=c)
    titles = [("detection rate (free pendulum, Wilson 95 % CI)", "rate"),
              ("median detection delay", "delay (s)"),
              ("median |identified − true| floating frequency", "error (%)"),
              ("median pendulum settling time (10 % envelope, from the excitation)", "time (s)")]
    for ax, (title, ylabel) in zip(axes.flat, titles, strict=True):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("true floating frequency (Hz)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    axes[0, 0].set_ylim(-0.05, 1.05)
    fals = ", ".join(f"{c}: {_pct(s['false_swaps_locked'])}" for c, s in per.items() if s["adaptive"])
    fig.suptitle(f"Monte Carlo campaign, {summary['trials']} trials; false swaps with the pendulum locked: "
                 f"{fals or '—'}", fontsize=10)
    fig.savefig(path, dpi=110)
    return path


def write_report(rows: Sequence[dict[str, Any]], out: str | Path, *, title: str = "campaign") -> dict[str, Any]:
    """Write ``out/summary.json``, ``out/report.png`` and ``out/report.html``; return the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(rows)
    summary["name"] = title
    (out / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    _figure(summary, out / "report.png")
    table = summary["table"]
    head = "".join(f"<th>{html.escape(k)}</th>" for k in (table[0] if table else {}))
    body = "".join("<tr>" + "".join(f"<td>{html.escape(v)}</td>" for v in r.values()) + "</tr>" for r in table)
    (out / "report.html").write_text(
        f"<!doctype html><meta charset='utf-8'><title>{html.escape(title)}</title>"
        "<style>body{font-family:sans-serif}td,th{border:1px solid #ccc;padding:3px 6px;font-size:13px}"
        "table{border-collapse:collapse}</style>"
        f"<h1>{html.escape(title)}: {summary['trials']} trials, {summary['failed']} failed</h1>"
        + (f"<p><b>{summary['bad_cells']['count']} cell(s) that should hold a number did not; read as missing: "
           + html.escape(", ".join(f"{b['trial_id']} {b['column']}={b['value']}"
                                   for b in summary["bad_cells"]["first"][:5])) + "</b></p>"
           if summary["bad_cells"]["count"] else "") +
        f"<table><tr>{head}</tr>{body}</table>"
        "<p>Detection: free pendulum, a detection at or after the excitation and no swap before it. False swaps: "
        "any swap with the pendulum locked. Correct swaps: a swap at or after the excitation, none before, the last "
        f"within {DETECTION_TOLERANCE_PCT:g} % of the true frequency. Settled: the 10 % envelope reached, never "
        f"over the top. Controlled: never over the top (±90°) and the swing below {CONTROLLED_RMS_RAD:g} rad rms "
        f"over the last {CONTROL_WINDOW_S:g} s. Intervals: Wilson score, 95 %.</p><img src='report.png' width='100%'>",
        encoding="utf-8")
    return summary
