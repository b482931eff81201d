"""``flexarm identify``: ESPRIT on a measured data file."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ParameterError
from ._common import _check_out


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
    p.add_argument("--plot", action="append", default=None, metavar="KIND[=OUT]",
                   help="draw a figure: 'poles' (singular values and s-plane poles) or 'stabilisation' (the "
                        "stabilisation diagram), written as FILE_poles.png / FILE_stabilisation.png (FILE: the "
                        "data file's stem) in the current folder, or in the folder OUT (created) with '=OUT', or "
                        "to the file OUT with '=OUT.png' (or .pdf, .svg); a bare OUT.png draws the poles; "
                        "repeatable")
    p.set_defaults(func=_cmd_identify)


_FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def _identify_plots(specs: list[str] | None, stem: str) -> list[tuple[str, Path]]:
    """(kind, path) for each --plot value: KIND, KIND=DIR, KIND=OUT.png or OUT.png (the poles figure).

    A value that ends in .png, .pdf or .svg is the figure's file; any other is a folder that receives
    ``<stem>_<kind>.png`` (so that the file written is the file named in the "wrote" line)."""
    plots = []
    for spec in specs or []:
        kind, _, path = spec.partition("=")
        if not path and kind.lower().endswith(_FIGURE_SUFFIXES):
            kind, path = "poles", kind
        if kind not in ("poles", "stabilisation"):
            raise ParameterError(f"--plot: expected 'poles', 'stabilisation', KIND=DIR, KIND=OUT.png or OUT.png, "
                                 f"got {spec!r}")
        name = Path(f"{stem}_{kind}.png")
        if not path:
            plots.append((kind, name))
        elif path.lower().endswith(_FIGURE_SUFFIXES):
            plots.append((kind, Path(path)))
        else:
            plots.append((kind, _check_out(Path(path), option=f"--plot {kind}=") / name))
    return plots


def _identify_dt(args: argparse.Namespace, data) -> float:
    """The sample time: --dt, or the file's time column; both must agree (0.1 %)."""
    from ..errors import DataError, ParameterError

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

    from ..errors import DataError
    from ..ident import esprit, load_data, stabilisation_diagram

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
    if data.text_columns:
        print(f"note: skipped the column(s) of text {', '.join(data.text_columns)} (not numbers, not signals)")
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
            from ..figures.identification import identification_figure

            print(f"wrote {identification_figure(fit, out, title=f'{data.path.name}: ESPRIT, order {fit.order}')}")
        else:
            from ..figures.identification import stabilisation_figure

            print(f"wrote {stabilisation_figure(diagram, out, title=f'{data.path.name}: stabilisation diagram')}")
    return 0
