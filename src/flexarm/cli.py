"""The ``flexarm`` command line: parse, call the library, write files."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from .errors import FlexarmError


def _add_figures(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("figures", help="reproduce the paper's figures as PNG files",
                       description="Write the paper's figures as PNG files into --out.")
    p.add_argument("--out", type=Path, default=Path("figures"), help="output directory (default: ./figures)")
    p.add_argument("--only", action="append", choices=["2", "4"], default=None,
                   help="write only this figure (repeatable); default: all that exist")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.set_defaults(func=_cmd_figures)


def _load_apparatus(path: Path | None):
    from .params import Apparatus

    return Apparatus.reference() if path is None else Apparatus.from_toml(path)


def _cmd_figures(args: argparse.Namespace) -> int:
    from . import figures

    arm = _load_apparatus(args.config)
    wanted = args.only or ["2", "4"]
    args.out.mkdir(parents=True, exist_ok=True)
    for name in wanted:
        if name == "2":
            path = figures.figure2(arm, out=args.out / "figure2_pendulum_open_loop.png")
            print(f"wrote {path}")
        elif name == "4":
            from .adapt import payload_locus

            path = figures.figure4(payload_locus(arm), out=args.out / "figure4_locus.png")
            print(f"wrote {path}")
    return 0


def _add_locus(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "locus", help="Figure 4: closed-loop roots against payload frequency, and the critical region",
        description="Sweep the payload floating frequency under the nominal (rigid-payload) LQG, track the "
                    "payload branch, derive the critical region from it and write DIR/locus.json and "
                    "DIR/figure4_locus.png.")
    p.add_argument("--out", type=Path, default=Path("out/locus"), help="output directory (default: out/locus)")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.add_argument("--step-hz", type=float, default=0.05, help="frequency step of the sweep (default 0.05 Hz)")
    p.set_defaults(func=_cmd_locus)


def _cmd_locus(args: argparse.Namespace) -> int:
    import numpy as np

    from . import figures
    from .adapt import payload_locus
    from .errors import ParameterError

    if not 0 < args.step_hz <= 0.65:
        raise ParameterError(f"--step-hz must be in (0, 0.65], got {args.step_hz!r}")
    arm = _load_apparatus(args.config)
    grid = np.round(np.arange(1.2, 2.5 + 1e-9, args.step_hz), 10)
    if grid[-1] < 2.5 - 1e-9:
        grid = np.append(grid, 2.5)
    locus = payload_locus(arm, frequencies_hz=grid)
    args.out.mkdir(parents=True, exist_ok=True)
    json_path = locus.to_json(args.out / "locus.json")
    png = figures.figure4(locus, out=args.out / "figure4_locus.png")
    r = locus.region
    print(f"critical region: {r.f_lo_hz:.3f}-{r.f_hi_hz:.3f} Hz, zeta {r.zeta_lo:+.3f} to {r.zeta_hi:+.3f}; "
          f"clear of nominal poles (incl. +-10% errors): {locus.region_clear}")
    print(f"{'f_float Hz':>10} {'length cm':>10} {'s_crit':>22} {'f_d Hz':>8} {'zeta':>7}")
    for f, length, s in zip(locus.frequencies_hz, locus.lengths_m, locus.critical_poles, strict=True):
        print(f"{f:10.2f} {length * 100:10.2f} {s.real:+10.4f}{s.imag:+10.4f}j {s.imag / 2 / np.pi:8.4f} "
              f"{-s.real / abs(s):7.4f}")
    print(f"wrote {json_path} and {png}")
    return 0


# Each sub-command registers itself here; the identify command is added by flexarm.ident's issue.
_COMMANDS = [_add_figures, _add_locus]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flexarm",
        description="Adaptive end-point control of a flexible-link arm with an unknown pendulum payload "
                    "(after Alder & Rock, ACC 1993).",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"flexarm {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except FlexarmError as exc:
        print(f"flexarm {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
