"""The ``flexarm`` command line: parse, call the library, write files."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from .errors import FlexarmError


def _add_figures(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("figures", help="reproduce the paper's figures (2, 4, 5, 6, 7) as PNG files",
                       description="Write the paper's figures as PNG files into --out: 2 (pendulum open-loop "
                                   "response), 4 (payload locus and critical region), 5 (identified eigenvalues "
                                   "during the disturbance test), 6 (disturbance response), 7 (drop and slew), "
                                   "with the adaptive controller and seed 0.")
    p.add_argument("--out", type=Path, default=Path("figures"), help="output directory (default: ./figures)")
    p.add_argument("--only", action="append", choices=["2", "4", "5", "6", "7"], default=None,
                   help="write only this figure (repeatable); default: all that exist")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.set_defaults(func=_cmd_figures)


def _load_apparatus(path: Path | None):
    from .params import Apparatus

    return Apparatus.reference() if path is None else Apparatus.from_toml(path)


def _cmd_figures(args: argparse.Namespace) -> int:
    from . import figures

    arm = _load_apparatus(args.config)
    wanted = args.only or ["2", "4", "5", "6", "7"]
    args.out.mkdir(parents=True, exist_ok=True)
    for name in wanted:
        if name == "2":
            path = figures.figure2(arm, out=args.out / "figure2_pendulum_open_loop.png")
            print(f"wrote {path}")
        elif name == "4":
            from .adapt import payload_locus

            path = figures.figure4(payload_locus(arm), out=args.out / "figure4_locus.png")
            print(f"wrote {path}")
    runs = {}
    for name, scenario in (("6", "disturbance"), ("7", "drop-and-slew")):
        if name in wanted or ("5" in wanted and scenario == "disturbance"):
            from . import sim

            runs[scenario] = sim.run(scenario, apparatus=arm, controller="adaptive", seed=0)
    if "6" in wanted:
        print(f"wrote {figures.figure6(runs['disturbance'], out=args.out / 'figure6_disturbance.png')}")
    if "7" in wanted:
        print(f"wrote {figures.figure7(runs['drop-and-slew'], out=args.out / 'figure7_drop_and_slew.png')}")
    if "5" in wanted:
        print(f"wrote {_write_figure5(runs['disturbance'], args.out)}")
    return 0


def _write_figure5(result, out: Path) -> Path | None:
    """Figure 5 of an adaptive run (the regulator's identifications), or None for another controller."""
    from . import figures

    reg = result.controller_object
    if not (hasattr(reg, "history") and hasattr(reg, "locus")):
        return None
    return figures.figure5(reg.history, reg.locus.region, events=result.events,
                           out=out / "figure5_identification.png",
                           snr_threshold=min(d.min_snr for d in reg.settings.detectors),
                           title=f"Figure 5: eigenvalues identified during {result.scenario.name} "
                                 f"({len(reg.history)} fits)")


def _add_locus(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "locus", help="Figure 4: closed-loop roots against payload frequency, and the critical region",
        description="Sweep the payload floating frequency under the nominal (rigid-payload) LQG, track the "
                    "payload branch, derive the critical region from it and write DIR/locus.json and "
                    "DIR/figure4_locus.png.")
    p.add_argument("--out", type=Path, default=Path("out/locus"), help="output directory (default: out/locus)")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.add_argument("--step-hz", type=float, default=0.05, help="frequency step of the sweep (default 0.05 Hz)")
    p.set_defaults(func=_cmd_locus)


def _cmd_locus(args: argparse.Namespace) -> int:
    import numpy as np

    from . import figures
    from .adapt import payload_locus
    from .errors import ParameterError

    if not 0 < args.step_hz <= 0.65:
        raise ParameterError(f"--step-hz must be in (0, 0.65], got {args.step_hz!r}")
    arm = _load_apparatus(args.config)
    grid = np.round(np.arange(1.2, 2.5 + 1e-9, args.step_hz), 10)
    if grid[-1] < 2.5 - 1e-9:
        grid = np.append(grid, 2.5)
    locus = payload_locus(arm, frequencies_hz=grid)
    args.out.mkdir(parents=True, exist_ok=True)
    json_path = locus.to_json(args.out / "locus.json")
    png = figures.figure4(locus, out=args.out / "figure4_locus.png")
    r = locus.region
    print(f"critical region: {r.f_lo_hz:.3f}-{r.f_hi_hz:.3f} Hz, zeta {r.zeta_lo:+.3f} to {r.zeta_hi:+.3f}; "
          f"clear of nominal poles (incl. +-10% errors): {locus.region_clear}")
    print(f"{'f_float Hz':>10} {'length cm':>10} {'s_crit':>22} {'f_d Hz':>8} {'zeta':>7}")
    for f, length, s in zip(locus.frequencies_hz, locus.lengths_m, locus.critical_poles, strict=True):
        print(f"{f:10.2f} {length * 100:10.2f} {s.real:+10.4f}{s.imag:+10.4f}j {s.imag / 2 / np.pi:8.4f} "
              f"{-s.real / abs(s):7.4f}")
    print(f"wrote {json_path} and {png}")
    return 0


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
    p.add_argument("--controller", choices=["adaptive", "nominal", "oracle"], default="adaptive",
                   help="adaptive (self-tuning regulator, default), nominal (rigid-payload LQG) or oracle (LQG "
                        "designed for the true pendulum)")
    p.add_argument("--policy", choices=["latch", "reidentify"], default=None,
                   help="the adaptive controller after its swap: latch (keep the bank controller; default) or "
                        "reidentify (revert to the nominal controller and identify afresh if the pendulum mode "
                        "comes back strongly)")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    p.add_argument("--duration", type=float, default=None, help="simulated time, s (default: the scenario's)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default: out/SCENARIO-CONTROLLER)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=_cmd_run)


def _progress_bar(width: int = 30):
    state = {"shown": -1}

    def show(t: float, duration: float) -> None:
        frac = min(1.0, t / duration) if duration > 0 else 1.0
        filled = round(frac * width)
        if filled == state["shown"] and frac < 1.0:
            return
        state["shown"] = filled
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {100 * frac:5.1f} %  {t:6.2f} / "
                         f"{duration:.2f} s")
        if frac >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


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

    from . import figures, sim
    from .params import Payload

    arm = _load_apparatus(args.config)
    if args.payload == "rigid":
        if args.pendulum_hz is not None:
            from .errors import ParameterError

            raise ParameterError("--pendulum-hz does not apply to --payload rigid")
        payload = Payload.rigid()
    else:
        payload = Payload.pendulum(sim.DEFAULT_FLOATING_FREQUENCY_HZ if args.pendulum_hz is None
                                   else args.pendulum_hz)
    controller = args.controller
    if args.policy is not None:
        if args.controller != "adaptive":
            from .errors import ParameterError

            raise ParameterError(f"--policy applies to --controller adaptive only, not {args.controller!r}")
        from .adapt import RegulatorSettings, SelfTuningRegulator

        controller = SelfTuningRegulator(arm, settings=RegulatorSettings(policy=args.policy),
                                         slew_duration_s=sim.get_scenario(args.scenario).slew_duration_s)
    out = args.out if args.out is not None else Path("out") / f"{args.scenario}-{args.controller}"
    result = sim.run(args.scenario, apparatus=arm, payload=payload, controller=controller, seed=args.seed,
                     duration_s=args.duration, payload_locked=args.payload == "locked",
                     progress=None if args.no_progress else _progress_bar())
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(result.metrics, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    (out / "events.json").write_text(json.dumps(result.events, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    _write_timeseries_csv(out / "timeseries.csv", result.signals)
    if result.scenario.figure == "figure7":
        png = figures.figure7(result, out=out / "figure7_drop_and_slew.png")
    else:
        png = figures.figure6(result, out=out / "figure6_disturbance.png")
    written = [png.name]
    fig5 = _write_figure5(result, out)
    if fig5 is not None:
        written.append(fig5.name)
    m = result.metrics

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
        print(f"  pendulum (true angle, not fed back): peak {fmt('pendulum_peak_rad', '.1f', ' deg', 57.29577951)}, "
              f"10 % settling {fmt('pendulum_settling_time_s', '.2f', ' s')} after the excitation at "
              f"{m['excitation_time_s']:.2f} s, decay rate {fmt('pendulum_decay_rate_per_s', '.3f', ' /s')}")
    print(f"  payload: rms error {fmt('payload_rms_error_m', '.2f', ' mm', 1e3)}, final error "
          f"{fmt('payload_final_error_m', '+.2f', ' mm', 1e3)}"
          + (f", slew-end error {fmt('slew_final_error_m', '+.2f', ' mm', 1e3)}" if m["slew_final_error_m"] is not None
             else "")
          + f"; peak torque {fmt('peak_torque_n_m', '.2f', ' N·m')}")
    print(f"wrote {out / 'metrics.json'}, events.json, timeseries.csv and {', '.join(written)}")
    return 0


def _add_identify(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "identify", help="ESPRIT modal identification of your own measured data (CSV, NPZ or MAT)",
        description="Identify the eigenvalues (frequency, damping) of a linear system from measured data with "
                    "ESPRIT (the paper's Appendix A) and print a table of modes with the noise floor and each "
                    "mode's SNR. Columns are numbered from 1 over the whole file, or named (CSV header, NPZ/MAT "
                    "variable). A time column (named t, time, time_s, ... or a first column in equal steps) gives "
                    "the sample time and is not a signal.")
    p.add_argument("file", type=Path, help="data file: .csv/.txt/.dat (numbers, optional header), .npz or .mat")
    p.add_argument("--dt", type=float, default=None,
                   help="sample time in seconds (default: from the file's time column; an error if both are "
                        "given and disagree, or if neither is)")
    p.add_argument("--inputs", default=None, metavar="COLS",
                   help="input columns, e.g. '1' or '1-2' or 'u' (default: none, output-only)")
    p.add_argument("--outputs", default=None, metavar="COLS",
                   help="output columns (default: every column that is not an input or the time)")
    p.add_argument("--block-rows", type=int, default=20, metavar="M", help="block rows of the Hankel matrices "
                   "(default: 20)")
    p.add_argument("--order", type=int, default=None, metavar="N", help="model order (default: automatic)")
    p.add_argument("--order-rule", choices=["stable", "gap"], default="stable",
                   help="automatic order: 'stable' keeps every stable mode above the noise floor (default), "
                        "'gap' the last large singular-value drop (the earlier rule)")
    p.add_argument("--max-order", type=int, default=None, metavar="N",
                   help="highest order of the stabilisation diagram (default: the chosen order + 10)")
    p.add_argument("--solver", choices=["tls", "ls"], default="tls", help="shift-equation solver (default: tls)")
    p.add_argument("--center", action="store_true", help="subtract each column's mean first")
    p.add_argument("--json", type=Path, default=None, metavar="OUT.json",
                   help="write the fit, its mode shapes and their MAC with the model of order n + 2, and the "
                        "stabilisation diagram as JSON")
    p.add_argument("--plot", action="append", default=None, metavar="KIND[=OUT.png]",
                   help="draw a figure: 'poles' (singular values and s-plane poles) or 'stabilisation' (the "
                        "stabilisation diagram), written to FILE_poles.png / FILE_stabilisation.png in the "
                        "current folder unless '=OUT.png' follows; a bare OUT.png draws the poles; repeatable")
    p.set_defaults(func=_cmd_identify)


def _identify_plots(specs: list[str] | None, stem: str) -> list[tuple[str, Path]]:
    """(kind, path) for each --plot value: KIND, KIND=OUT.png or OUT.png (the poles figure)."""
    from .errors import ParameterError

    plots = []
    for spec in specs or []:
        kind, _, path = spec.partition("=")
        if not path and kind.lower().endswith(".png"):
            kind, path = "poles", kind
        if kind not in ("poles", "stabilisation"):
            raise ParameterError(f"--plot: expected 'poles', 'stabilisation', KIND=OUT.png or OUT.png, got {spec!r}")
        plots.append((kind, Path(path) if path else Path(f"{stem}_{kind}.png")))
    return plots


def _identify_dt(args: argparse.Namespace, data) -> float:
    """The sample time: --dt, or the file's time column; both must agree (0.1 %)."""
    from .errors import DataError, ParameterError

    if data.dt is None:
        if args.dt is None:
            raise ParameterError(f"--dt: {data.path.name} has no time column; give the sample time with --dt")
        return args.dt
    if args.dt is not None and not abs(args.dt - data.dt) <= 1e-3 * data.dt:
        raise DataError(f"--dt {args.dt:g} s disagrees with the time column {data.time_name!r} of "
                        f"{data.path.name} (steps of {data.dt:.6g} s); drop --dt or fix the file")
    return data.dt if args.dt is None else args.dt


def _cmd_identify(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from .errors import DataError
    from .ident import esprit, load_data, stabilisation_diagram

    data = load_data(args.file, inputs=args.inputs, outputs=args.outputs)
    dt = _identify_dt(args, data)
    plots = _identify_plots(args.plot, data.path.stem)
    y, u = data.y, data.u
    if args.center:
        y = y - y.mean(axis=0)
        u = None if u is None else u - u.mean(axis=0)

    def names(items: tuple[str, ...]) -> str:
        return ", ".join(items) if len(items) <= 4 else f"{items[0]}, {items[1]}, ..., {items[-1]}"

    options = {"dt": dt, "block_rows": args.block_rows, "solver": args.solver, "order_rule": args.order_rule}
    where = (f"{data.path.name}, outputs [{names(data.output_names)}]"
             + (f" of variable(s) {', '.join(data.variables)}" if data.variables else ""))
    try:
        fit = esprit(y, u, order="auto" if args.order is None else args.order, **options)
        diagram = None
        if args.json is not None or any(kind == "stabilisation" for kind, _ in plots):
            diagram = stabilisation_diagram(y, u, order="auto" if args.order is None else args.order,
                                            max_order=args.max_order, **options)
    except DataError as exc:
        raise DataError(f"{where} ({data.n_samples} samples): {exc}") from None
    n_in = 0 if u is None else u.shape[1]
    source = f" from variable(s) {', '.join(data.variables)}" if data.variables else ""
    dt_from = (f"from the time column {data.time_name!r}" if args.dt is None
               else "given" + (f", = the time column {data.time_name!r}" if data.time is not None else ""))
    print(f"{data.path.name}: {data.n_samples} samples{source}, {n_in} input(s) [{names(data.input_names) or '-'}],"
          f" {y.shape[1]} output(s) [{names(data.output_names)}], dt = {dt:g} s ({dt_from})")
    how = "forced" if args.order is not None else f"automatic, '{fit.order_rule}' rule"
    print(f"order {fit.order} ({how}; {fit.n_significant} singular value(s) above the noise floor "
          f"{fit.noise_floor:.4g}), {fit.block_rows} block rows, {fit.solver.upper()}, input rank {fit.input_rank}")
    sv = fit.singular_values
    if fit.order and sv[fit.order - 1] < 2.0 * fit.noise_floor:
        print(f"warning: the order sits at the noise floor (sigma_{fit.order} = {sv[fit.order - 1]:.4g} is within 2x "
              f"of the floor {fit.noise_floor:.4g}): the last modes may be noise; check the stabilisation "
              f"diagram (--plot stabilisation), more data or fewer block rows")
    if fit.n_modes == 0:
        print("no mode rises above the noise")
    else:
        print(f"{'mode':>4}  {'freq (Hz)':>12}  {'f/fs':>9}  {'damping (%)':>11}  {'SNR':>8}  {'stable':>6}  "
              f"{'confident':>9}  note")
        for i in range(fit.n_modes):
            note = ("near Nyquist" if fit.near_nyquist[i] else "") or ("real pole" if fit.z[i].imag == 0 else "")
            print(f"{i + 1:>4}  {fit.frequency_hz[i]:>12.6g}  {fit.frequency_hz[i] * dt:>9.5f}  "
                  f"{100 * fit.damping[i]:>11.3f}  {fit.snr[i]:>8.3g}  {'yes' if fit.stable[i] else 'no':>6}  "
                  f"{'yes' if fit.confident[i] else 'no':>9}  {note}")
        print("SNR: the mode's share of Y U-perp over the noise floor (below 1: not distinguishable from noise)")
    if args.json is not None:
        report = {"file": str(data.path), "n_samples": data.n_samples, "inputs": list(data.input_names),
                  "outputs": list(data.output_names), "variables": list(data.variables),
                  "time_column": data.time_name, "dt_source": "time column" if args.dt is None else "--dt",
                  "centered": bool(args.center), **fit.to_dict()}
        if diagram is not None and fit.order <= diagram.orders[-1]:
            row = fit.order - 1
            for mode in report["modes"]:
                j = int(np.nanargmin(np.abs(diagram.frequency_hz[row] - mode["frequency_hz"])))
                mac = diagram.mac_next[row, j]
                mode["mac_next_order"] = None if np.isnan(mac) else float(mac)
                mode["stable_shape"] = bool(diagram.stable_shape[row, j])
        if diagram is not None:
            report["stabilisation"] = diagram.to_dict()
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.json}")
    for kind, out in plots:
        if kind == "poles":
            from .figures.identification import identification_figure

            print(f"wrote {identification_figure(fit, out, title=f'{data.path.name}: ESPRIT, order {fit.order}')}")
        else:
            from .figures.identification import stabilisation_figure

            print(f"wrote {stabilisation_figure(diagram, out, title=f'{data.path.name}: stabilisation diagram')}")
    return 0


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep", help="run a Monte Carlo campaign (local processes or a Dask cluster) and write its report",
        description="Expand a campaign file (flexarm.sweep.campaign) into trials, run the ones not yet in DIR on "
                    "local worker processes (default) or on the Dask distributed scheduler at --scheduler, append "
                    "each row to DIR/trials.csv as it arrives, then write DIR/summary.json, DIR/report.png and "
                    "DIR/report.html. Rerunning with the same DIR skips the finished trials.")
    p.add_argument("campaign", type=Path, help="campaign TOML file")
    p.add_argument("--out", type=Path, required=True, help="results directory")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: the number of CPUs; 0: in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask distributed scheduler address, e.g. tcp://127.0.0.1:8786 (needs dask[distributed])")
    p.add_argument("--limit", type=int, default=None, metavar="N", help="run at most N of the missing trials")
    p.add_argument("--retry-errors", action="store_true", help="run again the trials recorded with an error")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from . import sweep
    from .sweep.execute import progress_bar

    campaign = sweep.load_campaign(args.campaign)
    trials = campaign.trials()  # an impossible trial stops here, before anything runs
    where = f"the Dask scheduler at {args.scheduler}" if args.scheduler else "local processes"
    print(f"campaign {campaign.name!r}: {len(trials)} trials ({len(trials) // len(campaign.controllers)} cases x "
          f"{len(campaign.controllers)} controllers) on {where}", file=sys.stderr)
    done = sweep.run_campaign(campaign, args.out, workers=args.workers, scheduler=args.scheduler, limit=args.limit,
                              retry_errors=args.retry_errors, progress=None if args.no_progress else progress_bar())
    summary = sweep.write_report(done.rows, args.out, title=campaign.name)
    print(f"{done.n_run} trials run, {done.n_skipped} already done, {done.n_failed} failed, "
          f"in {done.wall_time_s:.1f} s")
    print(sweep.format_table(summary["table"]))
    print(f"wrote {done.path}, {args.out / 'summary.json'}, {args.out / 'report.png'}, {args.out / 'report.html'}")
    return 0


# Each sub-command registers itself here; the identify command is added by flexarm.ident's issue.
_COMMANDS = [_add_figures, _add_locus, _add_run, _add_identify, _add_sweep]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flexarm",
        description="Adaptive end-point control of a flexible-link arm with an unknown pendulum payload "
                    "(after Alder & Rock, ACC 1993).",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"flexarm {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except FlexarmError as exc:
        print(f"flexarm {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
