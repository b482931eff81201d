"""A Monte Carlo campaign on a Dask cluster: a LocalCluster on 127.0.0.1, or the scheduler of your own.

The campaign (written here as the dictionary of a campaign file, ``flexarm.sweep.parse_campaign``): the
disturbance test with the pendulum free or locked, payload frequencies across the paper's range, ±10 %
model errors, the adaptive and nominal controllers (and the oracle in the full run). The trials are
submitted to the cluster (``flexarm.sweep.run_campaign(..., scheduler=address)``, what ``flexarm sweep
CAMPAIGN.toml --scheduler ADDRESS`` does) and the report is written beside the rows.

    python examples/dask_campaign.py [--quick] [--out DIR] [--scheduler tcp://HOST:PORT]

Without ``--scheduler`` a ``distributed.LocalCluster`` of 2 worker processes (1 thread each) is started on
127.0.0.1 and closed at the end. ``--quick``: 4 trials of 12 s (2 frequencies × free/locked × adaptive) instead
of 60. The results are resumable: run it again with the same DIR and only missing trials run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flexarm import sweep


def campaign(quick: bool) -> dict:
    scenario = {"name": "disturbance", "payload": ["free", "locked"],
                "pad_mass_error": {"uniform": [-0.1, 0.1]}, "beam_stiffness_error": {"uniform": [-0.05, 0.05]},
                "hub_inertia_error": {"uniform": [-0.1, 0.1]}}
    if quick:
        scenario.update(pendulum_hz=[1.8, 2.4], duration_s=12.0)
        return {"campaign": {"name": "dask-example-quick", "seed": 3, "repeats": 1, "controllers": ["adaptive"]},
                "scenario": [scenario]}
    scenario.update(pendulum_hz=[1.3, 1.6, 1.9, 2.2, 2.5], duration_s=20.0)
    return {"campaign": {"name": "dask-example", "seed": 3, "repeats": 2,
                         "controllers": ["adaptive", "nominal", "oracle"]}, "scenario": [scenario]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="4 short trials (for the tests)")
    parser.add_argument("--out", type=Path, default=None, help="results directory (default out/examples/<name>)")
    parser.add_argument("--scheduler", default=None, help="address of a running Dask scheduler")
    args = parser.parse_args(argv)
    spec = campaign(args.quick)
    out = args.out or Path("out/examples") / spec["campaign"]["name"]
    camp = sweep.parse_campaign(spec)
    if args.scheduler is not None:
        done = sweep.run_campaign(camp, out, scheduler=args.scheduler)
    else:
        from distributed import LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                          processes=True) as cluster:
            print(f"LocalCluster at {cluster.scheduler_address}: {len(cluster.workers)} workers")
            done = sweep.run_campaign(camp, out, scheduler=cluster.scheduler_address)
    summary = sweep.write_report(done.rows, out, title=camp.name)
    print(f"{done.n_run} trials run ({done.n_skipped} already done, {done.n_failed} failed) in "
          f"{done.wall_time_s:.1f} s -> {done.path}")
    print(sweep.format_table(summary["table"]))
    return 0 if done.n_failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
