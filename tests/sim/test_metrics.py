"""Metrics on synthetic signals with known answers."""

import json
import math

import numpy as np
import pytest

from flexarm.sim.engine import SIGNALS, RunEvent, Signals
from flexarm.sim.metrics import envelope_decay_rate, envelope_fit, jsonable, run_metrics, settling_time

SIGMA, F_HZ = 0.4, 1.8
OMEGA = 2 * math.pi * F_HZ


def decaying(dt=1e-3, duration=20.0, sigma=SIGMA, floor=0.0):
    """x = e^(−sigma t) sin(omega t) + floor cos(omega t): envelope sqrt(e^(−2 sigma t) + floor²)."""
    t = np.arange(0.0, duration, dt)
    return t, np.exp(-sigma * t) * np.sin(OMEGA * t) + floor * np.cos(OMEGA * t)


def first_peak_time(sigma=SIGMA):
    # d/dt [e^(−σt) sin ωt] = 0  ⇔  tan ωt = ω/σ
    return math.atan(OMEGA / sigma) / OMEGA


def test_decay_rate_of_an_exponential_envelope():
    t, x = decaying()
    assert envelope_decay_rate(t, x) == pytest.approx(SIGMA, rel=1e-4)
    fit = envelope_fit(t, x, t_start=0.0, frequency_hz=F_HZ)
    assert fit.decay_rate_per_s == pytest.approx(SIGMA, rel=1e-3)
    assert fit.floor < 1e-4


def test_envelope_fit_models_a_noise_floor_the_line_fit_does_not():
    # With a quadrature component of constant amplitude F, the peaks are sqrt(e^(−2σt) + F²) exactly.
    t, x = decaying(floor=0.01)
    fit = envelope_fit(t, x, t_start=0.0, frequency_hz=F_HZ)
    assert fit.decay_rate_per_s == pytest.approx(SIGMA, rel=0.02)
    assert fit.floor == pytest.approx(0.01, rel=0.05)
    # A straight line through log |x| is flattened by the floor: here by more than a third.
    assert envelope_decay_rate(t, x) < 0.67 * SIGMA


def test_envelope_fit_of_a_growing_oscillation_is_negative():
    t, x = decaying(sigma=-0.1, duration=10.0)
    assert envelope_fit(t, x, t_start=0.0, frequency_hz=F_HZ).decay_rate_per_s == pytest.approx(-0.1, rel=1e-2)


def test_settling_time_interpolated_is_the_analytic_crossing():
    t, x = decaying()
    t1 = first_peak_time()
    # Peaks lie on e^(−σ t) sin(atan(ω/σ)); 10 % of the first one is reached at t1 + ln(10)/σ.
    expected = t1 + math.log(10.0) / SIGMA
    assert settling_time(t, x, t_start=0.0, interpolate=True) == pytest.approx(expected, abs=2e-3)


def test_settling_time_first_peak_below_threshold():
    t, x = decaying()
    t1, half = first_peak_time(), math.pi / OMEGA
    # peaks every half period; the first one below 10 % of the first: n half periods with e^(−σ n half) < 0.1
    n = math.ceil(math.log(10.0) / SIGMA / half)
    assert settling_time(t, x, t_start=0.0) == pytest.approx(t1 + n * half, abs=2e-3)


def test_settling_time_with_a_given_peak_and_never():
    t, x = decaying()
    # A peak twice the first envelope peak: 10 % of it is crossed ln(2)/σ earlier than 10 % of the first.
    p1 = math.exp(-SIGMA * first_peak_time()) * math.sin(math.atan(OMEGA / SIGMA))
    got = settling_time(t, x, t_start=0.0, peak=2 * p1, interpolate=True)
    assert got == pytest.approx(first_peak_time() + math.log(5.0) / SIGMA, abs=2e-3)
    t, grow = decaying(sigma=-0.1, duration=10.0)
    assert settling_time(t, grow, t_start=0.0) is None


def test_jsonable():
    data = {"a": np.float64(1.5), "b": np.int32(3), "c": math.nan, "d": np.array([1.0, np.inf]),
            "e": complex(1, -2), "f": (np.bool_(True), None), "g": np.complex128(3j)}
    out = jsonable(data)
    assert out == {"a": 1.5, "b": 3, "c": None, "d": [1.0, None], "e": [1.0, -2.0], "f": [True, None],
                   "g": [0.0, 3.0]}
    json.dumps(out, allow_nan=False)


