"""A Dask scheduler address that is malformed, closed, not Dask or silent fails within 30 s with one line naming
the address and what was wrong, exit status 2, no traceback, before the results directory is touched. Every
server here is a real one on 127.0.0.1, started by the test and closed by it."""

import contextlib
import http.server
import socket
import struct
import threading
import time

import pytest

from flexarm.cli import main

CAMPAIGN = '[campaign]\nseed = 1\ncontrollers = ["nominal"]\n[[scenario]]\nname = "disturbance"\n'


class QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@contextlib.contextmanager
def http_server():
    """A real HTTP server (the standard library's) on 127.0.0.1."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), QuietHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


@contextlib.contextmanager
def raw_server(greeting: bytes | None, *, then_close: bool = False):
    """A TCP server on 127.0.0.1 that accepts and then sends ``greeting`` (None: never says anything; b"": hangs
    up at once), and hangs up after it if ``then_close``."""
    sock = socket.create_server(("127.0.0.1", 0))
    sock.settimeout(0.2)
    stop = threading.Event()
    conns = []

    def serve():
        while not stop.is_set():
            try:
                conn, _ = sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            conns.append(conn)
            if greeting == b"":
                conn.close()
            elif greeting is not None:
                conn.sendall(greeting)
                if then_close:
                    conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{sock.getsockname()[1]}"
    finally:
        stop.set()
        thread.join(5)
        for c in conns:
            c.close()
        sock.close()


def dask_message(*frames: bytes) -> bytes:
    """A message as Dask's TCP comm frames it: its length (8 bytes, little-endian), the frame count, each frame's
    length, the frames."""
    prelude = struct.pack(f"<Q{len(frames)}Q", len(frames), *map(len, frames))
    return struct.pack("<Q", len(prelude) + sum(map(len, frames))) + prelude + b"".join(frames)


# the handshake a real scheduler (distributed 2026.11) sends: msgpack of
# {'compression': None, 'python': [3, 11, 7], 'pickle-protocol': 5}
HANDSHAKE = b"\x83\xabcompression\xc0\xa6python\x93\x03\x0b\x07\xafpickle-protocol\x05"


@contextlib.contextmanager
def closed_port():
    sock = socket.create_server(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()  # nothing listens there now
    yield f"tcp://127.0.0.1:{port}"


@contextlib.contextmanager
def given(address):
    yield address


CASES = [
    ("malformed port", lambda: given("tcp://127.0.0.1:port"), "malformed address"),
    ("malformed no port", lambda: given("127.0.0.1"), "malformed address"),
    ("malformed scheme", lambda: given("http://127.0.0.1:8786"), "malformed address"),
    ("malformed port range", lambda: given("tcp://127.0.0.1:99999"), "malformed address"),
    ("closed", closed_port, "connection refused"),
    ("http", http_server, "not a Dask scheduler: an HTTP server answers there"),
    ("silent", lambda: raw_server(None), "sent nothing within"),
    ("replies garbage", lambda: raw_server(b"SSH-2.0-OpenSSH_9.6\r\n"), "not a Dask scheduler: it answered"),
    ("hangs up", lambda: raw_server(b""), "closed the connection without a greeting"),
    # a Dask-like header, then the connection closed: the case (exit 1 and a CRITICAL log before)
    ("header then closes", lambda: raw_server(dask_message(HANDSHAKE)[:16], then_close=True),
     "in the middle of its greeting, after 16 of 66 bytes"),
    ("frames not msgpack", lambda: raw_server(dask_message(b"\xc1" * 16), then_close=True), "not msgpack"),
    ("msgpack not a map", lambda: raw_server(dask_message(b"\x93\x01\x02\x03"), then_close=True),
     "its greeting is a list"),
    ("frame lengths wrong", lambda: raw_server(dask_message(HANDSHAKE)[:16] + struct.pack("<Q", 7) + HANDSHAKE),
     "do not add up"),
]


@pytest.mark.parametrize(("name", "server", "what"), CASES, ids=[c[0] for c in CASES])
def test_bad_scheduler_fails_fast_with_one_line(tmp_path, capsys, name, server, what):
    camp = tmp_path / "c.toml"
    camp.write_text(CAMPAIGN)
    out = tmp_path / "out"
    with server() as address:
        start = time.monotonic()
        code = main(["sweep", str(camp), "--out", str(out), "--scheduler", address, "--no-progress"])
        took = time.monotonic() - start
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert took < 30
    assert len(err) == 2 and err[0].startswith("campaign"), err  # the campaign line, then one error line
    assert err[1].startswith("flexarm sweep: error: --scheduler") and repr(address) in err[1] and what in err[1]
    assert not out.exists()  # refused before the results directory was touched


def test_a_scheduler_without_workers_fails_instead_of_waiting(tmp_path, capsys, monkeypatch):
    """A real Dask scheduler on 127.0.0.1 with no worker: the sweep says so instead of waiting forever."""
    import json
    import subprocess
    import sys

    pytest.importorskip("distributed", reason="dask[distributed] is a test dependency: pip install -e '.[test]'")
    from flexarm.sweep import execute

    monkeypatch.setattr(execute, "_WORKER_WAIT_S", 2.0)
    file = tmp_path / "scheduler.json"
    with (tmp_path / "scheduler.log").open("w") as log:
        proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                 "--port", "0", "--no-dashboard", "--scheduler-file", str(file)], stdout=log,
                                stderr=subprocess.STDOUT)
        try:
            end = time.monotonic() + 60
            while not file.exists():
                assert proc.poll() is None and time.monotonic() < end, "the scheduler did not start"
                time.sleep(0.1)
            address = json.loads(file.read_text())["address"]
            camp = tmp_path / "c.toml"
            camp.write_text(CAMPAIGN)
            code = main(["sweep", str(camp), "--out", str(tmp_path / "out"), "--scheduler", address,
                         "--no-progress"])
        finally:
            proc.terminate()
            proc.wait(timeout=30)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 2 and "has no worker" in err[1] and repr(address) in err[1]


def test_a_server_that_greets_like_dask_and_then_closes_is_one_line(tmp_path, capsys):
    """A complete, well-formed Dask handshake, then the connection closed: the check passes, the Dask client
    fails, and that is one line and exit status 2 too (no traceback, no log of distributed's)."""
    pytest.importorskip("distributed", reason="dask[distributed] is a test dependency: pip install -e '.[test]'")
    camp = tmp_path / "c.toml"
    camp.write_text(CAMPAIGN)
    with raw_server(dask_message(HANDSHAKE), then_close=True) as address:
        code = main(["sweep", str(camp), "--out", str(tmp_path / "out"), "--scheduler", address, "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 2 and err[1].startswith(f"flexarm sweep: error: --scheduler {address!r}: the Dask client "
                                               "could not connect"), err
