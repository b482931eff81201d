"""Designs on demand: a bank design plus its robustness check for an arbitrary payload frequency.

Issue 12 asks for a design and its check in under 50 ms, so that the regulator can swap in the design for the
frequency it identified rather than the nearest grid point. This prints, for 20 seeded random frequencies in
1.2–2.5 Hz (a fresh cache for each): the design model (linearisation, modal truncation, ZOH), the Riccati
solutions (python-control ``dlqr`` and ``dlqe``), the check on ``ON_DEMAND_SET`` (32 corners), and the whole of
``ControllerBank.checked_design``, and the same for the synthesised bank of R1's design file (issue 19: the
tuning interpolated between the knots, added to the LQG at f, and checked; the LQG where the check fails);
beside them the floor: one ``scipy.linalg.solve_discrete_are`` of the same
size, and the full offline check (the 96 plants of the default set) for comparison.

Run: python benchmarks/design_speed.py
"""

from __future__ import annotations

import os
import time

import numpy as np
import scipy.linalg

import flexarm as fa
from flexarm._threads import one_blas_thread
from flexarm.control import ControllerBank, design_model, pendulum_design
from flexarm.control.bank import ON_DEMAND_SET, _on_demand_check, cached_pendulum_design
from flexarm.control.designfile import find_designs
from flexarm.control.robustness import _sampled_arm, discrete_truth, robustness

CPU_MS: dict[str, list[float]] = {}
"""The same calls' CPU time of this thread (ms): on a machine shared with other work the wall time grows with
the load, the CPU time much less (cache and core sharing still inflate it)."""


def _ms(fn, *args, _row: str | None = None, **kwargs) -> tuple[float, object]:
    c0 = time.thread_time()
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    wall = 1e3 * (time.perf_counter() - t0)
    if _row is not None:
        CPU_MS.setdefault(_row, []).append(1e3 * (time.thread_time() - c0))
    return wall, out


def main() -> None:
    arm = fa.Apparatus.reference()
    rng = np.random.default_rng(0)
    freqs = np.round(rng.uniform(1.2, 2.5, 20), 4)
    bank = ControllerBank(arm)
    bank.checked_design(1.8)  # load the compiled pieces, the beam's modes and the set's arm terms once
    synthesised = find_designs(arm)
    if synthesised is None:
        raise SystemExit("no design file for R1")
    rows = {"design model": [], "design (model + Riccati)": [], "check (32 corners)": [], "checked_design": [],
            "synthesised checked_design": [], "one DARE (floor)": [], "full check (96 plants)": []}
    synth_passed = 0
    with one_blas_thread():
        for f in freqs:
            cached_pendulum_design.cache_clear()
            _on_demand_check.cache_clear()
            discrete_truth.cache_clear()
            _sampled_arm.cache_clear()
            rows["design model"].append(_ms(design_model, arm, fa.Payload.pendulum(float(f)), latency_frames=2)[0])
            t, d = _ms(pendulum_design, arm, float(f))
            rows["design (model + Riccati)"].append(t)
            discrete_truth.cache_clear()
            _sampled_arm.cache_clear()
            rows["check (32 corners)"].append(_ms(robustness, d, arm, fa.Payload.pendulum(float(f)),
                                                  uncertainty=ON_DEMAND_SET, margins=False)[0])
            cached_pendulum_design.cache_clear()
            discrete_truth.cache_clear()
            _sampled_arm.cache_clear()
            t, _ = _ms(bank.checked_design, float(f), _row="checked_design")
            rows["checked_design"].append(t)
            cached_pendulum_design.cache_clear()
            discrete_truth.cache_clear()
            _sampled_arm.cache_clear()
            t, (_, rep) = _ms(ControllerBank(arm, synthesised=synthesised).checked_design, float(f),
                              _row="synthesised checked_design")
            rows["synthesised checked_design"].append(t)
            synth_passed += rep.passed
            a, b = d.regulator_matrices()
            rows["one DARE (floor)"].append(_ms(scipy.linalg.solve_discrete_are, a, b, np.eye(a.shape[0]),
                                                np.eye(1), _row="one DARE (floor)")[0])
        for f in freqs[:3]:
            discrete_truth.cache_clear()
            _sampled_arm.cache_clear()
            rows["full check (96 plants)"].append(_ms(robustness, cached_pendulum_design(arm, float(f)), arm,
                                                      fa.Payload.pendulum(float(f)), margins=False)[0])
    print(f"20 random payload frequencies in 1.2-2.5 Hz; ms per call, BLAS on one thread ({len(freqs)} fresh caches)")
    print(f"{'':<28} {'median':>8} {'worst':>8} {'CPU median':>11} {'CPU worst':>10}")
    for name, v in rows.items():
        cpu = CPU_MS.get(name)
        extra = f" {np.median(cpu):11.2f} {np.max(cpu):10.2f}" if cpu else ""
        print(f"{name:<28} {np.median(v):8.2f} {np.max(v):8.2f}{extra}")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    passed = sum(_on_demand_check(arm, float(f)).passed for f in freqs)
    print(f"on-demand designs passing their check: {passed}/{len(freqs)} ('robust' LQG), {synth_passed}/{len(freqs)} "
          "(synthesised, after the fallback)")


if __name__ == "__main__":
    main()