def synthetic_signals(n=1201, dt=1 / 60, f_pend=1.8, sigma=0.5, t_ex=5.0):
    """A run-shaped log: the pendulum rings down from t_ex, the payload sits 2 mm off its 0.4 m target."""
    t = np.arange(n) * dt
    data = np.zeros((n, len(SIGNALS)))
    col = {name: i for i, (name, _, _) in enumerate(SIGNALS)}
    tau = np.clip(t - t_ex, 0.0, None)
    data[:, col["time_s"]] = t
    data[:, col["pendulum_angle_rad"]] = np.where(t >= t_ex, 0.3 * np.exp(-sigma * tau) * np.sin(2 * np.pi * f_pend
                                                                                                  * tau), 0.0)
    data[:, col["payload_setpoint_m"]] = 0.4
    data[:, col["payload_position_m"]] = 0.402
    data[:, col["payload_error_m"]] = 0.002
    data[:, col["torque_command_n_m"]] = np.where(t < 1.0, 12.0, 1.0)
    data[:, col["torque_applied_n_m"]] = np.where(t < 1.0, 10.0, 1.0)
    data[:, col["vision_valid"]] = 1.0
    data[100:103, col["vision_valid"]] = 0.0
    data[t >= 6.0, col["active_controller"]] = 1.0
    return Signals(data=data, names=tuple(s[0] for s in SIGNALS), units=tuple(s[1] for s in SIGNALS),
                   descriptions=tuple(s[2] for s in SIGNALS), controller_names=("nominal", "bank 1.85 Hz"))


def test_run_metrics_on_a_synthetic_log():
    s = synthetic_signals()
    events = [RunEvent.from_dict(e) for e in (
        {"time_s": 5.0, "kind": "impulse", "source": "scenario"},
        {"time_s": 5.6, "kind": "detection", "source": "controller"},
        {"time_s": 6.0, "kind": "swap", "source": "controller", "identified_frequency_hz": 1.854},
    )]
    m = run_metrics(s, events, scenario="disturbance", controller="adaptive", pendulum_frequency_hz=1.8,
                    pendulum_free=True, excitation_time_s=5.0, wall_time_s=0.1)
    json.dumps(m.to_dict(), allow_nan=False)
    assert m.swaps == ({"time_s": 6.0, "identified_frequency_hz": 1.854},)
    assert m.swaps_before_excitation == 0
    assert m.detection_delay_s == pytest.approx(0.6)
    assert m.swap_delay_s == pytest.approx(1.0)
    assert m.frequency_error_pct == pytest.approx(3.0)
    assert m.pendulum_peak_rad == pytest.approx(0.3 * math.exp(-0.5 * first_peak_time_at(1.8, 0.5)), rel=1e-2)
    assert m.pendulum_decay_rate_per_s == pytest.approx(0.5, rel=0.02)
    assert m.pendulum_decay_from_s == 6.0
    assert m.pendulum_settling_time_s == pytest.approx(math.log(10) / 0.5 + first_peak_time_at(1.8, 0.5), abs=0.02)
    assert m.payload_rms_error_m == pytest.approx(0.002)
    assert m.payload_final_error_m == pytest.approx(0.002)
    assert m.peak_torque_n_m == 10.0
    assert m.saturated_fraction == pytest.approx(60 / 1201)
    assert m.saturated_at_end is False  # the torque was at its limit during the first second only
    assert m.vision_lost_samples == 3
    assert m.final_controller == "bank 1.85 Hz"
    assert m.duration_s == pytest.approx(20.0)
    assert m.slew_final_error_m is None  # no slew in this log


def first_peak_time_at(f, sigma):
    w = 2 * math.pi * f
    return math.atan(w / sigma) / w


def test_run_metrics_without_pendulum_or_swaps():
    s = synthetic_signals()
    m = run_metrics(s, [], scenario="disturbance", controller="nominal", pendulum_frequency_hz=None,
                    pendulum_free=False, excitation_time_s=5.0)
    assert m.swaps == () and m.detection_delay_s is None and m.identified_frequency_hz is None
    assert m.frequency_error_pct is None
    assert m.pendulum_peak_rad is None and m.pendulum_settling_time_s is None
    assert m.pendulum_frequency_hz is None


def test_envelope_fit_of_a_swing_stopped_within_a_cycle():
    # sigma = 9/s at 1.8 Hz (zeta 0.62): the swing falls by e^(−9 · 0.278) = 0.08 per half period and
    # reaches a 0.01 floor (relative to a first peak of 0.39) after two peaks. The floor model cannot tell
    # sigma from that; the line from the first peak to the first one at the floor can, biased low because
    # that last point is lifted by the floor: 0.7 sigma < estimate <= sigma.
    t, x = decaying(sigma=9.0, floor=0.01, duration=5.0)
    fit = envelope_fit(t, x, t_start=0.0, frequency_hz=F_HZ)
    assert fit.method == "line to the floor"
    assert 0.7 * 9.0 < fit.decay_rate_per_s <= 9.0


def test_envelope_fit_of_a_fast_decay_into_a_random_floor():
    # A swing damped at sigma = 3/s that falls, within a few cycles, into a narrow-band random floor of
    # about 3 % of its first peak, then sits there for 15 s (a bank controller after its swap, with sensor
    # noise): most peaks are floor. The floor must be recognised (a straight line through all the peaks
    # gives a tenth of sigma or less) and sigma recovered.
    import scipy.signal

    rng = np.random.default_rng(5)
    dt, sigma = 1e-3, 3.0
    t = np.arange(0.0, 16.0, dt)
    sos = scipy.signal.butter(2, [0.9 * F_HZ, 1.1 * F_HZ], btype="bandpass", fs=1 / dt, output="sos")
    floor = scipy.signal.sosfilt(sos, rng.standard_normal(t.size))
    floor *= 0.03 / np.sqrt(2 * np.mean(floor[t > 2] ** 2))
    x = np.exp(-sigma * t) * np.sin(OMEGA * t) + floor
    fit = envelope_fit(t, x, t_start=0.0, frequency_hz=F_HZ)
    assert not fit.method.startswith("line (no floor")
    assert fit.decay_rate_per_s == pytest.approx(sigma, rel=0.3)
    assert envelope_decay_rate(t, x) < 0.15 * sigma


