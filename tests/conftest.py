"""Fixtures shared across the test folders."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import flexarm


def _on_a_terminal(args, cwd=None):
    """Run the CLI with stderr on a pseudo-terminal (100 columns); return what it showed there."""
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a terminal 100 columns wide
    env = {**os.environ, "PYTHONPATH": str(Path(flexarm.__file__).resolve().parents[1])}
    proc = subprocess.Popen([sys.executable, "-m", "flexarm.cli", *args], stdout=subprocess.DEVNULL, stderr=slave,
                            cwd=cwd, env=env)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # EIO: the terminal's other end closed
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    assert proc.wait(timeout=120) == 0
    return b"".join(chunks).decode("utf-8", "replace")


@pytest.fixture
def on_a_terminal():
    """``on_a_terminal(args, cwd=None)``: run ``flexarm ARGS`` with stderr on a pseudo-terminal, return its text."""
    return _on_a_terminal
