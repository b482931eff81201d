"""``flexarm sweep``: a Monte Carlo campaign."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._common import _check_out, _count, _nl, _on_signal, _sweep_progress, _Terminated


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep", help="run a Monte Carlo campaign (local processes or a Dask cluster) and write its report",
        description="Expand a campaign file (flexarm.sweep.campaign) into trials, run the ones not yet in DIR on "
                    "local worker processes (default) or on the Dask distributed scheduler at --scheduler, commit "
                    "each row to the campaign's store DIR/trials.sqlite as it arrives, then export DIR/trials.csv "
                    "and write DIR/summary.json, DIR/report.png and DIR/report.html. Rerunning with the same DIR "
                    "skips the finished trials; a directory of another campaign is refused, and a stored row that "
                    "fails its checks (edited, from another campaign, damaged) is reported and run again; a "
                    "damaged store is salvaged into a new one and kept aside as trials.sqlite.damaged-TIME.",
        epilog="Exit status: 0 done; 1 done, but some trials failed (their rows have status 'error'; named on "
               "stderr); 2 bad input, an unusable --out (a store damaged beyond salvage, a full disk) or "
               "--scheduler (one line on stderr); 130 "
               "interrupted (SIGINT, Ctrl-C); 143 / 129 terminated (SIGTERM / SIGHUP). The worker processes end "
               "with the sweep; the finished trials stay stored, and the same command resumes.")
    p.add_argument("campaign", type=Path, help="campaign TOML file")
    p.add_argument("--out", type=Path, required=True, help="results directory")
    p.add_argument("--workers", type=_count, default=None,
                   help="local worker processes (default: the number of CPUs; 0: in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask distributed scheduler address, e.g. tcp://127.0.0.1:8786 (needs dask[distributed])")
    p.add_argument("--limit", type=_count, default=None, metavar="N", help="run at most N of the missing trials")
    p.add_argument("--retry-errors", action="store_true", help="run again the trials recorded with an error")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (it is shown only when stderr is a terminal)")
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args: argparse.Namespace) -> int:
    import signal
    import threading

    from .. import sweep

    _check_out(args.out)
    campaign = sweep.load_campaign(args.campaign)
    trials = campaign.trials()  # an impossible trial stops here, before anything runs
    where = f"the Dask scheduler at {args.scheduler}" if args.scheduler else "local processes"
    print(f"campaign {campaign.name!r}: {len(trials)} trials ({len(trials) // len(campaign.controllers)} cases x "
          f"{len(campaign.controllers)} controllers) on {where}", file=sys.stderr)
    main_thread = threading.current_thread() is threading.main_thread()
    caught = [signal.SIGTERM, *([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])]
    old = {sig: signal.signal(sig, _on_signal) for sig in caught} if main_thread else {}
    show, close = (None, lambda: None) if args.no_progress else _sweep_progress()
    try:
        done = sweep.run_campaign(campaign, args.out, workers=args.workers, scheduler=args.scheduler,
                                  limit=args.limit, retry_errors=args.retry_errors, progress=show)
    except KeyboardInterrupt as exc:
        close()
        term = exc.signum if isinstance(exc, _Terminated) else None
        why = f"terminated ({signal.Signals(term).name})" if term else "interrupted"
        print(f"{_nl()}flexarm sweep: {why}; the finished trials are stored in {args.out}: run the same command "
              "again to resume", file=sys.stderr)
        return 128 + term if term else 130
    finally:
        close()
        for sig, handler in old.items():
            signal.signal(sig, handler)
    for notice in done.notices:
        print(f"flexarm sweep: {notice}", file=sys.stderr)
    try:
        summary = sweep.write_report(done.rows, args.out, title=campaign.name)
    except OSError as exc:  # a full disk: say where, and that the rows are safe
        print(f"flexarm sweep: error: cannot write the report in {args.out}: {exc.strerror or exc}; the "
              f"{len(done.rows)} stored trials are safe in {done.store_path}: free some space and run the same "
              "command again (it writes the report)", file=sys.stderr)
        return 2
    if summary["bad_cells"]["count"]:
        print(f"flexarm sweep: {summary['bad_cells']['count']} cell(s) that should hold a number did not; read as "
              "missing (see summary.json, bad_cells)", file=sys.stderr)
    print(f"{done.n_run} trials run, {done.n_skipped} already done, {done.n_failed} failed, "
          f"in {done.wall_time_s:.1f} s")
    print(sweep.format_table(summary["table"]))
    print(f"wrote {done.store_path}, {done.path}, {args.out / 'summary.json'}, {args.out / 'report.png'}, "
          f"{args.out / 'report.html'}")
    failed = [r for r in done.rows if r.get("status") != "ok"]
    if failed:
        print(f"flexarm sweep: {len(failed)} of {done.n_trials} trials failed (status 'error' in {done.path}; the "
              f"first, {failed[0]['trial_id']}: {failed[0].get('error')}); fix the cause and rerun them with "
              "--retry-errors", file=sys.stderr)
        return 1
    return 0
