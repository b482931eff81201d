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
    p.add_argument("--only", action="append", choices=["2"], default=None,
                   help="write only this figure (repeatable); default: all that exist")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.set_defaults(func=_cmd_figures)


def _load_apparatus(path: Path | None):
    from .params import Apparatus

    return Apparatus.reference() if path is None else Apparatus.from_toml(path)


def _cmd_figures(args: argparse.Namespace) -> int:
    from . import figures

    arm = _load_apparatus(args.config)
    wanted = args.only or ["2"]
    args.out.mkdir(parents=True, exist_ok=True)
    for name in wanted:
        if name == "2":
            path = figures.figure2(arm, out=args.out / "figure2_pendulum_open_loop.png")
            print(f"wrote {path}")
    return 0


# Each sub-command registers itself here; the identify command is added by flexarm.ident's issue.
_COMMANDS = [_add_figures]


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
