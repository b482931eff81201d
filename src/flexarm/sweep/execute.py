"""Running a campaign: a local process pool or a Dask cluster, rows stored as they arrive, resumable.

``run_campaign(campaign, out)`` expands and checks every trial first (an impossible one stops the
campaign before anything runs), opens the campaign's store ``out/trials.sqlite``
(``flexarm.sweep.store``: it refuses another campaign's directory, reruns any row that fails its
checks and salvages a damaged store), runs the trials not yet stored and commits each row the moment it
arrives: a campaign killed midway loses no finished trial, and its rerun repeats none. ``out/trials.csv``
is rewritten from the store at the end of every run, also one that was interrupted (an export: one line per
trial, its columns ``columns()``: the trial's identity, its parameters ``param_*``, every metric
``flexarm.sim.run`` reports, and ``status`` / ``error`` for a trial that raised; lists are JSON text, empty
cells are None).

Same rows wherever they run: every trial runs on one BLAS thread (``run_trial``, through ``threadpoolctl``),
in this process (``workers=0``), a local worker or a Dask worker, so that on one machine the same campaign and
seed give bit-identical rows whatever the workers (a resumed campaign never mixes rows of two threadings).

Clean ends: the local worker processes ignore SIGINT (the sweep's process ends them), limit BLAS to one
thread each (``threadpoolctl``) and end themselves within a second when the sweep's process is gone (on
Linux the kernel sends them SIGTERM at once, ``PR_SET_PDEATHSIG``; elsewhere a watchdog thread notices the
new parent). An exception or KeyboardInterrupt in the sweep's process terminates the workers before it
propagates.

A Dask scheduler address is checked before any trial is submitted (``check_scheduler``): malformed, closed,
not a Dask scheduler or silent, it fails within about 10 s with a ``CampaignError`` naming the address and
what was wrong.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .campaign import Campaign, CampaignError, Trial
from .store import CampaignStore, as_stored, columns, read_rows
from .trial import run_trial

__all__ = ["CampaignRun", "as_stored", "check_scheduler", "columns", "read_rows", "run_campaign", "worker_pool"]


@dataclass(frozen=True)
class CampaignRun:
    """What ``run_campaign`` did: trials in the campaign, skipped (already stored), run now, failed (rows with
    an error, in total), wall time (s), the rows of the whole campaign (trial order), the CSV export, and what
    the store found on opening (``notices``: rows rejected and rerun, ``campaign.json`` rewritten)."""

    n_trials: int
    n_skipped: int
    n_run: int
    n_failed: int
    wall_time_s: float
    rows: list[dict[str, Any]]
    path: Path
    notices: tuple[str, ...] = ()
    store_path: Path | None = field(default=None)


# -- local worker processes ------------------------------------------------------------------------------------
_PR_SET_PDEATHSIG = 1
_BLAS_LIMIT: list[Any] = []  # keeps the worker's threadpool_limits in force


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(1)


def _worker_init(parent: int) -> None:
    """Initializer of every local worker process: SIGINT ignored (the sweep's process ends the workers), SIGTERM
    ends at once, death with the parent, one BLAS thread (``threadpoolctl``)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the watchdog below does it
            pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), name="flexarm-parent-watch", daemon=True).start()
    from threadpoolctl import threadpool_limits

    # one BLAS thread per worker: the matrices are small, and N workers x N BLAS threads oversubscribe the cores
    _BLAS_LIMIT.append(threadpool_limits(limits=1))


def _end_processes(procs: list[multiprocessing.process.BaseProcess], grace_s: float = 2.0) -> None:
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + grace_s
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
    for p in procs:
        if p.is_alive():
            p.kill()
            p.join(1.0)


