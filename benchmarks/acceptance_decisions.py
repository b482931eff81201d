"""The regulator's decisions on issue 13's 70-run acceptance set, written down for a bit-for-bit comparison.

For every grid floating frequency (1.2–2.5 Hz) and seeds 0–4 (R1, sensor noise on) the four adaptive runs
of ``adaptive_accuracy.py --acceptance``: the disturbance test with the grid bank and with on-demand designs,
the same test with the pendulum locked, and drop and slew. Each run's events (scenario actions and the
regulator's decisions, every field, floats at full precision) and the SHA-256 of its applied-torque column
(is the whole trajectory the same too) are written as one JSON line.

Run: python benchmarks/acceptance_decisions.py --out FILE        (about 8 minutes on one core)
     python benchmarks/acceptance_decisions.py --out FILE --no-shadow-history
                                     (main before issue 20 only: RegulatorSettings(shadow_history_s=0), the
                                     candidate controller without the catch-up that issue 20 removed)
     python benchmarks/acceptance_decisions.py --compare OLD NEW  (prints each run whose events differ)
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Mapping

import flexarm as fa
from flexarm.adapt import RegulatorSettings, SelfTuningRegulator, payload_locus
from flexarm.control import ControllerBank, nominal_design

GRID = [round(1.2 + 0.1 * k, 1) for k in range(14)]
SEEDS = range(5)


SHADOW: dict = {}
"""``{"shadow_history_s": 0.0}`` with --no-shadow-history (main before issue 20)."""


def _regulator(arm, parts, mode: str = "grid"):
    """The regulator as the registry's 'adaptive' makes it, with the bank ``mode``."""
    try:
        from flexarm.adapt import Bank, RealTime, SupervisorSettings
    except ImportError:  # main before issue 20: no wrapper, the bank as a string
        return SelfTuningRegulator(arm, settings=RegulatorSettings(bank=mode, **SHADOW), **parts)
    settings = RegulatorSettings(supervisor=SupervisorSettings(bank=Bank(mode)))
    return RealTime(SelfTuningRegulator(arm, settings=settings, **parts))


def _event(e) -> dict:
    d = e.to_dict() if hasattr(e, "to_dict") else dict(e) if isinstance(e, Mapping) else e
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


def record(path: str) -> None:
    arm = fa.Apparatus.reference()
    nominal = nominal_design(arm)
    parts = {"locus": payload_locus(arm, design=nominal), "bank": ControllerBank(arm), "nominal": nominal}
    with open(path, "w") as out:
        for f in GRID:
            pend = fa.Payload.pendulum(f)
            for seed in SEEDS:
                runs = {}
                for mode in ("grid", "on-demand"):
                    runs[f"disturbance {mode}"] = fa.run("disturbance", payload=pend, seed=seed,
                                                             controller=_regulator(arm, parts, mode))
                runs["locked"] = fa.run("disturbance", payload=pend, payload_locked=True, seed=seed,
                                            controller=_regulator(arm, parts))
                runs["drop-and-slew"] = fa.run("drop-and-slew", payload=pend, seed=seed,
                                                   controller=_regulator(arm, parts))
                for name, run in runs.items():
                    out.write(json.dumps({"f": f, "seed": seed, "run": name,
                                          "events": [_event(e) for e in run.events],
                                          "torque_sha256": hashlib.sha256(
                                              run.signals["torque_applied_n_m"].tobytes()).hexdigest()}) + "\n")
                out.flush()
                print(f, seed, flush=True)


def compare(old: str, new: str) -> None:
    def load(p):
        with open(p) as fh:
            return {(r["f"], r["seed"], r["run"]): r for r in map(json.loads, fh)}

    rows_a, rows_b = load(old), load(new)
    torque = sum(rows_a[k].get("torque_sha256") == rows_b[k].get("torque_sha256") is not None
                 for k in rows_a.keys() & rows_b.keys())
    a = {k: r["events"] for k, r in rows_a.items()}
    b = {k: r["events"] for k, r in rows_b.items()}
    same = 0
    for key in sorted(a.keys() | b.keys()):
        if a.get(key) == b.get(key):
            same += 1
            continue
        print(f"{key}: differ")
        ea, eb = a.get(key) or [], b.get(key) or []
        for i in range(max(len(ea), len(eb))):
            x = ea[i] if i < len(ea) else None
            y = eb[i] if i < len(eb) else None
            if x != y:
                print(f"  old {x}\n  new {y}")
    print(f"{same} of {len(a.keys() | b.keys())} runs with the same events, bit for bit; {torque} with the same "
          f"applied torque, bit for bit")


if __name__ == "__main__":
    if "--compare" in sys.argv:
        i = sys.argv.index("--compare")
        compare(sys.argv[i + 1], sys.argv[i + 2])
    else:
        if "--no-shadow-history" in sys.argv:
            SHADOW["shadow_history_s"] = 0.0
        record(sys.argv[sys.argv.index("--out") + 1])
