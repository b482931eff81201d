"""The campaign summary's honest columns: settled, correct swaps, controlled, over the top (issue 14 item 6)."""

import math

from flexarm import sweep


def row(controller, *, payload="free", settle=None, peak=0.3, over=None, controlled=None, detected=None,
        swap_delay=None, freq_err=None, early=0, f=1.8):
    r = {"controller": controller, "status": "ok", "param_payload": payload, "param_pendulum_hz": f,
         "pendulum_settling_time_s": settle, "pendulum_peak_rad": peak, "detection_delay_s": swap_delay,
         "swap_delay_s": swap_delay, "frequency_error_pct": freq_err, "swaps_before_excitation": early,
         "n_swaps": 0 if swap_delay is None else 1, "payload_rms_error_m": 0.002, "peak_torque_n_m": 5.0}
    for key, value in (("pendulum_over_the_top", over), ("controlled", controlled), ("detected", detected)):
        if value is not None:
            r[key] = value
    return r


def test_rows_that_went_over_the_top_are_not_settled_even_from_older_files():
    rows = [
        # new rows: the flags written by flexarm.sim
        row("oracle", settle=2.0, over=False, controlled=True),
        row("oracle", settle=None, peak=458.8, over=True, controlled=False),
        # rows written before the flags existed: a settling time of 0.05 s with the pendulum at 458 rad
        row("oracle", settle=0.05, peak=458.8),
        row("oracle", settle=3.0, peak=1.0),
        row("oracle", payload="locked", peak=None),
    ]
    s = sweep.summarize(rows)["controllers"]["oracle"]
    assert s["pendulum_settling_time_s"]["settled"]["count"] == 2 and s["pendulum_settling_time_s"]["settled"]["n"] == 4
    assert s["pendulum_settling_time_s"]["median"] == 2.5  # of 2.0 and 3.0, not of the 0.05 s spin
    assert s["over_the_top"]["count"] == 2 and s["over_the_top"]["n"] == 4
    # controlled is judged only where the row says (the older rows cannot tell)
    assert s["controlled"]["count"] == 1 and s["controlled"]["n"] == 2
    table = {r["controller"]: r for r in sweep.summarize(rows)["table"]}
    assert table["oracle"]["over the top"] == "2/4"
    assert table["oracle"]["settled"].startswith("2/4 = 50.0 %")
    assert table["oracle"]["controlled (95 % CI)"].startswith("1/2 = 50.0 %")
    assert table["oracle"]["correct swaps, free (95 % CI)"] == "not adaptive"


def test_correct_swaps_apart_from_detections():
    rows = [
        row("adaptive", swap_delay=2.0, freq_err=1.9, detected=True, controlled=True, settle=3.0),
        # a detection with the pendulum still swinging hard at the end: detected, not controlled
        row("adaptive", swap_delay=2.5, freq_err=-2.0, detected=True, controlled=False, settle=None),
        # older rows: the swap's frequency decides (within 5 %)
        row("adaptive", swap_delay=2.2, freq_err=4.4, settle=3.0),
        row("adaptive", swap_delay=2.2, freq_err=-7.5, settle=3.0),
        row("adaptive", settle=None),
    ]
    s = sweep.summarize(rows)["controllers"]["adaptive"]
    assert s["detection"]["count"] == 4  # any detection after the excitation, as before
    assert s["detected"]["count"] == 3 and s["detected"]["n"] == 5
    assert s["controlled"]["count"] == 1 and s["controlled"]["n"] == 2
    lo, hi = s["detected"]["ci95"]
    assert lo < 0.6 < hi and math.isclose(s["detected"]["rate"], 0.6)