@contextlib.contextmanager
def worker_pool(workers: int):
    """A ``ProcessPoolExecutor`` of ``workers`` clean ('spawn') processes that cannot outlive this one.

    Each worker ignores SIGINT, keeps BLAS to one thread (``threadpoolctl``) and ends when this process ends
    (see the module docstring). Leaving the block normally waits for the workers; leaving it by an exception
    (KeyboardInterrupt included) cancels what is queued and terminates the workers at once.

    Yields
    ------
    concurrent.futures.ProcessPoolExecutor
    """
    from concurrent.futures import ProcessPoolExecutor

    before = set(multiprocessing.active_children())
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_worker_init, initargs=(os.getpid(),))
    try:
        yield pool
    except BaseException:
        mine = [p for p in multiprocessing.active_children() if p not in before]
        pool.shutdown(wait=False, cancel_futures=True)
        _end_processes(mine)
        raise
    pool.shutdown(wait=True)


def _local(trials: list[Trial], workers: int) -> Iterable[dict[str, Any]]:
    if workers == 0:
        for t in trials:
            yield run_trial(t)
        return
    from concurrent.futures import as_completed

    with worker_pool(workers) as pool:
        # the workers start at the first submits: with SIGINT ignored meanwhile, they start with it ignored (a
        # Ctrl-C at the terminal reaches the whole process group; this process ends the workers)
        main = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            futures = [pool.submit(run_trial, t) for t in trials]
        finally:
            if main:
                signal.signal(signal.SIGINT, old)
        for fut in as_completed(futures):
            yield fut.result()


# -- Dask ------------------------------------------------------------------------------------------------------
def _parse_scheduler(address: str) -> tuple[str, str, int]:
    where = f"--scheduler {address!r}"
    if not isinstance(address, str) or not address.strip():
        raise CampaignError(f"{where}: a scheduler address is needed, e.g. tcp://127.0.0.1:8786")
    scheme, sep, loc = address.partition("://")
    if not sep:
        scheme, loc = "tcp", address
    if scheme not in ("tcp", "tls"):
        raise CampaignError(f"{where}: malformed address: the scheme must be tcp:// or tls://, got {scheme!r}://")
    if loc.startswith("["):
        host, sep, tail = loc[1:].partition("]")
        port = tail[1:] if sep and tail.startswith(":") else ""
    else:
        host, sep, port = loc.rpartition(":")
        if not sep or ":" in host:
            host, port = loc, ""
    if not host or "/" in host or " " in host:
        raise CampaignError(f"{where}: malformed address: no host name (expected {scheme}://HOST:PORT)")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise CampaignError(f"{where}: malformed address: the port must be a number 1-65535 (expected "
                            f"{scheme}://HOST:PORT), got {port!r}")
    return scheme, host, int(port)


