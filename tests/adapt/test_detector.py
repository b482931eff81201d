"""The detector's confirmation rule, on fabricated ESPRIT fits with known poles."""

import math

import numpy as np
import pytest

from flexarm.adapt import Candidate, CriticalRegion, Detector, confirm
from flexarm.adapt.detector import accepted_poles
from flexarm.errors import ParameterError
from flexarm.ident import ModalFit

REGION = CriticalRegion(f_lo_hz=1.0, f_hi_hz=3.0, zeta_lo=-0.05, zeta_hi=0.1)
DET = Detector(window_s=4.0, block_rows=8, min_snr=3.0, confirmations=2, confirm_tolerance=0.1)
DT = 0.05


def pole(f_hz: float, zeta: float) -> complex:
    """The continuous pole of damped frequency f_hz (Hz) and damping ratio zeta."""
    wd = 2 * math.pi * f_hz
    return complex(-zeta * wd / math.sqrt(1 - zeta**2), wd)


def fit(poles, snr, near_nyquist=None) -> ModalFit:
    """A ModalFit holding exactly these poles (rad/s) and SNRs; every other field consistent and inert."""
    s = np.asarray(poles, dtype=complex)
    n = s.size
    z = np.exp(s * DT)
    mag = np.abs(s)
    return ModalFit(z=z, s=s, frequency_hz=mag / (2 * math.pi), damping=-s.real / mag,
                    mode_shapes=np.ones((3, n), dtype=complex), snr=np.asarray(snr, dtype=float),
                    stable=np.zeros(n, bool),
                    near_nyquist=np.zeros(n, bool) if near_nyquist is None else np.asarray(near_nyquist),
                    near_dc=np.zeros(n, bool),
                    confident=np.zeros(n, bool), z_all=z, A=np.diag(z), C=np.ones((3, n)),
                    singular_values=np.ones(2 * n), noise_floor=1.0, n_significant=2 * n, order=2 * n,
                    block_rows=8, dt=DT, solver="ls", n_columns=100, input_rank=0)


def test_a_lightly_damped_pole_in_the_region_above_the_snr_is_a_candidate():
    f = fit([pole(1.8, 0.02), pole(19.0, 0.01), pole(1.5, 0.3)], [5.0, 50.0, 40.0])
    inside, accepted = accepted_poles(f, REGION, min_snr=3.0)
    # 1.8 Hz at ζ 2 %: in the region; 19 Hz (a beam mode) and ζ 30 % (a well-damped pole): outside
    assert inside.tolist() == [True, False, False]
    assert accepted.tolist() == [True, False, False]
    cands = confirm((), f, 10.0, REGION, DET)
    assert len(cands) == 1
    assert cands[0].s == pytest.approx(pole(1.8, 0.02)) and cands[0].snr == 5.0 and cands[0].time_s == 10.0
    assert cands[0].damping == pytest.approx(0.02)


def test_below_the_snr_or_at_nyquist_is_no_candidate_and_clears_the_run():
    first = confirm((), fit([pole(1.8, 0.02)], [5.0]), 10.0, REGION, DET)
    assert confirm(first, fit([pole(1.8, 0.02)], [2.9]), 10.1, REGION, DET) == ()
    assert confirm(first, fit([pole(1.8, 0.02)], [9.0], near_nyquist=[True]), 10.1, REGION, DET) == ()
    assert confirm(first, fit([pole(1.8, 0.02)], [5.0]), 10.1, REGION, DET, min_snr=50.0) == ()


def test_consecutive_consistent_fits_confirm_and_a_jump_restarts_the_run():
    c = ()
    c = confirm(c, fit([pole(1.80, 0.02)], [5.0]), 10.0, REGION, DET)
    c = confirm(c, fit([pole(1.85, 0.02)], [6.0]), 10.1, REGION, DET)  # 2.8 % away: within 10 %
    assert len(c) == DET.confirmations  # confirmed
    c = confirm(c, fit([pole(2.2, 0.02)], [7.0]), 10.2, REGION, DET)  # 19 % away: a new run
    assert len(c) == 1 and c[0].s.imag == pytest.approx(2 * math.pi * 2.2)


def test_the_strongest_of_several_critical_poles_is_taken():
    c = confirm((), fit([pole(1.5, 0.02), pole(2.0, 0.01)], [4.0, 8.0]), 10.0, REGION, DET)
    assert c[0].snr == 8.0 and c[0].s.imag == pytest.approx(2 * math.pi * 2.0)


def test_candidates_are_immutable_and_the_input_is_untouched():
    c0 = (Candidate(time_s=9.9, s=pole(1.8, 0.02), damping=0.02, snr=5.0),)
    c1 = confirm(c0, fit([pole(1.8, 0.02)], [5.0]), 10.0, REGION, DET)
    assert len(c0) == 1 and len(c1) == 2 and c1[0] is c0[0]


def test_detector_rejects_bad_settings():
    with pytest.raises(ParameterError, match="every must be a positive integer"):
        Detector(window_s=4.0, block_rows=8, min_snr=3.0, confirmations=1, confirm_tolerance=0.1, every=0)
    with pytest.raises(ParameterError, match="confirm_tolerance must be in"):
        Detector(window_s=4.0, block_rows=8, min_snr=3.0, confirmations=1, confirm_tolerance=1.5)
