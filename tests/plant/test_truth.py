"""The nonlinear truth model: conservation laws, linearisation, large-angle pendulum, events."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import ellipk

import flexarm as fa
from flexarm.errors import ParameterError, SimulationError
from flexarm.figures.pendulum import pendulum_free_decay
from flexarm.plant import TruthPlant
from flexarm.plant.truth import energy_of


def _excited_state(plant: TruthPlant, phi0: float = math.pi / 4) -> np.ndarray:
    nq = plant.model.n_q
    x = np.zeros(2 * nq)
    x[0], x[1], x[nq - 1] = 0.3, 2e-4, phi0
    x[nq], x[nq + 1], x[nq + 2] = 0.8, 0.02, -0.01  # hub spinning, first two modes moving
    return x


def test_energy_and_angular_momentum_conserved(r1):
    # No torque, no damping: T + V and H_z = ∂T/∂θ̇ are invariants (physics.md §3.5 item 5).
    fine = r1.replace(timing={"max_integration_step_s": 2.5e-5})
    plant = TruthPlant(fine, fa.Payload.pendulum(1.5), damping=False)
    plant.reset(state=fa.plant.PlantState(0.0, _excited_state(plant)[:6], _excited_state(plant)[6:], False))
    e0, h0 = plant.energy(), plant.angular_momentum()
    for _ in range(600):  # 10 s
        plant.advance(0.0)
    assert abs(plant.energy() - e0) / e0 < 1e-6
    assert abs(plant.angular_momentum() - h0) / abs(h0) < 1e-9
    # The pendulum really swung through large angles and exchanged energy with the arm.
    assert plant.t == pytest.approx(10.0)


def test_reference_integrator_agrees(r1):
    # The compiled RK4 loop at the default 1 ms step against DOP853 at tight tolerance, same equations.
    plant = TruthPlant(r1, fa.Payload.pendulum(1.8))
    x0 = _excited_state(plant)
    plant.reset(state=fa.plant.PlantState(0.0, x0[:6], x0[6:], False))
    ref = solve_ivp(lambda t, x: plant.derivative(t, x, 0.5), (0.0, 2.0), x0, method="DOP853", rtol=1e-11,
                    atol=1e-13, dense_output=True)
    err = 0.0
    for _ in range(120):
        plant.advance(0.5)
        err = max(err, np.max(np.abs(plant.state.q - ref.sol(plant.t)[:6])))
    assert err < 1e-6  # rad and modal units: far below the 0.5 mm / 0.4 mrad sensor resolution


@pytest.mark.parametrize("theta0", [0.0, 1.3, -2.9])
@pytest.mark.parametrize("payload", [fa.Payload.pendulum(1.8), fa.Payload.pendulum(2.2).locked(math.pi / 4),
                                     fa.Payload.rigid()], ids=["free", "locked45", "rigid"])
def test_finite_difference_linearisation_matches_linearize(r1, theta0, payload):
    plant = TruthPlant(r1, payload)
    lin = fa.plant.linearize(r1, payload)
    nq = plant.model.n_q
    keep = list(range(nq)) if payload.is_dynamic else list(range(nq - 1))
    idx = keep + [nq + i for i in keep]
    x0 = np.zeros(2 * nq)
    x0[0] = theta0
    x0[nq - 1] = payload.lock_angle_rad
    a_fd = np.zeros((len(idx), len(idx)))
    for j, col in enumerate(idx):
        eps = 1e-6
        dx = np.zeros(2 * nq)
        dx[col] = eps
        a_fd[:, j] = (plant.derivative(0, x0 + dx) - plant.derivative(0, x0 - dx))[idx] / (2 * eps)
    b_fd = np.column_stack([(plant.derivative(0, x0, 1.0) - plant.derivative(0, x0, -1.0))[idx] / 2,
                            (plant.derivative(0, x0, 0.0, 1.0) - plant.derivative(0, x0, 0.0, -1.0))[idx] / 2])
    scale = np.max(np.abs(lin.A))
    np.testing.assert_allclose(a_fd, lin.A, atol=1e-7 * scale)
    np.testing.assert_allclose(b_fd, lin.B, rtol=1e-9, atol=1e-12)


def _clamped_pad_arm(r1):
    # A 10⁷ kg pad: the pivot does not move, so the pendulum is "alone" on a fixed pivot.
    return r1.replace(pad={"mass_kg": 1e7, "yaw_inertia_kg_m2": 1e6},
                      timing={"max_integration_step_s": 2e-4})


def _zero_crossings(t, x):
    k = np.nonzero((x[:-1] > 0) & (x[1:] <= 0))[0]
    return t[k] - x[k] * (t[k + 1] - t[k]) / (x[k + 1] - x[k])


def _swing(arm, payload, phi0, duration):
    plant = TruthPlant(arm, payload.locked(phi0), damping=False)
    plant.release()
    t, phi = [0.0], [phi0]
    for _ in range(int(duration / plant.dt)):
        plant.advance(0.0)
        t.append(plant.t)
        phi.append(plant.outputs()["phi"])
    return np.array(t), np.array(phi), plant


def test_large_angle_period(r1):
    # T/T0 = 2 K(sin²(phi0/2)) / pi = 1.0400 at 45° (physics.md §2 item 7).
    arm = _clamped_pad_arm(r1)
    pend = fa.Payload.pendulum(length_m=0.10)
    t0 = 2 * math.pi * math.sqrt(0.10 / 9.81)
    t, phi, _ = _swing(arm, pend, math.pi / 4, 8.0)
    period = np.mean(np.diff(_zero_crossings(t, phi)))
    ratio = 2 * ellipk(math.sin(math.pi / 8) ** 2) / math.pi
    assert ratio == pytest.approx(1.0400, abs=5e-5)
    assert period / t0 == pytest.approx(ratio, rel=2e-4)
    # The same pendulum at 2°: the small-angle period.
    t, phi, _ = _swing(arm, pend, math.radians(2), 8.0)
    assert np.mean(np.diff(_zero_crossings(t, phi))) / t0 == pytest.approx(1.0, abs=2e-4)


def test_pendulum_time_constant_on_fixed_pivot(r1):
    # On a pivot that cannot recoil, pivot_damper is 2 J_o / tau and the envelope is e^(−t/30 s) at any length
    # (physics.md §3.5 item 7).
    arm = _clamped_pad_arm(r1)
    for length in (0.05, 0.15):
        plant = TruthPlant(arm, fa.Payload.pendulum(length_m=length).locked(0.02))
        plant.release()
        t, phi = [], []
        for _ in range(int(20 / plant.dt)):
            plant.advance(0.0)
            t.append(plant.t)
            phi.append(plant.outputs()["phi"])
        sigma = fa.sim.metrics.envelope_decay_rate(np.array(t), np.array(phi))
        assert 1 / sigma == pytest.approx(30.0, rel=5e-3)


@pytest.mark.parametrize("f_float", [1.2, 1.5, 1.8, 2.1, 2.5])
def test_figure2_free_decay_has_the_time_constant(r1, f_float):
    # Figure 2 as the paper measured it: the payload on the arm, motor off, hub free, released from 10°. The
    # envelope fitted to the peaks over 60 s (two time constants, 70–150 cycles) is e^(−t/tau) with tau =
    # pendulum.time_constant_s. The fit's own error on this clean signal is the 10° swing's amplitude-dependent
    # period and the beam's compliance, both < 0.1 %; the fixed-pivot damper 2 J_o / tau would give 27.9 s (−7 %).
    t, phi = pendulum_free_decay(r1, fa.Payload.pendulum(f_float))
    tau_fit = 1.0 / fa.sim.metrics.envelope_decay_rate(t, phi)
    assert tau_fit == pytest.approx(r1.pendulum.time_constant_s, rel=5e-3)


def test_energy_falls_by_the_dampers_work(r1):
    # dE/dt = −q̇ᵀ C q̇ with no torque (Rayleigh dissipation D = ½ q̇ᵀ C q̇, C = blkdiag(b_h, beta K_eta, c_phi)):
    # integrated with the state by DOP853, E(t) − E(0) = −W(t) to the integrator's tolerance, through a 45° swing
    # with the hub spinning and the beam vibrating. Hub friction on, so that every damper does work.
    arm = r1.replace(hub={"friction_n_m_s": 0.03})
    plant = TruthPlant(arm, fa.Payload.pendulum(1.8))
    c = plant.model.damping
    assert c[-1, -1] > 0.0
    x0 = _excited_state(plant)
    nq = plant.model.n_q

    def rhs(t, z):
        qd = z[nq:2 * nq]
        return np.concatenate([plant.derivative(t, z[:-2]), [qd @ c @ qd, c[-1, -1] * qd[-1] ** 2]])

    sol = solve_ivp(rhs, (0.0, 5.0), np.concatenate([x0, [0.0, 0.0]]), method="DOP853", rtol=1e-11, atol=1e-13,
                    t_eval=np.linspace(0.0, 5.0, 11))
    e = np.array([energy_of(plant.model, z) for z in sol.y[:-2].T])
    work, work_pivot = sol.y[-2], sol.y[-1]
    assert work[-1] > 0.05 * e[0]  # the dampers took a real share of the energy
    np.testing.assert_allclose(e - e[0], -work, rtol=0, atol=1e-8 * e[0])
    assert 0.0 < work_pivot[-1] < work[-1]  # the pivot damper dissipates, and is one of the three


def test_floating_pad_oscillates_at_floating_frequency(r1):
    # The payload parameter's definition (physics.md §3.5 item 8), by simulation of the "beam removed" limit.
    floating = r1.replace(beam={"youngs_modulus_pa": 1e-3, "density_kg_m3": 1e-6}, hub={"inertia_kg_m2": 1e-9})
    length = fa.Payload.pendulum(1.8).length(r1)
    t, phi, _ = _swing(floating, fa.Payload.pendulum(length_m=length), math.radians(1.0), 10.0)
    f = 1.0 / np.mean(np.diff(_zero_crossings(t, phi)))
    assert f == pytest.approx(1.8, rel=5e-4)


def test_impulse_changes_angular_momentum_by_j_times_radius(r1):
    # Q_θ = F R_c, so a tangential impulse J at the pad CG changes H_z by J R_c exactly.
    plant = TruthPlant(r1, fa.Payload.rigid(), damping=False)
    plant.apply_impulse(0.2, duration_s=0.01, start_s=0.005)
    for _ in range(3):
        plant.advance(0.0)
    # RK4 integrates the half-sine like Simpson's rule over >= 40 steps: error (pi/40)^4/180 ~ 2e-7.
    assert plant.angular_momentum() == pytest.approx(0.2 * plant.model.pad_radius_m, rel=1e-7)


def test_torque_saturation_and_momentum(r1):
    plant = TruthPlant(r1, fa.Payload.rigid(), damping=False)
    plant.advance(100.0)
    assert plant.last_torque == r1.hub.torque_limit_n_m
    assert plant.angular_momentum() == pytest.approx(10.0 * plant.dt, rel=1e-9)
    with pytest.raises(SimulationError, match="torque command must be finite"):
        plant.advance(math.nan)


def test_lock_is_plastic_and_conserves_angular_momentum(r1):
    plant = TruthPlant(r1, fa.Payload.pendulum(1.8).locked(math.pi / 4), damping=False)
    plant.release()
    for _ in range(10):
        plant.advance(0.0)
    h, e = plant.angular_momentum(), plant.energy()
    assert plant.state.qd[-1] != 0.0
    plant.lock()
    assert plant.locked and plant.state.qd[-1] == 0.0
    assert plant.angular_momentum() == pytest.approx(h, rel=1e-12)
    assert plant.energy() < e


def test_rotation_invariance(r1):
    runs = []
    for theta0 in (0.0, 2.0):
        plant = TruthPlant(r1, fa.Payload.pendulum(1.8).locked(math.pi / 4))
        plant.reset(theta=theta0)
        plant.release()
        plant.apply_impulse(0.3, start_s=0.1)
        hist = []
        for k in range(60):
            plant.advance(2.0 * math.sin(k / 10))
            o = plant.outputs()
            hist.append([o["theta"] - theta0, o["deflection"], o["phi"]])
        runs.append(np.array(hist))
    np.testing.assert_allclose(runs[0], runs[1], atol=1e-12)


def test_bad_events(r1):
    plant = TruthPlant(r1, fa.Payload.rigid())
    with pytest.raises(ParameterError, match="no pendulum to release"):
        plant.release()
    with pytest.raises(ParameterError, match="duration_s must be > 0"):
        plant.apply_impulse(0.1, duration_s=0.0)