def check_scheduler(address: str, *, timeout_s: float = 5.0) -> str:
    """Check that a Dask scheduler answers at ``address`` before anything is submitted to it.

    A Dask scheduler greets a new connection at once with its handshake (an 8-byte little-endian message
    length, the frame count, each frame's length, the frames: a msgpack map). The check connects
    (``timeout_s``), waits up to ``timeout_s`` for that greeting, reads it whole and checks it (its framing,
    and that its first frame is a msgpack map when msgpack, a dependency of dask.distributed, is installed);
    nothing but the socket is used, so a service that never answers cannot hang it. For ``tls://`` addresses
    only the TCP connection is checked.

    Parameters
    ----------
    address : str
        ``tcp://HOST:PORT`` (the scheme may be left out), or ``tls://HOST:PORT``.
    timeout_s : float
        Limit of the connection and of the wait for the greeting, each, s.

    Returns
    -------
    str
        The address with its scheme (``tcp://HOST:PORT``).

    Raises
    ------
    CampaignError
        Malformed, unresolvable, closed (refused), not answering in time, or answering as something other than
        a Dask scheduler (a greeting cut short, not msgpack); the message names the address and what was wrong.
    """
    scheme, host, port = _parse_scheduler(address)
    where = f"--scheduler {address!r}"
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except socket.gaierror as exc:
        raise CampaignError(f"{where}: cannot resolve the host {host!r} ({exc.strerror})") from None
    except ConnectionRefusedError:
        raise CampaignError(f"{where}: connection refused: no Dask scheduler (nothing) listens on port {port} "
                            f"of {host}") from None
    except TimeoutError:
        raise CampaignError(f"{where}: no connection within {timeout_s:g} s (host down or port filtered)") from None
    except OSError as exc:
        raise CampaignError(f"{where}: cannot connect ({exc.strerror or exc})") from None
    with sock:
        if scheme == "tls":
            return f"{scheme}://{host}:{port}"
        sock.settimeout(timeout_s)
        head, closed = b"", False
        try:
            while len(head) < 16:
                chunk = sock.recv(16 - len(head))
                if not chunk:
                    closed = True
                    break
                head += chunk
        except TimeoutError:
            pass
        except OSError as exc:
            raise CampaignError(f"{where}: the connection failed before a greeting ({exc.strerror or exc})") from None
        if not head:
            if closed:
                raise CampaignError(f"{where}: not a Dask scheduler: it closed the connection without a greeting")
            if _is_http(sock, min(timeout_s, 2.0)):
                raise CampaignError(f"{where}: not a Dask scheduler: an HTTP server answers there")
            raise CampaignError(f"{where}: not a Dask scheduler: it accepted the connection but sent nothing within "
                                f"{timeout_s:g} s (a Dask scheduler greets at once)")
        total, nframes = struct.unpack("<QQ", head) if len(head) == 16 else (0, 0)
        if not (16 <= total < _MAX_GREETING and 1 <= nframes <= 64 and total >= 8 + 8 * nframes):
            raise CampaignError(f"{where}: not a Dask scheduler: it answered {head[:16]!r}")
        body = _receive(sock, total - 8)  # the frame lengths, then the frames
        if len(body) < total - 8:
            raise CampaignError(f"{where}: not a Dask scheduler: it closed the connection (or went silent) in the "
                                f"middle of its greeting, after {16 + len(body)} of {8 + total} bytes")
        lengths = struct.unpack(f"<{nframes}Q", body[:8 * nframes])
        if sum(lengths) != total - 8 - 8 * nframes:
            raise CampaignError(f"{where}: not a Dask scheduler: its greeting's frame lengths {list(lengths)} do not "
                                f"add up to its length ({total - 8 - 8 * nframes} bytes)")
        _check_handshake(where, body[8 * nframes: 8 * nframes + lengths[0]])
    return f"{scheme}://{host}:{port}"


_MAX_GREETING = 1 << 20  # bytes; a Dask handshake is about 70


def _receive(sock: socket.socket, n: int) -> bytes:
    """Up to ``n`` bytes from ``sock``: fewer if it closes or its timeout passes first."""
    data = b""
    try:
        while len(data) < n:
            chunk = sock.recv(min(n - len(data), 65536))
            if not chunk:
                break
            data += chunk
    except OSError:  # TimeoutError included: what arrived is returned
        pass
    return data


