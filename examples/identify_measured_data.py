"""Identify the modes of your own measured data: a known structure synthesised, written to CSV, identified.

The "measurement": a three-mode structure (2.0 Hz at 1 % damping, 7.5 Hz at 3 %, 13 Hz at 5 %; one
force input, two displacement outputs), sampled at 100 Hz under a random force, with white sensor noise of
about 1 % of each output's rms. It is written to ``DIR/measured.csv`` (columns ``force_n, y1_m, y2_m``), as a
logger would, and identified twice: with the command line (``flexarm identify DIR/measured.csv --dt 0.01
--inputs force_n --json DIR/fit.json``) and with the library (``flexarm.ident.load_data`` and
``flexarm.ident.esprit``). The table compares the identified modes with the true ones; the script fails if a
true mode is missed or its frequency is off by more than 1 % (damping: 0.01 absolute). The mode shapes
(sensor 2 over sensor 1: 0.8, −0.5, 0.9) are printed beside them.

For a measured file of your own, the same two calls with your column names and sample time. The DaISy sets
(robot arm, steel subframe, CD player arm) are read the same way in ``tests/ident/test_daisy.py``.

    python examples/identify_measured_data.py [--quick] [--out DIR] [--seed N]

``--quick`` takes 20 s of data instead of 60 s.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy import signal

import flexarm as fa

DT = 0.01  # s
MODES = ((2.0, 0.01), (7.5, 0.03), (13.0, 0.05))  # (Hz, damping ratio)
SHAPES = ((1.0, 1.0, 1.0), (0.8, -0.5, 0.9))  # mode shapes: sensor 1, sensor 2 (per mode)


def structure() -> signal.StateSpace:
    """Continuous modal model: for each mode x'' + 2 zeta w x' + w^2 x = b f; outputs are mode-shape sums."""
    n = len(MODES)
    a = np.zeros((2 * n, 2 * n))
    for i, (f, zeta) in enumerate(MODES):
        w = 2 * np.pi * f
        a[2 * i, 2 * i + 1] = 1.0
        a[2 * i + 1, 2 * i] = -w * w
        a[2 * i + 1, 2 * i + 1] = -2 * zeta * w
    b = np.zeros((2 * n, 1))
    b[1::2, 0] = [1.0, 0.8, 0.6]
    c = np.zeros((2, 2 * n))
    c[:, 0::2] = np.array(SHAPES) * np.array([1.0, 8.0, 20.0])  # comparable output per mode
    return signal.StateSpace(a, b, c, np.zeros((2, 1)))


def measure(duration_s: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(force, shape (n,), outputs, shape (n, 2)): the structure under a random force, ZOH-sampled, plus noise."""
    sys_d = structure().to_discrete(DT, method="zoh")
    n = round(duration_s / DT)
    force = rng.standard_normal(n)
    _, y, _ = signal.dlsim((sys_d.A, sys_d.B, sys_d.C, sys_d.D, DT), force)
    y = y + 0.01 * y.std(axis=0) * rng.standard_normal(y.shape)
    return force, y


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="20 s of data (for the tests)")
    parser.add_argument("--out", type=Path, default=Path("out/examples"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    force, y = measure(20.0 if args.quick else 60.0, np.random.default_rng(args.seed))
    path = args.out / "measured.csv"
    np.savetxt(path, np.column_stack([force, y]), delimiter=",", header="force_n,y1_m,y2_m", comments="")

    # 1. the command line
    cli = subprocess.run([sys.executable, "-m", "flexarm.cli", "identify", str(path), "--dt", str(DT),
                          "--inputs", "force_n", "--json", str(args.out / "fit.json")],
                         capture_output=True, text=True, check=False)
    print(cli.stdout, end="")
    if cli.returncode != 0:
        print(cli.stderr, end="", file=sys.stderr)
        return 1
    cli_fit = json.loads((args.out / "fit.json").read_text())

    # 2. the library
    data = fa.ident.load_data(path, inputs="force_n")
    fit = fa.ident.esprit(data.y, data.u, dt=DT, block_rows=20)

    ok = True
    print(f"\n{'true Hz':>8s} {'zeta':>6s} {'y2/y1':>6s} | {'found Hz':>9s} {'zeta':>7s} {'error':>8s} {'y2/y1':>7s}")
    for (f_true, z_true), ratio in zip(MODES, SHAPES[1], strict=True):
        k = int(np.argmin(np.abs(fit.frequency_hz - f_true))) if fit.frequency_hz.size else -1
        if k < 0:
            print(f"{f_true:8.3f} {z_true:6.3f} {ratio:6.2f} | missed")
            ok = False
            continue
        f, z = float(fit.frequency_hz[k]), float(fit.damping[k])
        good = abs(f - f_true) <= 0.01 * f_true and abs(z - z_true) <= 0.01
        ok &= good
        shape = fit.mode_shapes[:, k]
        print(f"{f_true:8.3f} {z_true:6.3f} {ratio:6.2f} | {f:9.3f} {z:7.4f} {100 * (f - f_true) / f_true:+7.2f} % "
              f"{(shape[1] / shape[0]).real:7.3f}{'' if good else '  <- off'}")
    cli_hz = sorted(mode["frequency_hz"] for mode in cli_fit["modes"])
    same = np.allclose(cli_hz, sorted(fit.frequency_hz), rtol=1e-9, atol=0)
    print(f"order {fit.order}; command line and library agree: {same}")
    return 0 if ok and same else 1


if __name__ == "__main__":
    sys.exit(main())