# -- issue 14 item 6: a pendulum that went over the top is never settled or controlled -----------------------------
def with_pendulum(s, phi):
    data = s.data.copy()
    data[:, s.names.index("pendulum_angle_rad")] = phi
    return Signals(data=data, names=s.names, units=s.units, descriptions=s.descriptions,
                   controller_names=s.controller_names)


def free_metrics(s, events=(), f_true=1.8):
    return run_metrics(s, [RunEvent.from_dict(e) for e in events], scenario="disturbance", controller="adaptive",
                       pendulum_frequency_hz=f_true, pendulum_free=True, excitation_time_s=5.0)


def test_a_pendulum_that_goes_round_is_never_settled():
    # One 0.5 rad swing after the excitation at 5 s, then over the top and spinning at 2 rev/s to the end (|phi|
    # grows to 181 rad). The envelope's only local maxima are the first swing's, far below 10 % of that peak:
    # the settling test used to call this settled 0.05 s after the excitation.
    s = synthetic_signals()
    t = s["time_s"]
    tau, period = t - 5.0, 1 / 1.8
    phi = np.where(tau < 0, 0.0, np.where(tau < period, -0.5 * np.sin(2 * np.pi * 1.8 * tau),
                                          4 * np.pi * (tau - period)))
    m = free_metrics(with_pendulum(s, phi))
    assert m.pendulum_peak_rad == pytest.approx(4 * np.pi * (t[-1] - 5.0 - period))
    assert m.pendulum_over_the_top is True and m.pendulum_rotating_at_end is True
    assert m.pendulum_settling_time_s is None and m.pendulum_settled is False
    assert m.controlled is False
    json.dumps(m.to_dict(), allow_nan=False)


def test_a_swing_past_90_degrees_that_then_decays_is_over_the_top_but_not_rotating():
    # A 1.8 rad (103°) swing decaying at 0.5/s: the bob passed above the pivot once; by the end it hangs quietly.
    s = synthetic_signals()
    t = s["time_s"]
    tau = np.clip(t - 5.0, 0.0, None)
    phi = np.where(t >= 5.0, 1.9 * np.exp(-0.5 * tau) * np.sin(2 * np.pi * 1.8 * tau), 0.0)
    m = free_metrics(with_pendulum(s, phi))
    assert m.pendulum_peak_rad > math.pi / 2
    assert m.pendulum_over_the_top is True and m.pendulum_rotating_at_end is False
    assert m.pendulum_settling_time_s is None and m.pendulum_settled is False
    assert m.pendulum_late_rms_rad < 0.01 and m.controlled is False  # quiet, but it went over the top


def test_controlled_is_the_late_rms_against_its_bound():
    # A sustained sine of amplitude a has rms a / sqrt(2) over whole cycles (5 s = 9 cycles at 1.8 Hz).
    from flexarm.sim.metrics import CONTROLLED_RMS_RAD

    s = synthetic_signals()
    t = s["time_s"]
    for amplitude, controlled in ((1.2 * math.sqrt(2) * CONTROLLED_RMS_RAD, False),
                                  (0.8 * math.sqrt(2) * CONTROLLED_RMS_RAD, True)):
        phi = np.where(t >= 5.0, amplitude * np.sin(2 * np.pi * 1.8 * (t - 5.0)), 0.0)
        m = free_metrics(with_pendulum(s, phi))
        assert m.pendulum_late_rms_rad == pytest.approx(amplitude / math.sqrt(2), rel=0.01)
        assert m.pendulum_over_the_top is False and m.controlled is controlled
        assert m.pendulum_settled is False  # it never decays


def test_detected_is_a_correct_swap():
    s = synthetic_signals()

    def swap(t, f):
        return {"time_s": t, "kind": "swap", "source": "controller", "identified_frequency_hz": f}

    assert free_metrics(s, [swap(6.0, 1.854)]).detected is True  # +3 %
    assert free_metrics(s, [swap(6.0, 1.98)]).detected is False  # +10 %: a wrong controller
    assert free_metrics(s, [swap(4.0, 1.8), swap(6.0, 1.8)]).detected is False  # swapped before the excitation
    assert free_metrics(s, [{"time_s": 5.5, "kind": "detect", "source": "controller"}]).detected is False
    m = run_metrics(s, [], scenario="disturbance", controller="nominal", pendulum_frequency_hz=None,
                    pendulum_free=False, excitation_time_s=5.0)
    assert m.detected is None and m.controlled is None and m.pendulum_over_the_top is None
