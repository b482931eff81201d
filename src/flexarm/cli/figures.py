"""``flexarm figures``: the paper's figures as PNG files."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import _check_out, _load_apparatus, _make_out


def _add_figures(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("figures", help="reproduce the paper's figures (2, 4, 5, 6, 7) as PNG files",
                       description="Write the paper's figures as PNG files into --out: 2 (pendulum open-loop "
                                   "response), 4 (payload locus and critical region), 5 (identified eigenvalues "
                                   "during the disturbance test), 6 (disturbance response), 7 (drop and slew), "
                                   "with the adaptive controller and seed 0.")
    p.add_argument("--out", type=Path, default=Path("figures"), help="output directory (default: ./figures)")
    p.add_argument("--only", action="append", choices=["2", "4", "5", "6", "7"], default=None,
                   help="write only this figure (repeatable); default: all that exist")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.set_defaults(func=_cmd_figures)


def _cmd_figures(args: argparse.Namespace) -> int:
    from .. import figures

    _check_out(args.out)
    arm = _load_apparatus(args.config)
    wanted = args.only or ["2", "4", "5", "6", "7"]
    _make_out(args.out)
    for name in wanted:
        if name == "2":
            path = figures.figure2(arm, out=args.out / "figure2_pendulum_open_loop.png")
            print(f"wrote {path}")
        elif name == "4":
            from ..adapt import payload_locus

            path = figures.figure4(payload_locus(arm), out=args.out / "figure4_locus.png")
            print(f"wrote {path}")
    runs = {}
    for name, scenario in (("6", "disturbance"), ("7", "drop-and-slew")):
        if name in wanted or ("5" in wanted and scenario == "disturbance"):
            from ..controllers import run

            runs[scenario] = run(scenario, apparatus=arm, controller="adaptive", seed=0)
    if "6" in wanted:
        print(f"wrote {figures.figure6(runs['disturbance'], out=args.out / 'figure6_disturbance.png')}")
    if "7" in wanted:
        print(f"wrote {figures.figure7(runs['drop-and-slew'], out=args.out / 'figure7_drop_and_slew.png')}")
    if "5" in wanted:
        print(f"wrote {_write_figure5(runs['disturbance'], args.out)}")
    return 0


def _write_figure5(result, out: Path) -> Path | None:
    """Figure 5 of an adaptive run (the self-tuning regulator's ESPRIT identifications), or None for another
    controller (the baselines identify otherwise: RLS-ARX poles, a likelihood bank)."""
    from .. import figures
    from ..adapt import RealTime, SelfTuningRegulator

    reg = result.controller_object
    if isinstance(reg, RealTime):  # the registry's 'adaptive': the regulator in its real-time wrapper
        reg = reg.regulator
    if not isinstance(reg, SelfTuningRegulator):
        return None
    return figures.figure5(reg.history, reg.locus.region, events=result.events,
                           out=out / "figure5_identification.png",
                           snr_threshold=min(d.min_snr for d in reg.settings.detectors),
                           title=f"Figure 5: eigenvalues identified during {result.scenario.name} "
                                 f"({len(reg.history)} fits)")
