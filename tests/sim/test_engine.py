"""The closed-loop engine: determinism, what the controller sees, events, bookkeeping."""

import itertools
import math

import numpy as np
import pytest

import flexarm as fa
from flexarm.errors import ParameterError, SimulationError
from flexarm.plant import SensorSuite, TruthPlant
from flexarm.sim.engine import ClosedLoop, Impulse, Release, SetPoint, VisionDropout, simulate

Y_COLUMNS = ["y_hub_angle_rad", "y_payload_position_m", "y_payload_yaw_rad"]


class Spy:
    """Wraps a controller and records every (y, r) it is given."""

    def __init__(self, inner):
        self.inner = inner
        self.dt = inner.dt
        self.seen: list[tuple[np.ndarray, float]] = []

    def reset(self):
        self.inner.reset()
        self.seen = []

    def step(self, y, r):
        self.seen.append((np.array(y, dtype=float), float(r)))
        return self.inner.step(y, r)

    def inputs(self) -> np.ndarray:
        return np.array([[*y, r] for y, r in self.seen])


def _loop(arm, payload, controller, *, seed=0, duration_s=4.0, events=(), plant_cls=TruthPlant, sensors=None,
          **plant_kw):
    plant = plant_cls(arm, payload, **plant_kw)
    sens = SensorSuite(arm.sensors if sensors is None else sensors, rng=np.random.default_rng(seed))
    return simulate(plant, sens, controller, duration_s=duration_s, events=events)


DIST_EVENTS = (Impulse(0.5, 0.2), Release(1.5), Impulse(2.5, 0.2))


@pytest.mark.determinism
def test_same_seed_same_log_other_seed_other_noise(r1, nominal):
    pend = fa.Payload.pendulum(1.8).locked(0.0)
    a = _loop(r1, pend, nominal, seed=3, events=DIST_EVENTS)
    b = _loop(r1, pend, nominal, seed=3, events=DIST_EVENTS)
    c = _loop(r1, pend, nominal, seed=4, events=DIST_EVENTS)
    np.testing.assert_array_equal(a.signals.data, b.signals.data)
    assert a.events == b.events
    # Another seed: other sensor noise, so other measurements and other torques.
    assert not np.array_equal(a.signals["y_payload_position_m"], c.signals["y_payload_position_m"])
    assert not np.array_equal(a.signals["torque_applied_n_m"], c.signals["torque_applied_n_m"])


def test_nominal_rejects_a_tip_impulse_with_the_pendulum_locked(r1, nominal):
    log = _loop(r1, fa.Payload.pendulum(1.8).locked(0.0), nominal, duration_s=6.0, events=(Impulse(1.0, 0.2),))
    s = log.signals
    assert np.all(np.isfinite(s.data))
    err, t = s["payload_error_m"], s.t
    before = np.max(np.abs(err[t < 1.0]))
    peak = np.max(np.abs(err[(t >= 1.0) & (t < 2.0)]))
    late = np.max(np.abs(err[t >= 5.0]))
    # The impulse moves the payload well beyond the noise level, and the loop brings it back to that level:
    assert peak > 5 * before
    assert late < 2 * before + 2e-4
    assert late < 0.2 * peak
    assert np.all(s["pendulum_angle_rad"] == 0.0)  # locked at 0 all along


class PendulumAltered(TruthPlant):
    """The same plant, but what the sensors (and the log) are told about the pendulum is garbage."""

    def outputs(self):
        out = super().outputs()
        out["phi"] = out["phi"] + 0.5 * math.sin(7.0 * self.t) + 1.0
        return out


def test_the_pendulum_angle_never_reaches_the_controller(r1, nominal):
    pend = fa.Payload.pendulum(1.8).locked(0.3)
    runs = {}
    for label, plant_cls, sensors in [
        ("truth", TruthPlant, r1.sensors),
        ("phi altered", PendulumAltered, r1.sensors),
        ("pot noise x100", TruthPlant, r1.sensors.replace(pendulum_noise_rad=0.3)),
    ]:
        spy = Spy(nominal)
        log = _loop(r1, pend, spy, events=(Release(0.5), Impulse(1.0, 0.2), SetPoint(1.5, 0.1)),
                    plant_cls=plant_cls, sensors=sensors)
        runs[label] = (spy.inputs(), log.signals)
    seen, s = runs["truth"]
    # The controller got exactly the logged measurement y = controller_outputs(reading) and the set point.
    np.testing.assert_array_equal(seen[:, :3], np.column_stack([s[c] for c in Y_COLUMNS]))
    np.testing.assert_array_equal(seen[:, 3], s["setpoint_rad"])
    for label in ("phi altered", "pot noise x100"):
        other_seen, other = runs[label]
        # What the pendulum sensor shows (and, for the altered plant, the logged angle) changed ...
        assert not np.allclose(other["potentiometer_rad"], s["potentiometer_rad"], atol=0.01)
        # ... and nothing the controller was given changed, to the bit.
        np.testing.assert_array_equal(other_seen, seen)
        np.testing.assert_array_equal(other["torque_applied_n_m"], s["torque_applied_n_m"])


