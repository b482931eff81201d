"""The ``flexarm`` command line: parse, call the library, write files.

One module per command (``flexarm.cli.figures``, ``locus``, ``margins``, ``run``, ``identify``, ``sweep``,
``design``),
each with its ``_add_*`` (the sub-parser) and ``_cmd_*`` (the command); ``_common`` holds what they share.
The entry point is ``flexarm.cli:main``.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence

from ..errors import FlexarmError
from ._common import _nl, _one_line, _Parser
from .design import _add_design
from .figures import _add_figures
from .identify import _add_identify
from .locus import _add_locus
from .margins import _add_margins
from .run import _add_run
from .sweep import _add_sweep

__all__ = ["build_parser", "main"]

# Each sub-command registers itself here.
_COMMANDS = [_add_figures, _add_locus, _add_margins, _add_run, _add_identify, _add_sweep, _add_design]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="flexarm",
        description="Adaptive end-point control of a flexible-link arm with an unknown pendulum payload "
                    "(after Alder & Rock, ACC 1993).",
    )
    from .._version import __version__

    parser.add_argument("--version", action="version", version=f"flexarm {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); return the exit status (0, or 2 on bad input,
    after one line on stderr)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or an argument error (already reported on one line)
        return exc.code if isinstance(exc.code, int) else 2
    def one_line_warning(message, category, filename, lineno, file=None, line=None):
        # a warning is one line naming the command (Python's format adds the file, line and source line)
        print(f"flexarm {args.command}: warning: {_one_line(str(message))}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = one_line_warning
            return int(args.func(args) or 0)
    except FlexarmError as exc:
        print(f"flexarm {args.command}: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{_nl()}flexarm {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a file that cannot be read or written: name it, no traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"flexarm {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
