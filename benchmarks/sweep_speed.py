"""Campaign throughput: trials per second against local workers (1, 2), and the Dask path's overhead per trial.

The same 60 trials (12 disturbance cases, 22 s each, x 5 controllers) are run:

- locally with 1 and 2 worker processes (``run_campaign(workers=N)``);
- on a Dask cluster on this machine (``dask scheduler`` and two ``dask worker --nthreads 1`` processes on
  127.0.0.1, started here), through ``run_campaign(scheduler=...)``.

Wall time includes starting the workers and each worker's one-time set-up (payload locus, bank, filters);
"steady" is the rate after the first row arrived. The Dask overhead per trial is (Dask wall − local wall,
both with 2 workers) / trials.

Run: python benchmarks/sweep_speed.py   (about 2 minutes on 2 cores)
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from flexarm import sweep

CAMPAIGN = {"campaign": {"seed": 1, "repeats": 3, "controllers": list(sweep.CONTROLLERS)},
            "scenario": [{"name": "disturbance", "pendulum_hz": [1.4, 1.8, 2.2, 2.5], "duration_s": 22.0}]}


def timed(campaign, out, **kw):
    first = {}

    def progress(done, total, row):
        first.setdefault("t", time.perf_counter())

    start = time.perf_counter()
    run = sweep.run_campaign(campaign, out, progress=progress, **kw)
    wall = time.perf_counter() - start
    steady = (run.n_run - 1) / (time.perf_counter() - first["t"]) if run.n_run > 1 else float("nan")
    assert run.n_failed == 0, [r["error"] for r in run.rows if r["status"] != "ok"][:3]
    return run, wall, steady


def dask_cluster(tmp: Path):
    file = tmp / "scheduler.json"
    log = (tmp / "dask.log").open("w")
    env = {**os.environ, **dict.fromkeys(("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), "1")}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--no-dashboard", "--scheduler-file", str(file)], stdout=log,
                              stderr=subprocess.STDOUT, env=env)]
    while not file.exists():
        time.sleep(0.1)
    for _ in range(2):
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                       str(file), "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard",
                                       "--no-nanny"], stdout=log, stderr=subprocess.STDOUT, env=env))
    address = json.loads(file.read_text())["address"]
    from distributed import Client

    with Client(address) as client:
        client.wait_for_workers(2, timeout=120)
    return address, procs, log


def main() -> None:
    campaign = sweep.parse_campaign(CAMPAIGN)
    n = len(campaign.trials())
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for workers in (1, 2):
            _, wall, steady = timed(campaign, tmp / f"local{workers}", workers=workers)
            rows.append((f"local, {workers} worker{'s' if workers > 1 else ''}", wall, steady))
        address, procs, log = dask_cluster(tmp)
        try:
            _, wall, steady = timed(campaign, tmp / "dask", scheduler=address)
            rows.append(("dask, 2 workers (127.0.0.1)", wall, steady))
        finally:
            for p in procs:
                p.terminate()
            for p in procs:
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            log.close()
    print(f"{n} trials (disturbance test, 22 s simulated, {len(campaign.controllers)} controllers); 2-core machine")
    print(f"{'path':<30} {'wall s':>8} {'trials/s':>9} {'steady trials/s':>16}")
    for name, wall, steady in rows:
        print(f"{name:<30} {wall:8.1f} {n / wall:9.2f} {steady:16.2f}")
    local2, dask2 = rows[1][1], rows[2][1]
    print(f"Dask overhead per trial vs local (2 workers each, set-up included): {1e3 * (dask2 - local2) / n:+.1f} ms; "
          f"steady-state: {1e3 * (1 / rows[2][2] - 1 / rows[1][2]):+.1f} ms")


if __name__ == "__main__":
    main()
