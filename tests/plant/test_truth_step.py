"""The truth integrator's step is checked against RK4's stability limit on the arm's fastest mode."""

import math

import numpy as np
import pytest

import flexarm as fa
from flexarm.errors import ParameterError

R1 = fa.Apparatus.reference()
PAYLOAD = fa.Payload.pendulum(1.8)


def _fastest(arm):
    return np.max(np.abs(np.linalg.eigvals(fa.plant.linearize(arm, PAYLOAD, 4).A)))


def _energy_ratio(arm, periods=120):
    plant = fa.plant.TruthPlant(arm, PAYLOAD.locked(0.3), damping=False)
    plant.apply_impulse(0.5, start_s=0.0)
    plant.advance(0.0)
    plant.advance(0.0)
    plant.release()
    e0 = plant.energy()
    for _ in range(periods):
        plant.advance(0.0)
    return plant.energy() / e0


def test_a_step_beyond_rk4s_limit_is_refused_naming_the_key():
    with pytest.raises(ParameterError, match=r"timing\.max_integration_step_s = 0\.05 s is too long .* RK4 is "
                                             r"unstable .* needs timing\.max_integration_step_s <= 0\.0026 s"):
        fa.plant.TruthPlant(R1.replace(timing={"max_integration_step_s": 0.05}), PAYLOAD)


def test_the_limit_is_rk4s_on_the_imaginary_axis():
    # Undamped, the plant's eigenvalues are ±iω; RK4's amplification |R(iωh)| <= 1 exactly for ωh <= 2√2.
    undamped = R1.replace(beam={"damping_beta_s": 0.0}, hub={"friction_n_m_s": 0.0},
                          pendulum={"time_constant_s": 1e5})
    limit = 2 * math.sqrt(2) / _fastest(undamped)
    inside = undamped.replace(timing={"max_integration_step_s": 0.97 * limit})
    ratio = _energy_ratio(inside)
    assert np.isfinite(ratio) and ratio < 1.0 + 1e-9  # RK4 inside its region only loses energy
    with pytest.raises(ParameterError, match=r"timing\.max_integration_step_s"):
        fa.plant.TruthPlant(undamped.replace(timing={"max_integration_step_s": 1.03 * limit}), PAYLOAD)
