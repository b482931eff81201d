"""``flexarm margins``: robustness of the designs over an uncertainty set."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import ParameterError
from ._common import _check_out, _load_apparatus, _make_out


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
                    "DIR/margins.png (the pole clouds over the set).",
        epilog="Exit status: 0 every design in use (the synthesised designs, or the robust recipes without a design "
               "file: the controllers' defaults) passes; 1 some fails the set (each failing design, its worst plant "
               "and that plant's least stable pole named on stderr); 2 bad input. The other recipes are shown for "
               "comparison, with why they fail, and do not set the exit status.")
    p.add_argument("--out", type=Path, default=Path("out/margins"), help="output directory (default: out/margins)")
    p.add_argument("--config", type=Path, default=None, help="apparatus TOML file (default: reference R1)")
    p.add_argument("--draws", type=int, default=32, help="random plants besides the corners (default 32)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random plants (default 0)")
    p.add_argument("--bank-hz", type=float, action="append", default=None,
                   help="bank design frequency to check (repeatable; default 1.2, 1.8 and 2.5 Hz)")
    p.set_defaults(func=_cmd_margins)


def _plant_text(point: dict, points: list[dict], n_random: int, seed: int) -> str:
    """Which plant of the uncertainty set ``point`` is (a corner or a seeded draw), with every parameter."""
    k = points.index(point)
    n_corners = len(points) - n_random
    which = (f"corner {k + 1} of {n_corners}" if k < n_corners
             else f"random draw {k - n_corners + 1} of {n_random} (seed {seed})")
    names = (("beam_stiffness", "EI"), ("pad_mass", "pad mass"), ("hub_inertia", "hub inertia"),
             ("bob_mass", "bob mass"))
    values = [f"{label} {100 * point[key]:+.1f} %" for key, label in names]
    values.append(f"hub friction {point['hub_friction_n_m_s']:.3g} N·m·s")
    values.append(f"vision latency {int(point['vision_latency_frames'])} frame(s)")
    return f"{which}: {', '.join(values)}"


def _cmd_margins(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from .. import figures
    from ..adapt import payload_locus
    from ..control import nominal_design, pendulum_design
    from ..control.designfile import DESIGN_DIR_ENV, find_designs, fingerprint
    from ..control.robustness import UncertaintySet, check_plant, perturbed_apparatus, robustness
    from ..params import Apparatus, Payload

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
        print(f"flexarm margins: warning: no synthesised designs for this apparatus (fingerprint "
              f"{fingerprint(arm)}): the 'robust' recipe is verified on R1 only; run 'flexarm design --out DIR' and "
              f"set {DESIGN_DIR_ENV}=DIR", file=sys.stderr)
    in_use = "robust" if found is None else "synthesised"
    robust = nominal_design(arm)
    nominal = robust if found is None else found.nominal
    region = payload_locus(arm, design=nominal).region
    physics_md = nominal_design(arm, recipe="physics-md")
    rows = [] if found is None else [("nominal", "synthesised", nominal, robustness(nominal, arm, payloads,
                                                                                   uncertainty=unc, region=region))]
    rows += [("nominal", "robust", robust, robustness(robust, arm, payloads, uncertainty=unc, region=region)),
             ("nominal", "physics-md", physics_md, robustness(physics_md, arm, payloads, uncertainty=unc))]
    for f in freqs:
        if found is not None:
            design = found.design(f)
            rows.append((f"bank {f:g} Hz", "synthesised", design, robustness(design, arm, Payload.pendulum(f),
                                                                            uncertainty=unc)))
        for recipe in ("robust", "rate-weighted"):
            design = pendulum_design(arm, f, recipe=recipe)
            rows.append((f"bank {f:g} Hz", recipe, design, robustness(design, arm, Payload.pendulum(f),
                                                                     uncertainty=unc)))
    _make_out(args.out)
    header = (f"{'design':<14} {'recipe':<14} {'result':<6} {'rho_max':>8} {'least σ':>8} {'DM':>6} {'DGM dB':>7} "
              f"{'DPM °':>6} {'u_rms':>6}")
    print(f"{len(rows[0][3].checks) // len(payloads)} plants; nominal with a rigid payload and pendulums at "
          f"1.2-2.5 Hz (critical region {region.f_lo_hz:.2f}-{region.f_hi_hz:.2f} Hz, "
          f"ζ {region.zeta_lo:+.2f} to {region.zeta_hi:+.2f}), bank designs with their own pendulum")
    print("DM, DGM, DPM: the disk margin and the disk-based gain and phase margins (python-control disk_margins, "
          "skew 0) at the plant input; not the classical gain and phase margins")
    print(header)
    points = unc.points(arm)
    worst_poles, reasons, compared = [], [], []
    for name, recipe, design, rep in rows:
        print(f"{name:<14} {recipe:<14} {'pass' if rep.passed else 'FAIL':<6} {rep.worst_spectral_radius:8.4f} "
              f"{rep.least_sigma:+8.2f} {rep.disk_margin:6.3f} {rep.disk_gain_margin_db:7.2f} "
              f"{rep.disk_phase_margin_deg:6.1f} {rep.torque_rms_n_m:6.3f}")
        if rep.passed:
            worst_poles.append(None)
            continue
        # The worst plant: the largest closed-loop spectral radius (the least stable loop of the set).
        worst = max(rep.checks, key=lambda c: c.spectral_radius)
        _, s = check_plant(design, perturbed_apparatus(arm, worst.point), worst.payload, point=worst.point,
                           poles=True)
        pole = complex(s[int(np.argmax(s.real))])
        worst_poles.append(pole)
        f = worst.payload.floating_frequency_hz
        carried = "a rigid payload" if f is None else f"a pendulum at {f:g} Hz"
        why = "; ".join(rep.failures)
        (reasons if recipe == in_use else compared).append(f"{name} ({recipe}) fails: {why}\n  its worst plant, "
                       f"{_plant_text(worst.point, points, unc.n_random, unc.seed)}, carrying {carried}: its "
                       f"least stable pole s = {pole.real:+.3f} {'+-'[pole.imag < 0]} {abs(pole.imag):.2f}j /s "
                       f"({abs(pole.imag) / (2 * np.pi):.2f} Hz, |z| = {worst.spectral_radius:.4f})")
    data = {"uncertainty": {"n_random": unc.n_random, "seed": unc.seed, "n_plants": len(points)},
            "critical_region": region.to_dict(),
            "designs": [{"design": name, "recipe": recipe, **rep.to_dict()} for name, recipe, _, rep in rows]}
    json_path = args.out / "margins.json"
    json_path.write_text(json.dumps(data, indent=1, default=float), encoding="utf-8")
    shown = [i for i, row in enumerate(rows) if row[1] == in_use] + [next(i for i, row in enumerate(rows)
                                                                          if row[1] == "physics-md")]
    png = figures.margins_figure([rows[i][3] for i in shown], region=region, out=args.out / "margins.png",
                                 worst_poles=[worst_poles[i] for i in shown])
    for line in compared:
        print(f"{line} (another recipe, shown for comparison; not used by the controllers)")
    print(f"wrote {json_path} and {png}")
    for line in reasons:
        print("flexarm margins: " + line, file=sys.stderr)
    used = [(n, r, rep) for n, r, _, rep in rows if r == in_use]
    if reasons:
        print(f"flexarm margins: {len(reasons)} of the {len(used)} designs in use ({in_use}) fail the uncertainty "
              f"set: {', '.join(n for n, _, rep in used if not rep.passed)}", file=sys.stderr)
        return 1
    return 0
