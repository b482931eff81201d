"""``flexarm locus``: the payload locus and the critical region (Figure 4)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ParameterError
from ._common import _check_out, _load_apparatus, _make_out


def _add_locus(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "locus", help="Figure 4: closed-loop roots against payload frequency, and the critical region",
        description="Sweep the payload floating frequency under the nominal (rigid-payload) LQG, track the "
                    "payload branch, derive the critical region around it on every corner of the uncertainty "
                    "set (flexarm.control.robustness) and write DIR/locus.json and DIR/figure4_locus.png.")
    p.add_argument("--out", type=Path, default=Path("out/locus"), help="output directory (default: out/locus)")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.add_argument("--step-hz", type=float, default=0.05, help="frequency step of the sweep (default 0.05 Hz)")
    p.set_defaults(func=_cmd_locus)


def _cmd_locus(args: argparse.Namespace) -> int:
    import numpy as np

    from .. import figures
    from ..adapt import payload_locus
    from ..poles import damping_ratio

    if not 0 < args.step_hz <= 0.65:
        raise ParameterError(f"--step-hz must be in (0, 0.65], got {args.step_hz!r}")
    _check_out(args.out)
    arm = _load_apparatus(args.config)
    grid = np.round(np.arange(1.2, 2.5 + 1e-9, args.step_hz), 10)
    if grid[-1] < 2.5 - 1e-9:
        grid = np.append(grid, 2.5)
    locus = payload_locus(arm, frequencies_hz=grid)
    _make_out(args.out)
    json_path = locus.to_json(args.out / "locus.json")
    png = figures.figure4(locus, out=args.out / "figure4_locus.png")
    r = locus.region
    print(f"critical region: {r.f_lo_hz:.3f}-{r.f_hi_hz:.3f} Hz, zeta {r.zeta_lo:+.3f} to {r.zeta_hi:+.3f}; "
          f"clear of every other pole on the uncertainty set's corners: {locus.region_clear}"
          + (f" ({locus.set_unstable} loops of the set unstable: see flexarm margins)" if locus.set_unstable else ""))
    print(f"{'f_float Hz':>10} {'length cm':>10} {'s_crit':>22} {'f_d Hz':>8} {'zeta':>7}")
    for f, length, s in zip(locus.frequencies_hz, locus.lengths_m, locus.critical_poles, strict=True):
        print(f"{f:10.2f} {length * 100:10.2f} {s.real:+10.4f}{s.imag:+10.4f}j {s.imag / 2 / np.pi:8.4f} "
              f"{float(damping_ratio(s)):7.4f}")
    print(f"wrote {json_path} and {png}")
    return 0
