"""Linear model and natural frequencies against the exact boundary-value problem (physics.md §3.5)."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import flexarm as fa
from flexarm.params import GRAVITY


def exact_frequencies(arm: fa.Apparatus, payload: fa.Payload, hub: str, f_max_hz: float = 50.0) -> np.ndarray:
    """Roots of the 4×4 frequency determinant of hub + Euler–Bernoulli beam + pad (+ pendulum), Hz.

    Y = A cosh bx + B sinh bx + C cos bx + D sin bx; boundary conditions (physics.md §3.5 item 2, a = c = 0):
    Y(0) = 0; EI Y''(0) + J_h w² Y'(0) = 0 (or Y'(0) = 0 clamped); EI Y''(L) − w² J_P Y'(L) = 0;
    EI Y'''(L) + w² M(w) Y(L) = 0 with M(w) = M_p + m w0²/(w0² − w²) for a free pendulum, whose row is
    multiplied by (w0² − w²) to remove the pole.
    """
    ei, rho_a, L = arm.beam.flexural_rigidity, arm.beam.mass_per_length, arm.beam.length_m
    jh, mp, ip, m = arm.hub.inertia_kg_m2, arm.pad.mass_kg, arm.pad.yaw_inertia_kg_m2, arm.pendulum.bob_mass_kg
    w0sq = GRAVITY / payload.length(arm) if payload.is_dynamic else None

    def det(f):
        w = 2 * math.pi * f
        b = (rho_a * w * w / ei) ** 0.25
        ch, sh, c, s = math.cosh(b * L), math.sinh(b * L), math.cos(b * L), math.sin(b * L)
        y_l = np.array([ch, sh, c, s])
        dy_l = b * np.array([sh, ch, -s, c])
        d2y_l = b**2 * np.array([ch, sh, -c, -s])
        d3y_l = b**3 * np.array([sh, ch, s, -c])
        rows = [np.array([1.0, 0, 1, 0])]
        if hub == "clamped":
            rows.append(np.array([0, 1.0, 0, 1]))
        else:
            rows.append(ei * b**2 * np.array([1.0, 0, -1, 0]) + jh * w * w * b * np.array([0, 1.0, 0, 1]))
        rows.append((ei * d2y_l - w * w * ip * dy_l) / (ei * b**2))
        if w0sq is None:
            rows.append((ei * d3y_l + w * w * (mp + m) * y_l) / (ei * b**3))
        else:
            rows.append(((w0sq - w * w) * (ei * d3y_l + w * w * mp * y_l) + w * w * m * w0sq * y_l) / (ei * b**3))
        return np.linalg.det(np.array(rows)) / ch**2

    grid = np.arange(0.3, f_max_hz, 0.002)
    vals = np.array([det(f) for f in grid])
    sign = np.nonzero(vals[:-1] * vals[1:] < 0)[0]
    return np.array([brentq(det, grid[k], grid[k + 1], xtol=1e-12) for k in sign])


def test_exact_reference_reproduces_physics_md(r1):
    # The reference itself against physics.md §3.5 item 3 (REF-MODEL, exact determinant).
    np.testing.assert_allclose(exact_frequencies(r1, fa.Payload.rigid(), "free")[:2], [17.399, 40.674], atol=6e-4)
    np.testing.assert_allclose(exact_frequencies(r1, fa.Payload.rigid(), "clamped")[:2], [3.256, 30.648],
                               atol=6e-4)


@pytest.mark.parametrize("hub", ["free", "clamped"])
def test_locked_frequencies_match_exact(r1, hub):
    exact = exact_frequencies(r1, fa.Payload.rigid(), hub)[:2]
    model = fa.plant.natural_frequencies(r1, fa.Payload.rigid(), hub=hub)[:2]
    np.testing.assert_allclose(model, exact, rtol=1e-3)
    np.testing.assert_allclose(model, {"free": [17.399, 40.674], "clamped": [3.256, 30.648]}[hub], rtol=1e-3)


@pytest.mark.parametrize(("f_float", "attached_hub_free", "attached_hub_clamped"),
                         [(1.2, 1.1857, 1.1383), (1.8, 1.7784, 1.6931), (2.5, 2.4699, 2.3000)])
def test_attached_pendulum_frequencies(r1, f_float, attached_hub_free, attached_hub_clamped):
    pend = fa.Payload.pendulum(f_float)
    free = fa.plant.natural_frequencies(r1, pend, hub="free")
    clamped = fa.plant.natural_frequencies(r1, pend, hub="clamped")
    assert free[0] == pytest.approx(attached_hub_free, rel=1e-3)
    assert clamped[0] == pytest.approx(attached_hub_clamped, rel=1e-3)
    exact = exact_frequencies(r1, pend, "free", f_max_hz=45.0)
    np.testing.assert_allclose(free[:3], exact[:3], rtol=1e-3)


def test_convergence_with_modes(r1):
    # Rayleigh–Ritz: each added mode lowers every frequency toward the exact one (upper bounds).
    exact = exact_frequencies(r1, fa.Payload.rigid(), "free")[:2]
    errors = []
    for n in range(2, 7):
        f = fa.plant.natural_frequencies(r1, fa.Payload.rigid(), n_modes=n)[:2]
        assert np.all(f >= exact * (1 - 1e-9))
        errors.append(f - exact)
    errors = np.array(errors)
    assert np.all(np.diff(errors, axis=0) <= 1e-12)
    assert errors[-1, 0] < 1e-4 * exact[0]


def test_rigid_inertia_and_tip_stiffness(r1):
    lin = fa.plant.linearize(r1, fa.Payload.rigid())
    model = lin.model
    # physics.md §10 item 14: rigid-body inertia about the hub 2.9063 kg·m².
    assert model.mass_const[0, 0] == pytest.approx(2.9063, abs=1e-4)
    # Static tip stiffness with the hub clamped: 3 EI / L³ = 1125.3 N/m (§3.5 item 4).
    k_eta = model.stiffness[1:-1, 1:-1]
    p = model.p_pad[1:-1]
    compliance = p @ np.linalg.solve(k_eta, p)
    assert 1.0 / compliance == pytest.approx(3 * r1.beam.flexural_rigidity / r1.beam.length_m**3, rel=2e-4)


def test_floating_pad_frequency(r1):
    # Beam made massless and limp, hub weightless: the pad floats tangentially, and the pendulum mode
    # must sit at the floating frequency the payload was defined with (physics.md §3.5 item 8).
    floating = r1.replace(beam={"youngs_modulus_pa": 1e-3, "density_kg_m3": 1e-6}, hub={"inertia_kg_m2": 1e-9})
    for f_float in (1.2, 1.8, 2.5):
        # The payload length is that of R1 at f_float; the floating formula depends only on m, M_p, I_p.
        length = fa.Payload.pendulum(f_float).length(r1)
        f = fa.plant.natural_frequencies(floating, fa.Payload.pendulum(length_m=length), n_modes=2)
        assert np.min(np.abs(f - f_float)) < 1e-4 * f_float


def test_linear_model_structure(r1):
    lin = fa.plant.linearize(r1, fa.Payload.pendulum(1.8))
    assert lin.A.shape == (12, 12) and lin.B.shape == (12, 2) and lin.C.shape == (4, 12)
    assert lin.state_names[:6] == ("theta", "eta1", "eta2", "eta3", "eta4", "phi")
    assert lin.output_names == ("theta", "y_pad", "psi_pad", "phi")
    sys = lin.to_control()
    assert sys.nstates == 12 and sys.ninputs == 2 and sys.noutputs == 4
    assert list(sys.input_labels) == ["torque", "force"]
    # One rigid-body pole pair at 0 (a free hub with no friction), every other pole stable.
    poles = lin.poles()
    assert np.sum(np.abs(poles) < 1e-9) == 2
    assert np.all(poles[np.abs(poles) > 1e-9].real < 0)
    # Locked and rigid payloads have no pendulum state; the pendulum output row is zero.
    locked = fa.plant.linearize(r1, fa.Payload.pendulum(1.8).locked(0.0))
    assert locked.A.shape == (10, 10) and not np.any(locked.C[3])
    rigid = fa.plant.linearize(r1, fa.Payload.rigid())
    np.testing.assert_allclose(locked.A, rigid.A)


def test_locked_at_angle_adds_yaw_inertia(r1):
    # Locked at 45°, the bob is l sin 45° off the pivot tangentially: rigid-body inertia + m l² sin²45°.
    pend = fa.Payload.pendulum(1.8)
    length = pend.length(r1)
    m0 = fa.plant.linearize(r1, pend.locked(0.0)).model.locked_mass_matrix(0.0)[0, 0]
    m45 = fa.plant.linearize(r1, pend.locked(math.pi / 4)).model.locked_mass_matrix(math.pi / 4)[0, 0]
    assert m45 - m0 == pytest.approx(r1.pendulum.bob_mass_kg * length**2 * 0.5, rel=1e-12)


def test_bad_arguments(r1):
    with pytest.raises(ValueError, match="hub must be 'free' or 'clamped'"):
        fa.plant.natural_frequencies(r1, fa.Payload.rigid(), hub="pinned")
    with pytest.raises(ValueError, match="n_modes must be a positive integer, got 0"):
        fa.plant.linearize(r1, fa.Payload.rigid(), n_modes=0)
    with pytest.raises(ValueError, match="payload must be a Payload"):
        fa.plant.linearize(r1, 1.8)


def _pendulum_pole(lin):
    # The payload mode: the lightly damped pair below the beam's first mode (physics.md §3.5 item 3, attached,
    # hub free), picked as the pole whose eigenvector is mostly phi.
    ev, vec = np.linalg.eig(lin.A)
    n = lin.A.shape[0] // 2
    share = np.abs(vec[n - 1]) / np.linalg.norm(vec[:n], axis=0)
    upper = ev.imag > 0
    return ev[upper][np.argmax(share[upper])]


@pytest.mark.parametrize("f_float", [1.2, 1.5, 1.8, 2.1, 2.5])
@pytest.mark.parametrize("changes", [{}, {"pendulum": {"bob_mass_kg": 0.6, "time_constant_s": 12.0}},
                                     {"hub": {"inertia_kg_m2": 0.01}, "pad": {"mass_kg": 1.0}}],
                         ids=["R1", "heavy-bob-tau12", "light-arm"])
def test_pendulum_mode_decays_at_the_time_constant(r1, f_float, changes):
    # The assembled payload's free decay (motor off, hub free) has envelope e^(−t/tau): the payload pole of the
    # linear model sits at Re s = −1/tau. pivot_damper's rigid-arm recoil formula neglects the beam's compliance
    # (first pinned-hub mode 17.4 Hz in R1 against a 1.2–2.5 Hz pendulum), worth 3e-4 of sigma in R1; the damper
    # sized for a fixed pivot (2 J_o / tau) misses by the recoil ratio, 7 % in R1, 18 % with the heavy bob.
    arm = r1.replace(**changes)
    tau = arm.pendulum.time_constant_s
    s = _pendulum_pole(fa.plant.linearize(arm, fa.Payload.pendulum(f_float)))
    assert 0.9 * f_float < s.imag / (2 * math.pi) < f_float  # the attached pendulum, recoil-lowered
    assert -1.0 / s.real == pytest.approx(tau, rel=1e-3)


def test_pivot_damper_reduces_to_the_fixed_pivot_damper(r1):
    # c_phi = 2 (J_o − (m l_c R_a)² / J_θθ) / tau; J_θθ → ∞ (a pivot that cannot recoil) gives 2 J_o / tau, and for
    # a point bob on R1 the recoil ratio is M / (M + m) with M = (J_θθ − m R_a²) / R_a² = 2.706 kg.
    m, ell, tau = 0.2, 0.08, 30.0
    j_theta = fa.plant.linearize(r1, fa.Payload.rigid()).model.mass_const[0, 0]
    assert j_theta == pytest.approx(2.906, abs=1e-3)  # physics.md §1.2, bob at the pivot
    c = fa.plant.pivot_damper(tau, j_o=m * ell**2, ml_c=m * ell, pivot_radius_m=1.0, rigid_inertia_kg_m2=j_theta)
    big_m = j_theta - m
    assert c == pytest.approx(2 * m * ell**2 / tau * big_m / (big_m + m), rel=1e-12)
    fixed = fa.plant.pivot_damper(tau, j_o=m * ell**2, ml_c=m * ell, pivot_radius_m=1.0, rigid_inertia_kg_m2=1e12)
    assert fixed == pytest.approx(2 * m * ell**2 / tau, rel=1e-12)