def _check_handshake(where: str, frame: bytes) -> None:
    """The first frame of a Dask greeting is a msgpack map (``{'compression': ..., 'python': ..., ...}``)."""
    try:
        import msgpack  # a dependency of dask.distributed
    except ImportError:  # pragma: no cover - without it, only the framing is checked
        return
    try:
        info = msgpack.unpackb(frame, raw=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several types on bytes that are not msgpack
        raise CampaignError(f"{where}: not a Dask scheduler: its greeting is not msgpack ({type(exc).__name__})"
                            ) from None
    if not isinstance(info, dict):
        raise CampaignError(f"{where}: not a Dask scheduler: its greeting is a {type(info).__name__}, not the "
                            "handshake map a Dask scheduler sends")


def _is_http(sock: socket.socket, timeout_s: float) -> bool:
    """Whether a silent service answers an HTTP request (a web server waits for the client to speak first)."""
    try:
        sock.settimeout(timeout_s)
        sock.sendall(b"HEAD / HTTP/1.0\r\n\r\n")
        reply = sock.recv(5)
    except OSError:
        return False
    return reply.startswith(b"HTTP/")


_WORKER_WAIT_S = 30.0  # how long a scheduler without workers is given to get one


def _dask(trials: list[Trial], scheduler: str, key_prefix: str) -> Iterable[dict[str, Any]]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - dask is a test dependency
        raise CampaignError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from exc
    address = check_scheduler(scheduler)
    disabled = logging.root.manager.disable
    logging.disable(logging.CRITICAL)  # a failed connection is the one line below, not distributed's log
    try:
        client = Client(address, timeout=20)
    except Exception as exc:  # OSError, TimeoutError, and what a server that only looks like Dask provokes
        raise CampaignError(f"--scheduler {scheduler!r}: the Dask client could not connect ({type(exc).__name__}: "
                            f"{exc}); is a Dask scheduler of a compatible version running there?") from None
    finally:
        logging.disable(disabled)
    with client:
        try:
            client.wait_for_workers(1, timeout=_WORKER_WAIT_S)
        except TimeoutError:
            raise CampaignError(f"--scheduler {scheduler!r}: the Dask scheduler there has no worker (waited "
                                f"{_WORKER_WAIT_S:g} s); start some with: dask worker {address}") from None
        futures = [client.submit(run_trial, t, key=f"{key_prefix}-{t.trial_id}", pure=False) for t in trials]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.cancel([f for f in futures if not f.done()])


def run_campaign(campaign: Campaign, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
                 limit: int | None = None, retry_errors: bool = False,
                 progress: Callable[[int, int, dict[str, Any]], None] | None = None) -> CampaignRun:
    """Run every trial of ``campaign`` not yet stored in ``out`` and store its row (see the module docstring).

    Parameters
    ----------
    campaign : Campaign
    out : path
        Results directory: ``trials.sqlite`` (the store), ``trials.csv`` (its export), ``campaign.json``.
    workers : int, optional
        Local worker processes (default: the number of CPUs); 0 runs the trials in this process.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:port``): the trials are submitted there instead.
    limit : int, optional
        Run at most this many of the missing trials (in trial order), then stop; >= 0.
    retry_errors : bool
        Run again the trials stored with an error (the new row replaces the old one).
    progress : callable (done, total, row) -> None, optional
        Called after each row is stored; ``done`` counts the rows of the whole campaign.

    Returns
    -------
    CampaignRun

    Raises
    ------
    CampaignError
        An impossible trial, a bad argument, a directory of another campaign, an unusable store or scheduler
        (before any trial runs).
    StoreError
        The store is damaged beyond salvage (before any trial runs), or a row cannot be written (the disk is
        full); the rows stored before stay stored. A damaged store that can be salvaged is not an error: see
        ``flexarm.sweep.store`` and ``notices``.
    """
    start = time.perf_counter()
    trials = campaign.trials()  # raises before anything runs if a case is impossible
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise CampaignError(f"workers must be a non-negative integer, got {workers!r}")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 0):
        raise CampaignError(f"limit must be a non-negative integer, got {limit!r}")
    if scheduler is not None:
        check_scheduler(scheduler)  # before the directory is touched
    store = CampaignStore(out, campaign, trials)
    order = [t.trial_id for t in trials]
    stream = None
    skipped = n_run = 0
    try:
        done = {i for i, r in store.rows.items() if r.get("status") == "ok" or not retry_errors}
        todo = [t for t in trials if t.trial_id not in done]
        skipped = len(trials) - len(todo)
        if limit is not None:
            todo = todo[:limit]
        if todo:
            if scheduler is not None:
                stream = iter(_dask(todo, scheduler, f"flexarm-{campaign.fingerprint[:10]}"))
            else:
                stream = iter(_local(todo, (os.cpu_count() or 1) if workers is None else workers))
            for raw in stream:
                row = store.put(raw)
                n_run += 1
                if progress is not None:
                    progress(skipped + n_run, len(trials), row)
    finally:
        if stream is not None and hasattr(stream, "close"):
            stream.close()  # ends the workers now if we leave early (an exception, KeyboardInterrupt)
        with contextlib.suppress(OSError):
            store.export_csv(order)
        store.close()
    rows = [store.rows[i] for i in order if i in store.rows]
    return CampaignRun(n_trials=len(trials), n_skipped=skipped, n_run=n_run,
                       n_failed=sum(r.get("status") != "ok" for r in rows), wall_time_s=time.perf_counter() - start,
                       rows=rows, path=store.csv_path, notices=tuple(store.notices), store_path=store.path)