def test_vision_dropout_burst_gives_nan_and_no_crash(r1, nominal):
    spy = Spy(nominal)
    events = (Impulse(0.5, 0.2), VisionDropout(1.0, 0.5))
    log = _loop(r1, fa.Payload.rigid(), spy, duration_s=4.0, events=events)
    s = log.signals
    lost = s["vision_valid"] == 0
    assert lost.sum() == 30  # 0.5 s at 60 Hz: samples 60..89
    np.testing.assert_array_equal(np.nonzero(lost)[0], np.arange(60, 90))
    seen = spy.inputs()
    assert np.all(np.isnan(seen[lost, 1:3])) and np.all(np.isfinite(seen[~lost]))
    assert np.all(np.isfinite(s["torque_applied_n_m"]))
    ev = [e for e in log.events if e.kind == "vision_dropout"]
    assert len(ev) == 1 and ev[0].details["n_samples"] == 30 and isinstance(ev[0].event, VisionDropout)
    assert np.max(np.abs(s["payload_error_m"][s.t > 3.5])) < 2e-3


def test_random_dropped_frames_do_not_crash(r1, nominal):
    sensors = r1.sensors.replace(vision_dropout_probability=0.2)
    log = _loop(r1, fa.Payload.pendulum(1.8).locked(0.0), nominal, duration_s=4.0, sensors=sensors,
                events=(Impulse(0.5, 0.2),))
    s = log.signals
    lost = s["vision_valid"] == 0
    assert 0.1 < lost.mean() < 0.3
    assert np.all(np.isnan(s["y_payload_position_m"][lost]))
    assert np.all(np.isfinite(s["torque_applied_n_m"]))
    assert np.max(np.abs(s["payload_error_m"][s.t > 3.0])) < 3e-3


def test_release_and_slew_start_at_their_sample(r1, nominal):
    log = _loop(r1, fa.Payload.pendulum(1.8).locked(math.pi / 4), nominal, duration_s=3.0,
                events=(Release(2.0), SetPoint(2.0, 0.4)))
    s = log.signals
    k = 120  # t = 2.0 s at 60 Hz
    assert s["pendulum_locked"][k - 1] == 1 and s["pendulum_locked"][k] == 0
    assert s["setpoint_rad"][k - 1] == 0.0 and s["setpoint_rad"][k] == 0.4
    np.testing.assert_allclose(s["payload_setpoint_m"][k], 0.4 * (r1.beam.length_m + r1.pad.cg_offset_m))
    # Held at 45° before the release, swinging after it.
    assert np.all(s["pendulum_angle_rad"][:k] == math.pi / 4)
    assert s["pendulum_angle_rad"][-1] < math.pi / 4 - 0.05
    kinds = [(e.kind, e.time_s) for e in log.events]
    assert kinds == [("release", 2.0), ("slew_start", 2.0)]


def test_slew_ends_within_1cm_with_the_locked_payload(r1):
    from flexarm.controllers import make_controller

    ctrl = make_controller("nominal", r1, slew_duration_s=3.0)
    log = _loop(r1, fa.Payload.pendulum(1.8).locked(math.pi / 4), ctrl, duration_s=7.0,
                events=(SetPoint(1.0, 0.4),))
    s = log.signals
    target = s["payload_setpoint_m"][-1]
    assert target == pytest.approx(0.4 * 1.0)
    k_end = round(4.0 * 60)  # end of the 3 s profile
    assert abs(s["payload_position_m"][k_end] - target) < 0.01
    assert np.max(np.abs(s["payload_position_m"][k_end:] - target)) < 0.01
    # The reference is the controller's shaped one: smooth, not the step.
    assert 0.0 < s["reference_rad"][round(2.5 * 60)] < 0.4


