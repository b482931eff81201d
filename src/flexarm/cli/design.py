"""``flexarm design``: the nominal and the bank synthesised for an apparatus, verified, written to a design file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import ParameterError
from ._common import _check_out, _load_apparatus, _make_out, _terminal_bar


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

    from ..control.designfile import write_designs
    from ..control.robustness import UncertaintySet
    from ..control.synthesis import synthesize, synthesize_bank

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
