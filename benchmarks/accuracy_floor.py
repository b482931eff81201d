"""How accurately can the payload frequency be known by the time the regulator must swap?

Issue 5 asks for every identified frequency within 3 %; at 1.4–2.5 Hz a few runs of the disturbance
test are 3–4.4 % off. This script measures the floor: for R1's disturbance test under the nominal
controller (no swap, so the free decay after the second impulse goes on), batch ESPRIT is run on the
first T seconds of that decay, preprocessed as the regulator does (outputs scaled by the sensor noise,
the causal 5 Hz low-pass, decimation to 20 Hz), with M block rows (output-only: the reference is zero
in this test), on two kinds of window:

- the decay alone (T s from 0.35 s after the impulse, when the regulator's gate opens), which limits the
  block rows (a window needs (m + 1) M - 1 samples for m outputs);
- a 6 s window ending at the same time, with the quiet regulation before the impulse in it and the
  impulse's 0.35 s left out as the regulator's gate does (``ModalTracker`` with those samples missing),
  which allows more block rows; this is what the regulator's refinement fit sees.

The identified frequency is the locus lookup of the pole in the critical region that is nearest to the
truth: a best case, since the regulator has to choose without knowing the truth (a last table takes the
strongest critical pole instead, which the regulator can know, on the decay alone). For each (T, M) it
prints how many of the runs are more than 3 % off (or show no pole in the region) and the largest error,
beside the time budget: the regulator's median detection delay and the nominal loop's settling time (the
adaptive loop must settle sooner, counting its delay).

Run: python benchmarks/accuracy_floor.py   (about 40 s)
"""

from __future__ import annotations

import statistics

import numpy as np
import scipy.signal

import flexarm as fa
from flexarm.adapt import RegulatorSettings, payload_locus
from flexarm.errors import DataError
from flexarm.ident import ModalTracker, esprit

FREQUENCIES = (1.4, 1.8, 2.0, 2.2, 2.3, 2.4, 2.5)
SEEDS = range(5)
LENGTHS_S = (1.5, 2.0, 3.0, 4.0, 6.0)
BLOCK_ROWS = (6, 10, 20)
LONG_WINDOW_S = 6.0
LONG_BLOCK_ROWS = (10, 15, 20)
GATE_S = 0.35  # the regulator's gate after an impulse (gate_max_s 0.3 s) and the filter's settling


def decay_data(run: fa.sim.RunResult, settings: RegulatorSettings) -> tuple[np.ndarray, np.ndarray, float]:
    """(times, preprocessed outputs at the identification rate, time of the second impulse)."""
    sig, dt = run.signals, run.signals.dt
    y = np.column_stack([sig[n] for n in ("y_hub_angle_rad", "y_payload_position_m", "y_payload_yaw_rad")])
    y = y / np.asarray(settings.front_end.noise_scale)
    y = np.where(np.isfinite(y), y, 0.0)  # a dropped frame: the last preprocessing step would hold it
    fe = settings.front_end
    sos = scipy.signal.butter(fe.prefilter_order, fe.prefilter_hz, fs=1.0 / dt, output="sos")
    yf = scipy.signal.sosfilt(sos, y, axis=0)[:: settings.front_end.decimation]
    t_impulse = [e.time_s for e in run.events if e.kind == "impulse"][-1]
    return sig.t[:: settings.front_end.decimation], yf, t_impulse


def main() -> None:
    arm = fa.Apparatus.reference()
    locus = payload_locus(arm)
    settings = RegulatorSettings()
    dt_id = arm.timing.dt * settings.front_end.decimation
    errors: dict[tuple[float, int], list[float]] = {}
    print("time budget after the second impulse (median over seeds 0-4)")
    print(f"{'f Hz':>5} {'regulator delay s':>18} {'nominal settles s':>18}")
    for f in FREQUENCIES:
        payload = fa.Payload.pendulum(f)
        delays, settles = [], []
        for seed in SEEDS:
            run = fa.run("disturbance", payload=payload, controller="nominal", seed=seed)
            settles.append(run.metrics.pendulum_settling_time_s)
            adaptive = fa.run("disturbance", payload=payload, controller="adaptive", seed=seed).metrics.to_dict()
            if adaptive["detection_delay_s"] is not None:
                delays.append(adaptive["detection_delay_s"])
            t, yf, t_impulse = decay_data(run, settings)
            gated = np.where(((t >= t_impulse) & (t < t_impulse + GATE_S))[:, None], np.nan, yf)
            for length in LENGTHS_S:
                end = t_impulse + GATE_S + length
                window = (t >= t_impulse + GATE_S) & (t < end)
                for m in BLOCK_ROWS:
                    try:
                        fit = esprit(yf[window], dt=dt_id, block_rows=m)
                    except DataError:
                        continue  # too few samples for m block rows
                    errors.setdefault(("decay", length, m), []).append(frequency_error(fit, locus, f))
                    errors.setdefault(("strongest", length, m), []).append(
                        frequency_error(fit, locus, f, strongest=True))
                long = gated[(t >= end - LONG_WINDOW_S) & (t < end)]
                for m in LONG_BLOCK_ROWS:
                    tracker = ModalTracker(dt=dt_id, window=long.shape[0], block_rows=m, n_outputs=3, every=None,
                                           first_fit=4 * m - 1, stabilise=False)
                    tracker.update(long)
                    fit = tracker.fit()
                    err = np.inf if fit is None else frequency_error(fit, locus, f)
                    errors.setdefault(("long", length, m), []).append(err)
        settle = statistics.median(s for s in settles if s is not None) if any(settles) else float("nan")
        delay = statistics.median(delays) if delays else float("nan")
        print(f"{f:>5.1f} {delay:>18.2f} {settle:>18.2f}")
    n = len(FREQUENCIES) * len(SEEDS)
    print(f"\nruns more than 3 % off or without a pole in the region / largest error (%), of {n}")
    for kind, rows, title in (("decay", BLOCK_ROWS, f"the first T s of the free decay ({GATE_S} s after the impulse)"),
                              ("long", LONG_BLOCK_ROWS, f"{LONG_WINDOW_S:g} s ending at the same time, the impulse "
                                                        "left out"),
                              ("strongest", BLOCK_ROWS, "the decay alone, taking the strongest critical pole")):
        print(f"\nbatch ESPRIT on {title}")
        print(f"{'T s':>5}" + "".join(f"{'M = ' + str(m):>16}" for m in rows))
        for length in LENGTHS_S:
            cells = []
            for m in rows:
                e = np.abs(errors.get((kind, length, m), []))
                if e.size < n:
                    cells.append(f"{'too short':>16}")
                else:
                    finite = e[np.isfinite(e)]
                    worst = f"{finite.max():.1f}" if finite.size else "-"
                    cells.append(f"{int(np.count_nonzero(e > 3.0)):>9}/{worst:>6}")
            print(f"{length:>5.1f}" + "".join(cells))


def frequency_error(fit, locus, f: float, *, strongest: bool = False) -> float:
    """Error (%) of the floating frequency looked up from the critical pole nearest to the truth f, or from
    the strongest critical pole (inf: no pole in the region)."""
    inside = locus.region.contains(fit.s)
    if not inside.any():
        return np.inf
    errors = 100.0 * (np.asarray(locus.lookup(fit.s[inside]), dtype=float) / f - 1.0)
    j = int(np.argmax(fit.snr[inside])) if strongest else int(np.argmin(np.abs(errors)))
    return float(errors[j])


if __name__ == "__main__":
    main()