class EnergyPlant(TruthPlant):
    """Records the mechanical energy each time the engine reads the plant (once per sample)."""

    def __init__(self, *args, **kwargs):
        self.energies = []
        super().__init__(*args, **kwargs)

    def outputs(self):
        self.energies.append(self.energy())
        return super().outputs()


def test_energy_balance_work_of_the_logged_torque(r1, nominal):
    # No damping anywhere: the only energy source is the motor, whose work over period k is
    # u_k (theta_{k+1} - theta_k) with u_k the applied (held) torque. So E_n - E_0 = sum_k u_k dtheta_k.
    # RK4 loses ~(omega h)^6 / 72 of an undamped mode's energy per step (1 % per step for the 153 Hz fourth
    # mode at h = 1 ms). Two beam modes (17, 41 Hz) and h = 0.25 ms: < 1e-9 per step, 1e-5 over the run.
    arm = r1.replace(timing={"max_integration_step_s": 2.5e-4})
    plant = EnergyPlant(arm, fa.Payload.pendulum(1.8).locked(0.0), damping=False, n_modes=2)
    sens = SensorSuite(r1.sensors, rng=np.random.default_rng(0))
    log = simulate(plant, sens, nominal, duration_s=3.0, events=(SetPoint(0.2, 0.1),))
    s = log.signals
    energy = np.array(plant.energies)
    assert energy.size == len(s)
    work = np.cumsum(s["torque_applied_n_m"][:-1] * np.diff(s["hub_angle_rad"]))
    # The slew does real work: peak kinetic energy 0.5 J (1.875 * 0.1 rad / 3 s)**2 = 5.1e-3 J, J = 2.91 kg m^2
    assert np.max(np.abs(work)) > 3e-3
    np.testing.assert_allclose(energy[1:] - energy[0], work, rtol=0, atol=1e-5 * np.max(np.abs(work)))


class ListReporter:
    """A controller that reports its own decisions in an ``events`` list, and renames itself on a swap."""

    def __init__(self, inner):
        self.inner, self.dt = inner, inner.dt
        self.reset()

    def reset(self):
        self.inner.reset()
        self.k = 0
        self.active_name = "nominal"
        self.events = []

    def _emit(self, ev):
        self.events.append(ev)

    def step(self, y, r):
        if self.k == 100:
            self._emit({"kind": "detection", "pole": complex(-0.1, 11.3)})
        if self.k == 110:
            self._emit({"kind": "swap", "identified_frequency_hz": np.float64(1.85)})
            self.active_name = "bank 1.85 Hz"
        self.k += 1
        return self.inner.step(y, r)


class DrainReporter(ListReporter):
    """The same, through ``drain_events()``."""

    def reset(self):
        super().reset()
        self._pending = []

    def _emit(self, ev):
        self._pending.append(ev)

    def drain_events(self):
        out, self._pending = self._pending, []
        return out


@pytest.mark.parametrize("reporter", [ListReporter, DrainReporter])
def test_controller_events_and_active_name_are_logged(r1, nominal, reporter):
    log = _loop(r1, fa.Payload.rigid(), reporter(nominal), duration_s=2.5)
    ctrl_events = [e for e in log.events if e.source == "controller"]
    assert [e.kind for e in ctrl_events] == ["detection", "swap"]
    assert [e.sample for e in ctrl_events] == [100, 110]
    assert ctrl_events[1].time_s == pytest.approx(110 / 60)
    names = log.signals.active_controller()
    assert set(names[:110]) == {"nominal"} and set(names[110:]) == {"bank 1.85 Hz"}
    assert log.signals.controller_names == ("nominal", "bank 1.85 Hz")


def test_progress_reports_reach_the_end(r1, nominal):
    calls = []
    plant = TruthPlant(r1, fa.Payload.rigid())
    simulate(plant, SensorSuite(r1.sensors, rng=0), nominal, duration_s=2.0, progress=lambda t, d: calls.append((t, d)))
    assert 10 <= len(calls) <= 130
    assert calls[-1] == (pytest.approx(2.0), 2.0)
    assert all(b[0] >= a[0] for a, b in itertools.pairwise(calls))


