"""Running a campaign: a local process pool or a Dask cluster, rows written as they arrive, resumable.

``run_campaign(campaign, out)`` expands and checks every trial first (an impossible one stops the
campaign before anything runs), skips the trials already in ``out/trials.csv``, runs the rest and
appends each row to ``out/trials.csv`` the moment it arrives (flushed and fsynced: a campaign killed
midway loses no finished trial, and its rerun repeats none). ``out/campaign.json`` records the campaign's
fingerprint: a directory holds one campaign's results, and a different campaign is refused.

The CSV has one line per trial; its columns are fixed for the campaign (``columns``): the trial's identity,
its parameters (``param_*``), every metric ``flexarm.sim.run`` reports, and ``status`` / ``error``
(a trial that raised). Lists (swaps, controllers used) are JSON text; empty cells are None.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .campaign import PARAMETERS, Campaign, CampaignError, Trial
from .trial import run_trial

__all__ = ["CampaignRun", "as_stored", "columns", "read_rows", "run_campaign"]

ID_COLUMNS = ("trial_id", "case", "controller", "scenario", "campaign_seed", "spawn_key", "status", "error",
              "trial_wall_s")
METRIC_COLUMNS = (
    "pendulum_frequency_hz", "payload", "payload_locked", "pendulum_length_m", "duration_s", "excitation_time_s",
    "swaps", "n_swaps", "swaps_before_excitation", "detection_delay_s", "swap_delay_s", "identified_frequency_hz",
    "frequency_error_pct", "pendulum_peak_rad", "pendulum_settling_time_s", "pendulum_decay_rate_per_s",
    "pendulum_decay_from_s", "pendulum_envelope_floor_rad", "pendulum_final_rms_rad", "payload_rms_error_m",
    "payload_max_error_m", "payload_final_error_m", "slew_final_error_m", "slew_time_to_1cm_s", "slew_overshoot_m",
    "peak_torque_n_m", "torque_rms_n_m", "saturated_fraction", "max_deflection_m", "vision_lost_samples",
    "controllers_used", "final_controller", "wall_time_s", "setup_time_s", "real_time_factor",
)
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_TEXT = {"trial_id", "controller", "scenario", "status", "error", "param_payload", "payload", "final_controller"}


def columns() -> list[str]:
    """The CSV columns: identity, ``param_*`` for every parameter, the metrics, and ``other_metrics`` (JSON of
    any metric not listed, should ``flexarm.sim`` add one)."""
    return [*ID_COLUMNS, *(f"param_{k}" for k in PARAMETERS), *METRIC_COLUMNS, "other_metrics"]


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    if isinstance(value, float) and not math.isfinite(value):
        return json.dumps(None)
    return json.dumps(value)


def _encode(row: dict[str, Any], cols: list[str]) -> str:
    known = set(cols)
    extra = {k: v for k, v in row.items() if k not in known}
    cells = [_cell(row.get(c)) for c in cols[:-1]] + [_cell(extra) if extra else ""]
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(cells)
    return buf.getvalue()


def _decode(name: str, text: str) -> Any:
    if text == "":
        return None
    if name in _TEXT:
        return text
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def as_stored(row: dict[str, Any]) -> dict[str, Any]:
    """The row as it reads back from ``trials.csv`` (NaN as None, tuples as lists)."""
    cols = columns()
    cells = next(csv.reader(io.StringIO(_encode(row, cols))))
    back = {h: _decode(h, c) for h, c in zip(cols, cells, strict=True)}
    extra = back.pop("other_metrics", None)
    if isinstance(extra, dict):
        back.update(extra)
    return back


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The complete rows of a ``trials.csv`` (a line cut short by a kill is ignored), values decoded."""
    path = Path(path)
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        return []
    rows = []
    for cells in reader:
        if len(cells) != len(header):
            continue
        row = {h: _decode(h, c) for h, c in zip(header, cells, strict=True)}
        extra = row.pop("other_metrics", None)
        if isinstance(extra, dict):
            row.update(extra)
        rows.append(row)
    return rows


