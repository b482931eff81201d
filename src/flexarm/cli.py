"""The ``flexarm`` command line: parse, call the library, write files."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from .errors import FlexarmError, ParameterError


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

    _check_out(args.out)
    arm = _load_apparatus(args.config)
    wanted = args.only or ["2", "4", "5", "6", "7"]
    _make_out(args.out)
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
                    "payload branch, derive the critical region around it on every corner of the uncertainty "
                    "set (flexarm.control.robustness) and write DIR/locus.json and DIR/figure4_locus.png.")
    p.add_argument("--out", type=Path, default=Path("out/locus"), help="output directory (default: out/locus)")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.add_argument("--step-hz", type=float, default=0.05, help="frequency step of the sweep (default 0.05 Hz)")
    p.set_defaults(func=_cmd_locus)


def _cmd_locus(args: argparse.Namespace) -> int:
    import numpy as np

    from . import figures
    from .adapt import payload_locus
    from .poles import damping_ratio

    if not 0 < args.step_hz <= 0.65:
        raise ParameterError(f"--step-hz must be in (0, 0.65], got {args.step_hz!r}")
    _check_out(args.out)
    arm = _load_apparatus(args.config)
    grid = np.round(np.arange(1.2, 2.5 + 1e-9, args.step_hz), 10)
    if grid[-1] < 2.5 - 1e-9:
        grid = np.append(grid, 2.5)
    locus = payload_locus(arm, frequencies_hz=grid)
    _make_out(args.out)
    json_path = locus.to_json(args.out / "locus.json")
    png = figures.figure4(locus, out=args.out / "figure4_locus.png")
    r = locus.region
    print(f"critical region: {r.f_lo_hz:.3f}-{r.f_hi_hz:.3f} Hz, zeta {r.zeta_lo:+.3f} to {r.zeta_hi:+.3f}; "
          f"clear of every other pole on the uncertainty set's corners: {locus.region_clear}"
          + (f" ({locus.set_unstable} loops of the set unstable: see flexarm margins)" if locus.set_unstable else ""))
    print(f"{'f_float Hz':>10} {'length cm':>10} {'s_crit':>22} {'f_d Hz':>8} {'zeta':>7}")
    for f, length, s in zip(locus.frequencies_hz, locus.lengths_m, locus.critical_poles, strict=True):
        print(f"{f:10.2f} {length * 100:10.2f} {s.real:+10.4f}{s.imag:+10.4f}j {s.imag / 2 / np.pi:8.4f} "
              f"{float(damping_ratio(s)):7.4f}")
    print(f"wrote {json_path} and {png}")
    return 0


def _add_margins(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "margins", help="robustness of the nominal and bank designs over the uncertainty set",
        description="Check the nominal design and bank designs on every plant of the uncertainty set "
                    "(flexarm.control.robustness: beam EI, pad mass, hub inertia and bob mass ±20 %, hub friction "
                    "0-0.05 N·m·s, vision latency 1-2 frames; the corners plus seeded random draws), beside the "
                    "physics.md recipes: the worst closed-loop spectral radius, the least decay rate of the poles "
                    "other than the payload branch, the disk margins at the plant input, the rms torque from sensor "
                    "noise. The designs in use are those of the apparatus's design file (flexarm design; R1's is "
                    "shipped) when there is one, shown as 'synthesised'; without one, an apparatus other than R1 "
                    "gets a one-line warning and the 'robust' recipe is in use. Writes DIR/margins.json and "
                    "DIR/margins.png (the pole clouds over the set). Exit status 1 when a design in use fails.")
    p.add_argument("--out", type=Path, default=Path("out/margins"), help="output directory (default: out/margins)")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.add_argument("--draws", type=int, default=32, help="random plants besides the corners (default 32)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random plants (default 0)")
    p.add_argument("--bank-hz", type=float, action="append", default=None,
                   help="bank design frequency to check (repeatable; default 1.2, 1.8 and 2.5 Hz)")
    p.set_defaults(func=_cmd_margins)


def _cmd_margins(args: argparse.Namespace) -> int:
    import json

    from . import figures
    from .adapt import payload_locus
    from .control import nominal_design, pendulum_design
    from .control.designfile import DESIGN_DIR_ENV, find_designs, fingerprint
    from .control.robustness import UncertaintySet, robustness
    from .errors import ParameterError
    from .params import Apparatus, Payload

    if args.draws < 0:
        raise ParameterError(f"--draws must be >= 0, got {args.draws!r}")
    if args.seed < 0:
        raise ParameterError(f"--seed must be >= 0, got {args.seed!r}")
    _check_out(args.out)
    arm = _load_apparatus(args.config)
    unc = UncertaintySet(n_random=args.draws, seed=args.seed)
    freqs = args.bank_hz or [1.2, 1.8, 2.5]
    payloads = (Payload.rigid(), *(Payload.pendulum(f) for f in (1.2, 1.5, 1.85, 2.2, 2.5)))
    found = find_designs(arm)
    if found is None and arm != Apparatus.reference():
        print(f"warning: no synthesised designs for this apparatus (fingerprint {fingerprint(arm)}): the 'robust' "
              f"recipe is verified on R1 only; run 'flexarm design --out DIR' and set {DESIGN_DIR_ENV}=DIR",
              file=sys.stderr)
    nominal = nominal_design(arm) if found is None else found.nominal
    region = payload_locus(arm, design=nominal).region
    rows = []
    if found is not None:
        rows.append(("nominal", "synthesised", robustness(found.nominal, arm, payloads, uncertainty=unc,
                                                          region=region)))
    rows += [("nominal", "robust", robustness(nominal_design(arm), arm, payloads, uncertainty=unc,
                                              region=region)),
             ("nominal", "physics-md", robustness(nominal_design(arm, recipe="physics-md"), arm, payloads,
                                                  uncertainty=unc))]
    for f in freqs:
        if found is not None:
            rows.append((f"bank {f:g} Hz", "synthesised", robustness(found.design(f), arm, Payload.pendulum(f),
                                                                     uncertainty=unc)))
        for recipe in ("robust", "rate-weighted"):
            rows.append((f"bank {f:g} Hz", recipe, robustness(pendulum_design(arm, f, recipe=recipe), arm,
                                                              Payload.pendulum(f), uncertainty=unc)))
    in_use = "synthesised" if found is not None else "robust"
    _make_out(args.out)
    header = (f"{'design':<14} {'recipe':<14} {'result':<6} {'rho_max':>8} {'least σ':>8} {'DM':>6} {'DGM dB':>7} "
              f"{'DPM °':>6} {'u_rms':>6}")
    print(f"{len(rows[0][2].checks) // len(payloads)} plants; nominal with a rigid payload and pendulums at "
          f"1.2-2.5 Hz (critical region {region.f_lo_hz:.2f}-{region.f_hi_hz:.2f} Hz, "
          f"ζ {region.zeta_lo:+.2f} to {region.zeta_hi:+.2f}), bank designs with their own pendulum")
    print(header)
    for name, recipe, rep in rows:
        print(f"{name:<14} {recipe:<14} {'pass' if rep.passed else 'FAIL':<6} {rep.worst_spectral_radius:8.4f} "
              f"{rep.least_sigma:+8.2f} {rep.disk_margin:6.3f} {rep.disk_gain_margin_db:7.2f} "
              f"{rep.disk_phase_margin_deg:6.1f} {rep.torque_rms_n_m:6.3f}")
    data = {"uncertainty": {"n_random": unc.n_random, "seed": unc.seed, "n_plants": len(unc.points(arm))},
            "critical_region": region.to_dict(),
            "designs": [{"design": name, "recipe": recipe, **rep.to_dict()} for name, recipe, rep in rows]}
    json_path = args.out / "margins.json"
    json_path.write_text(json.dumps(data, indent=1, default=float), encoding="utf-8")
    shown = [rep for _, recipe, rep in rows if recipe == in_use] + [next(r for _, k, r in rows if k == "physics-md")]
    png = figures.margins_figure(shown, region=region, out=args.out / "margins.png")
    print(f"wrote {json_path} and {png}")
    failed = [f"{name} ({recipe})" for name, recipe, rep in rows if recipe == in_use and not rep.passed]
    if failed:
        print(f"designs in use that fail the set: {', '.join(failed)}", file=sys.stderr)
        return 1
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
    p.add_argument("--out", type=Path, default=None, help="output directory (default: out/SCENARIO-CONTROLLER)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (it is shown only when stderr is a terminal)")
    p.set_defaults(func=_cmd_run)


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

    out = args.out if args.out is not None else Path("out") / f"{args.scenario}-{args.controller}"
    _check_out(out)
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
        from .adapt import RegulatorSettings
        from .controllers import make_controller

        controller = make_controller("adaptive", arm, settings=RegulatorSettings(policy=args.policy),
                                     slew_duration_s=sim.get_scenario(args.scenario).slew_duration_s)
    show, close = (None, lambda: None) if args.no_progress else _run_progress()
    try:
        result = sim.run(args.scenario, apparatus=arm, payload=payload, controller=controller, seed=args.seed,
                         duration_s=args.duration, payload_locked=args.payload == "locked", progress=show)
    finally:
        close()
    _make_out(out)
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
                    "local worker processes (default) or on the Dask distributed scheduler at --scheduler, commit "
                    "each row to the campaign's store DIR/trials.sqlite as it arrives, then export DIR/trials.csv "
                    "and write DIR/summary.json, DIR/report.png and DIR/report.html. Rerunning with the same DIR "
                    "skips the finished trials; a directory of another campaign is refused, and a stored row that "
                    "fails its checks (edited, from another campaign) is reported and run again.",
        epilog="Exit status: 0 done; 2 bad input, an unusable --out or --scheduler (one line on stderr); 130 "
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


def _cmd_sweep(args: argparse.Namespace) -> int:
    import signal
    import threading

    from . import sweep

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
    summary = sweep.write_report(done.rows, args.out, title=campaign.name)
    if summary["bad_cells"]["count"]:
        print(f"flexarm sweep: {summary['bad_cells']['count']} cell(s) that should hold a number did not; read as "
              "missing (see summary.json, bad_cells)", file=sys.stderr)
    print(f"{done.n_run} trials run, {done.n_skipped} already done, {done.n_failed} failed, "
          f"in {done.wall_time_s:.1f} s")
    print(sweep.format_table(summary["table"]))
    print(f"wrote {done.store_path}, {done.path}, {args.out / 'summary.json'}, {args.out / 'report.png'}, "
          f"{args.out / 'report.html'}")
    return 0


def _add_design(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "design", help="synthesise the nominal and the bank designs for an apparatus and verify them (minutes)",
        description="Synthesise the nominal LQG and the controller bank for the apparatus (flexarm.control.synthesize: "
                    "the 'robust' LQG family, its gains tuned over the uncertainty set by nonsmooth multi-plant "
                    "optimisation, accepted only when flexarm.control.robustness passes every design on the whole set "
                    "and a worst-case search finds no failing plant inside it). Writes DIR/designs-FINGERPRINT.json "
                    "(the gains, keyed by the apparatus's and the set's fingerprint), DIR/margins.json (the margins "
                    "table) and DIR/poles.npz (the pole clouds over the set). flexarm run and sweep use the file when "
                    "it is in $FLEXARM_DESIGN_DIR (or shipped with flexarm, as R1's); without one, an apparatus other "
                    "than R1 gets a one-line warning. Exit status 2 when some design cannot pass, with the reason.")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.add_argument("--uncertainty", type=Path, default=None,
                   help="uncertainty set TOML: a table [uncertainty] with beam_stiffness, pad_mass, hub_inertia, "
                        "bob_mass (relative [lo, hi]), hub_friction_n_m_s, vision_latency_frames ([lo, hi] frames), "
                        "n_random, seed (default: ±20 %%, friction 0-0.05 N·m·s for R1, latency 1-2, 32 draws)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--bank-hz", type=float, action="append", default=None,
                   help="bank knot frequency (repeatable; default 1.2, 1.3, ..., 2.5 Hz)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes for the bank's knots (default 1)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (it is shown only when stderr is a terminal)")
    p.set_defaults(func=_cmd_design)


def _cmd_design(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from .control.designfile import write_designs
    from .control.robustness import UncertaintySet
    from .control.synthesis import synthesize, synthesize_bank

    if args.jobs < 1:
        raise ParameterError(f"--jobs must be >= 1, got {args.jobs!r}")
    _check_out(args.out)
    arm = _load_apparatus(args.config)
    unc = UncertaintySet() if args.uncertainty is None else UncertaintySet.from_toml(args.uncertainty)
    freqs = args.bank_hz
    bar = None if args.no_progress else _terminal_bar(total=1 + len(freqs or range(14)), unit="design",
                                                          desc="synthesis")

    def say(line: str) -> None:
        if bar is not None:
            bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr)

    try:
        nominal = synthesize(arm, unc, progress=say)
        if bar is not None:
            bar.update(1)

        def knot(done: int, total: int, line: str) -> None:
            say(line)
            if bar is not None:
                bar.update(1)

        bank = synthesize_bank(arm, unc, freqs, jobs=args.jobs, progress=knot)
    finally:
        if bar is not None:
            bar.close()
    _make_out(args.out)
    path = write_designs(args.out, arm, unc, nominal, bank)
    rows = [("nominal", nominal), *((f"bank {r.payload.floating_frequency_hz:g} Hz", r) for r in bank)]
    print(f"{'design':<14} {'result':<6} {'rho_max':>8} {'least σ':>8} {'DM':>6} {'u_rms':>6} {'decay':>6} "
          f"{'start':>6} {'s':>5}")
    for name, r in rows:
        rep = r.report
        print(f"{name:<14} {'pass' if rep.passed else 'FAIL':<6} {rep.worst_spectral_radius:8.4f} "
              f"{rep.least_sigma:+8.2f} {rep.disk_margin:6.3f} {rep.torque_rms_n_m:6.3f} {r.objective:6.2f} "
              f"{r.start_objective:6.2f} {r.seconds:5.0f}")
    table = {"designs": [{"design": name, **r.report.to_dict(), "decay_per_s": r.objective,
                          "start_decay_per_s": r.start_objective, "worst_case_margin": r.worst_case_margin,
                          "seconds": r.seconds} for name, r in rows]}
    (args.out / "margins.json").write_text(json.dumps(table, indent=1, default=float), encoding="utf-8")
    clouds = {}
    for name, r in rows:
        key = name.replace(" ", "_")
        clouds[key] = np.concatenate([c.poles for c in r.report.checks])
        clouds[key + "_plant"] = np.concatenate([np.full(c.poles.size, i) for i, c in enumerate(r.report.checks)])
    np.savez_compressed(args.out / "poles.npz", **clouds)
    print(f"wrote {path}, {args.out / 'margins.json'} and {args.out / 'poles.npz'}")
    return 0


# Each sub-command registers itself here; the identify command is added by flexarm.ident's issue.
_COMMANDS = [_add_figures, _add_locus, _add_margins, _add_run, _add_identify, _add_sweep, _add_design]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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
    """Run the command line ``argv`` (default ``sys.argv[1:]``); return the exit status (0, or 2 on bad input,
    after one line on stderr)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or an argument error (already reported on one line)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return int(args.func(args) or 0)
    except FlexarmError as exc:
        print(f"flexarm {args.command}: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{_nl()}flexarm {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a file that cannot be read or written: name it, no traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"flexarm {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2


def _one_line(message: str) -> str:
    return " | ".join(part.strip() for part in message.splitlines() if part.strip())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