def test_bad_controllers_and_events_are_refused(r1, nominal):
    plant = TruthPlant(r1, fa.Payload.rigid())
    sens = SensorSuite(r1.sensors, rng=0)

    class WrongRate:
        dt = 0.01

        def reset(self): ...

        def step(self, y, r):
            return 0.0

    class Diverges(WrongRate):
        dt = r1.timing.dt

        def step(self, y, r):
            return math.nan

    with pytest.raises(ParameterError, match="differs from the plant's control period"):
        simulate(plant, sens, WrongRate(), duration_s=1.0)
    with pytest.raises(SimulationError, match="non-finite torque"):
        simulate(plant, sens, Diverges(), duration_s=1.0)
    with pytest.raises(ParameterError, match="rigid payload has no pendulum"):
        simulate(plant, sens, nominal, duration_s=1.0, events=(Release(0.5),))
    with pytest.raises(ParameterError, match="duration_s"):
        simulate(plant, sens, nominal, duration_s=-1.0)
    # a log that would not fit in memory is refused before it is allocated (1e6 s: 10.6 GB at 60 Hz)
    with pytest.raises(ParameterError, match=r"duration_s = 1000000\.0 s is 60,000,001 samples at 60 Hz; the log "
                                             r"holds at most MAX_SAMPLES = 2,000,000"):
        simulate(plant, sens, nominal, duration_s=1e6)
    with pytest.raises(ParameterError, match="time_s"):
        Impulse(-1.0)


@pytest.mark.determinism
def test_closed_loop_stepped_by_hand_is_simulate_bit_for_bit(r1, nominal):
    # simulate is ClosedLoop driven by a controller: the same plant, noise and torques give the same log.
    pend = fa.Payload.pendulum(1.6).locked(0.0)
    events = (*DIST_EVENTS, SetPoint(2.0, 0.1), VisionDropout(1.0, 0.2))
    ref = _loop(r1, pend, nominal, seed=5, events=events)
    loop = ClosedLoop(TruthPlant(r1, pend), SensorSuite(r1.sensors, rng=np.random.default_rng(5)),
                      duration_s=4.0, events=events)
    nominal.reset()
    n_steps = 0
    while not loop.done:
        u = nominal.step(loop.y, loop.setpoint)
        loop.step(u, reference=nominal.reference, controller=nominal.name)
        n_steps += 1
    log = loop.log()
    assert n_steps == loop.n_samples == len(ref.signals) == 241
    assert log.signals.data.tobytes() == ref.signals.data.tobytes()
    assert log.events == ref.events
    assert log.signals.controller_names == ref.signals.controller_names


def test_closed_loop_state_per_sample_and_misuse(r1):
    loop = ClosedLoop(TruthPlant(r1, fa.Payload.rigid()), SensorSuite(r1.sensors, rng=0), duration_s=0.5,
                      events=(VisionDropout(0.1, 0.05), SetPoint(0.2, 0.3)))
    seen = []
    while not loop.done:
        seen.append((loop.sample, loop.time_s, loop.y.copy(), loop.setpoint, loop.reading.vision_valid))
        loop.step(1.5 * (-1) ** loop.sample * 20.0)  # beyond the 10 N·m limit: logged as commanded, applied clipped
    assert [s[0] for s in seen] == list(range(31))
    lost = [k for k, _, y, _, valid in seen if not valid]
    # VisionDropout(0.1 s, 0.05 s) at 60 Hz: samples 6, 7, 8 (t = 0.100, 0.117, 0.133 s); NaN in y[1:] there
    assert lost == [6, 7, 8]
    assert all(np.isnan(seen[k][2][1:]).all() and np.isfinite(seen[k][2][0]) for k in lost)
    assert [s[3] for s in seen][11:13] == [0.0, 0.3]  # SetPoint at 0.2 s: sample 12
    sig = loop.log().signals
    np.testing.assert_array_equal(np.abs(sig["torque_command_n_m"]), 30.0)
    np.testing.assert_array_equal(np.abs(sig["torque_applied_n_m"]), 10.0)
    np.testing.assert_array_equal(loop.row(), sig.data[-1])
    with pytest.raises(SimulationError, match="the run is over"):
        loop.step(0.0)
    fresh = ClosedLoop(TruthPlant(r1, fa.Payload.rigid()), SensorSuite(r1.sensors, rng=0), duration_s=0.5)
    with pytest.raises(SimulationError, match="finite"):
        fresh.step(math.inf)
    with pytest.raises(IndexError, match="has not been stepped"):
        fresh.row()
    with pytest.raises(ParameterError, match="sensors must be a SensorSuite"):
        ClosedLoop(TruthPlant(r1, fa.Payload.rigid()), None, duration_s=0.5)