class _Store:
    """``trials.csv`` opened for appending, with the rows already there."""

    def __init__(self, out: Path, campaign: Campaign) -> None:
        out.mkdir(parents=True, exist_ok=True)
        meta = out / "campaign.json"
        info = {"name": campaign.name, "fingerprint": campaign.fingerprint, "seed": campaign.seed,
                "source": campaign.source, "controllers": list(campaign.controllers),
                "scenarios": list(campaign.scenarios)}
        if meta.exists():
            old = json.loads(meta.read_text(encoding="utf-8"))
            if old.get("fingerprint") != campaign.fingerprint:
                raise CampaignError(f"{out} holds the results of another campaign ({old.get('name')!r}, fingerprint "
                                    f"{str(old.get('fingerprint'))[:12]}); use a new --out directory")
        else:
            meta.write_text(json.dumps(info, indent=1) + "\n", encoding="utf-8")
        self.path = out / "trials.csv"
        self.cols = columns()
        if self.path.exists():
            raw = self.path.read_bytes()
            if raw and not raw.endswith(b"\n"):  # a line cut short by a kill: drop it
                with self.path.open("r+b") as fh:
                    fh.truncate(raw.rfind(b"\n") + 1)
            with self.path.open(encoding="utf-8") as fh:
                header = next(csv.reader(fh), None)
            if header is not None and header != self.cols:
                raise CampaignError(f"{self.path} has other columns than this version of flexarm writes")
        self.rows = read_rows(self.path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._fh = self.path.open("a", encoding="utf-8", newline="")
        if new:
            self._write(",".join(self.cols) + "\n")

    def _write(self, text: str) -> None:
        self._fh.write(text)
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def append(self, row: dict[str, Any]) -> dict[str, Any]:
        """Write the row; return it as it reads back from the file (so that every row has one form)."""
        self._write(_encode(row, self.cols))
        back = as_stored(row)
        self.rows.append(back)
        return back

    def close(self) -> None:
        self._fh.close()


@dataclass(frozen=True)
class CampaignRun:
    """What ``run_campaign`` did: trials in the campaign, skipped (already done), run now, failed (rows with
    an error, in total), wall time (s), the rows of the whole campaign, and where they are."""

    n_trials: int
    n_skipped: int
    n_run: int
    n_failed: int
    wall_time_s: float
    rows: list[dict[str, Any]]
    path: Path


def _local(trials: list[Trial], workers: int) -> Iterable[dict[str, Any]]:
    if workers == 0:
        for t in trials:
            yield run_trial(t)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # 'spawn': workers start clean (no inherited threads or locks); each builds its design parts once. One BLAS
    # thread per worker (the matrices are small; N workers x N BLAS threads would oversubscribe the cores).
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update({k: "1" for k in _THREAD_VARS if k not in os.environ})
    try:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        futures = [pool.submit(run_trial, t) for t in trials]  # the workers start here, with that environment
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
    with pool:
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            for fut in futures:
                fut.cancel()


def _dask(trials: list[Trial], scheduler: str, key_prefix: str) -> Iterable[dict[str, Any]]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - dask is a test dependency
        raise CampaignError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from exc
    with Client(scheduler, timeout=30) as client:
        futures = [client.submit(run_trial, t, key=f"{key_prefix}-{t.trial_id}", pure=False) for t in trials]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.cancel([f for f in futures if not f.done()])


def run_campaign(campaign: Campaign, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
                 limit: int | None = None, retry_errors: bool = False,
                 progress: Callable[[int, int, dict[str, Any]], None] | None = None) -> CampaignRun:
    """Run every trial of ``campaign`` not yet in ``out`` and write its rows (see the module docstring).

    Parameters
    ----------
    campaign : Campaign
    out : path
        Results directory: ``trials.csv``, ``campaign.json``.
    workers : int, optional
        Local worker processes (default: the number of CPUs); 0 runs the trials in this process.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:port``): the trials are submitted there instead.
    limit : int, optional
        Run at most this many of the missing trials (in trial order), then stop.
    retry_errors : bool
        Run again the trials recorded with an error (their old rows stay; the newest row counts).
    progress : callable (done, total, row) -> None, optional
        Called after each row is written; ``done`` counts the rows of the whole campaign.

    Returns
    -------
    CampaignRun
    """
    start = time.perf_counter()
    trials = campaign.trials()  # raises before anything runs if a case is impossible
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise CampaignError(f"workers must be a non-negative integer, got {workers!r}")
    store = _Store(Path(out), campaign)
    try:
        done = {r["trial_id"] for r in store.rows if r.get("status") == "ok" or not retry_errors}
        todo = [t for t in trials if t.trial_id not in done]
        skipped = len(trials) - len(todo)
        if limit is not None:
            todo = todo[: max(0, int(limit))]
        if scheduler is not None:
            stream = _dask(todo, scheduler, f"flexarm-{campaign.fingerprint[:10]}")
        else:
            stream = _local(todo, (os.cpu_count() or 1) if workers is None else workers)
        n_run = 0
        for raw in stream:
            row = store.append(raw)
            n_run += 1
            if progress is not None:
                progress(skipped + n_run, len(trials), row)
    finally:
        store.close()
    latest: dict[str, dict[str, Any]] = {}
    for r in store.rows:
        latest[r["trial_id"]] = r
    order = {t.trial_id: i for i, t in enumerate(trials)}
    rows = sorted((r for r in latest.values() if r["trial_id"] in order), key=lambda r: order[r["trial_id"]])
    return CampaignRun(n_trials=len(trials), n_skipped=skipped, n_run=n_run,
                       n_failed=sum(r.get("status") != "ok" for r in rows), wall_time_s=time.perf_counter() - start,
                       rows=rows, path=store.path)


def progress_bar(width: int = 30, stream=sys.stderr) -> Callable[[int, int, dict[str, Any]], None]:
    """A text progress bar for ``run_campaign`` (done / total, failures, rate)."""
    state = {"start": time.perf_counter(), "failed": 0, "first": None}

    def show(done: int, total: int, row: dict[str, Any]) -> None:
        if state["first"] is None:
            state["first"] = done - 1
        state["failed"] += row.get("status") != "ok"
        frac = done / total if total else 1.0
        filled = round(frac * width)
        elapsed = time.perf_counter() - state["start"]
        rate = (done - state["first"]) / elapsed if elapsed > 0 else 0.0
        stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} trials, {state['failed']} failed, "
                     f"{rate:.1f}/s ")
        if done >= total:
            stream.write("\n")
        stream.flush()

    return show
