"""``flexarm run``: one experiment with one controller; metrics, events, time series and figures."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ParameterError
from ._common import _check_out, _load_apparatus, _make_out, _run_progress, _seed
from .figures import _write_figure5


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="run the disturbance-response or the drop-and-slew experiment in closed loop",
        description="Run one of the paper's experiments (physics.md §9) in closed loop and write "
                    "DIR/metrics.json, DIR/events.json, DIR/timeseries.csv and Figure 6 or 7 as a PNG.")
    p.add_argument("scenario", choices=["disturbance", "drop-and-slew"])
    p.add_argument("--pendulum-hz", type=float, default=None,
                   help="floating frequency of the pendulum payload, Hz (default 1.8)")
    p.add_argument("--payload", choices=["free", "locked", "rigid"], default="free",
                   help="free: released as the scenario says (default); locked: never released; rigid: no pendulum")
    p.add_argument("--controller", choices=["adaptive", "nominal", "oracle", "rls-str", "multiple-model"],
                   default="adaptive",
                   help="adaptive (self-tuning regulator, default), nominal (rigid-payload LQG), oracle (LQG "
                        "designed for the true pendulum), rls-str or multiple-model (the baselines); the names of "
                        "flexarm.controllers")
    p.add_argument("--policy", choices=["latch", "reidentify"], default=None,
                   help="the adaptive controller after its swap: latch (keep the bank controller; default) or "
                        "reidentify (revert to the nominal controller and identify afresh if the pendulum mode "
                        "comes back strongly)")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.add_argument("--seed", type=_seed, default=0,
                   help="seed of the sensor noise, a non-negative integer (default 0)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time, s (default: the scenario's); after the scenario's last event, at most "
                        "3600 s")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default: out/SCENARIO-CONTROLLER, or out/SCENARIO-CONTROLLER-2, -3, ... "
                        "when that exists: the default never overwrites an earlier run); a --out that holds an "
                        "earlier run's metrics.json is refused unless --force")
    p.add_argument("--force", action="store_true", help="overwrite the earlier run in --out")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (it is shown only when stderr is a terminal)")
    p.set_defaults(func=_cmd_run)


def _run_out(args: argparse.Namespace) -> Path:
    """``flexarm run``'s output directory: --out (refused if it holds an earlier run, unless --force), or the
    first of out/SCENARIO-CONTROLLER, out/SCENARIO-CONTROLLER-2, ... that does not exist."""
    if args.out is not None:
        _check_out(args.out)
        if (args.out / "metrics.json").exists() and not args.force:
            raise ParameterError(f"--out {str(args.out)!r} holds an earlier run (metrics.json): give another --out, "
                                 "or --force to overwrite it")
        return args.out
    base = Path("out") / f"{args.scenario}-{args.controller}"
    out, n = base, 2
    while out.exists():
        out, n = base.with_name(f"{base.name}-{n}"), n + 1
    return out


def _write_timeseries_csv(path: Path, signals) -> None:
    """One row per sample; the header names carry the units (suffix _s, _rad, _m, _n_m); the last column is the
    name of the controller in use."""
    names = [n for n in signals.names if n != "active_controller"]
    cols = [signals.names.index(n) for n in names]
    active = signals.active_controller()
    with path.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join([*names, "active_controller"]) + "\n")
        for row, name in zip(signals.data[:, cols], active, strict=True):
            fh.write(",".join(f"{v:.10g}" for v in row) + f",{name}\n")


def _cmd_run(args: argparse.Namespace) -> int:
    import json

    from .. import figures, sim
    from ..controllers import run
    from ..params import Payload

    out = _run_out(args)
    arm = _load_apparatus(args.config)
    if args.payload == "rigid":
        if args.pendulum_hz is not None:
            raise ParameterError("--pendulum-hz does not apply to --payload rigid")
        payload = Payload.rigid()
    else:
        payload = Payload.pendulum(sim.DEFAULT_FLOATING_FREQUENCY_HZ if args.pendulum_hz is None
                                   else args.pendulum_hz)
    controller = args.controller
    if args.policy is not None:
        if args.controller != "adaptive":
            raise ParameterError(f"--policy applies to --controller adaptive only, not {args.controller!r}")
        from ..adapt import RegulatorSettings, SupervisorSettings, policy_named
        from ..controllers import make_controller

        settings = RegulatorSettings(supervisor=SupervisorSettings(policy=policy_named(args.policy)))
        controller = make_controller("adaptive", arm, settings=settings,
                                     slew_duration_s=sim.get_scenario(args.scenario).slew_duration_s)
    show, close = (None, lambda: None) if args.no_progress else _run_progress()
    try:
        result = run(args.scenario, apparatus=arm, payload=payload, controller=controller, seed=args.seed,
                     duration_s=args.duration, payload_locked=args.payload == "locked", progress=show)
    finally:
        close()
    _make_out(out)
    metrics = result.metrics.to_dict()
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    events = [e.to_dict() for e in result.events]
    (out / "events.json").write_text(json.dumps(events, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    _write_timeseries_csv(out / "timeseries.csv", result.signals)
    if result.scenario.figure == "figure7":
        png = figures.figure7(result, out=out / "figure7_drop_and_slew.png")
    else:
        png = figures.figure6(result, out=out / "figure6_disturbance.png")
    written = [png.name]
    fig5 = _write_figure5(result, out)
    if fig5 is not None:
        written.append(fig5.name)
    m = result.metrics.to_dict()

    def fmt(key: str, spec: str, unit: str = "", scale: float = 1.0) -> str:
        v = m.get(key)
        return "—" if v is None else f"{scale * v:{spec}}{unit}"

    f = m["pendulum_frequency_hz"]
    print(f"{m['scenario']} with the {m['controller']} controller, "
          f"{'rigid payload' if f is None else f'pendulum {f:.2f} Hz'}{' (locked)' if m['payload_locked'] else ''}, "
          f"seed {m['seed']}: {m['duration_s']:.1f} s simulated in {m['wall_time_s']:.2f} s")
    swaps = ", ".join(f"{s['time_s']:.2f} s -> {s['identified_frequency_hz']:.3f} Hz" for s in m["swaps"]
                      if s.get("identified_frequency_hz") is not None) or "none"
    print(f"  swaps: {swaps}; detection delay {fmt('detection_delay_s', '.2f', ' s')}, "
          f"frequency error {fmt('frequency_error_pct', '+.2f', ' %')}")
    if m["pendulum_peak_rad"] is not None:
        settling = ("over the top (past ±90°), never settled" if m["pendulum_over_the_top"]
                    else f"10 % settling {fmt('pendulum_settling_time_s', '.2f', ' s')}")
        judged = {True: "controlled", False: "not controlled", None: "too short to judge control"}[m["controlled"]]
        print(f"  pendulum (true angle, not fed back): peak {fmt('pendulum_peak_rad', '.1f', ' deg', 57.29577951)}, "
              f"{settling} after the excitation at {m['excitation_time_s']:.2f} s, decay rate "
              f"{fmt('pendulum_decay_rate_per_s', '.3f', ' /s')}; {judged} (rms "
              f"{fmt('pendulum_late_rms_rad', '.3f', ' rad')} over the last 5 s)"
              + ("" if m["detected"] is None or m["controller"] != "adaptive"
                 else f"; {'a correct swap' if m['detected'] else 'no correct swap'}"))
    print(f"  payload: rms error {fmt('payload_rms_error_m', '.2f', ' mm', 1e3)}, final error "
          f"{fmt('payload_final_error_m', '+.2f', ' mm', 1e3)}"
          + (f", slew-end error {fmt('slew_final_error_m', '+.2f', ' mm', 1e3)}" if m["slew_final_error_m"] is not None
             else "")
          + f"; peak torque {fmt('peak_torque_n_m', '.2f', ' N·m')}")
    print(f"wrote {out / 'metrics.json'}, events.json, timeseries.csv and {', '.join(written)}")
    return 0
