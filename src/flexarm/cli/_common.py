"""What every command shares: the one-line argument errors, counts and seeds, output directories, the
apparatus of ``--config`` (``flexarm.feasibility.load_apparatus``), progress bars, signals."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import ParameterError


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit status 2), like every other error."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _seed(text: str) -> int:
    """``--seed``: the entropy of NumPy's SeedSequence, a non-negative integer written in full."""
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer (the entropy of NumPy's SeedSequence), "
                                         f"got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer (NumPy's SeedSequence takes no "
                                         f"negative entropy), got {text!r}")
    return value


def _count(text: str) -> int:
    """A count given on the command line: a non-negative integer."""
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return value


def _check_out(path: Path, option: str = "--out") -> Path:
    """Refuse an output directory that names an existing file (before any work is done)."""
    if path.exists() and not path.is_dir():
        raise ParameterError(f"{option} {str(path)!r} is an existing file, not a directory")
    return path


def _make_out(path: Path, option: str = "--out") -> Path:
    """Create the output directory ``path`` (and its parents); a failure names the option and the path."""
    _check_out(path, option)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"{option} {str(path)!r}: cannot create the directory ({exc.strerror})") from None
    return path


def _load_apparatus(path: Path | None):
    """R1, or the file's apparatus once it is known to run the experiments (``flexarm.feasibility``)."""
    from ..params import Apparatus

    if path is None:
        return Apparatus.reference()
    from ..feasibility import load_apparatus

    return load_apparatus(path)


def _terminal_bar(**kw):
    """A tqdm progress bar on stderr, or None when stderr is not a terminal (a log, a pipe, a test)."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(file=sys.stderr, dynamic_ncols=True, **kw)


def _run_progress():
    """``sim.run``'s progress callback (t_s, duration_s): simulated seconds on a terminal bar; None off a terminal.
    Returns (callback, close)."""
    if not sys.stderr.isatty():
        return None, lambda: None
    state = {}

    def show(t: float, duration: float) -> None:
        if "bar" not in state:
            state["bar"] = _terminal_bar(total=round(duration, 3), unit="s", desc="simulated",
                                         bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")
        bar = state["bar"]
        bar.update(min(t, duration) - bar.n)

    def close() -> None:
        if "bar" in state:
            state["bar"].close()

    return show, close


def _sweep_progress():
    """``run_campaign``'s progress callback (done, total, row) on a terminal bar; None off a terminal.
    Returns (callback, close)."""
    if not sys.stderr.isatty():
        return None, lambda: None
    state = {"failed": 0}

    def show(done: int, total: int, row) -> None:
        if "bar" not in state:
            state["bar"] = _terminal_bar(total=total, initial=done - 1, unit="trial", desc="trials")
        state["failed"] += row.get("status") != "ok"
        state["bar"].set_postfix(failed=state["failed"], refresh=False)
        state["bar"].update(1)

    def close() -> None:
        if "bar" in state:
            state["bar"].close()

    return show, close


def _nl() -> str:
    """A newline to end a progress bar's line on a terminal, else nothing."""
    return "\n" if sys.stderr.isatty() else ""


class _Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread so that the sweep ends its workers and exports its store."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _on_signal(signum, frame) -> None:
    raise _Terminated(signum)


def _one_line(message: str) -> str:
    return " | ".join(part.strip() for part in message.splitlines() if part.strip())
