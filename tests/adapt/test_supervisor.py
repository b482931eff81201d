"""The supervisor as a pure function: decide(state, evidence) on fabricated evidence, like confirm() is tested."""

import dataclasses
import math

import pytest

from flexarm.adapt import (
    Bank,
    Latch,
    Mode,
    ModelFree,
    PayloadEstimate,
    Reidentify,
    SaturationFallback,
    SupervisorSettings,
    SupervisorState,
    decide,
)
from flexarm.adapt.events import Detect, Fallback, Revert
from flexarm.adapt.supervisor import (
    Candidacy,
    EspritEvidence,
    EstimateWorked,
    FallBack,
    FitTaken,
    RevertToNominal,
    Saturation,
    SwapIn,
    Tick,
    listening,
)
from flexarm.errors import ParameterError

DT = 1 / 60


def esprit(f_hz=1.8, snr=20.0, t=10.0):
    return EspritEvidence(pole_re=-0.1, pole_im=2 * math.pi * f_hz, damped_frequency_hz=f_hz, damping=0.01, snr=snr,
                          window_start_s=t - 4.0, window_end_s=t, confirming_fit_times_s=(t,), detector=0,
                          esprit_frequency_hz=f_hz)


def estimate(f_hz=1.8, rel_sigma=0.005, amplitude=0.1, edge=False):
    return PayloadEstimate(frequency_hz=f_hz, sigma_hz=rel_sigma * f_hz, log_likelihood=0.0, chi2=300.0,
                           n_residuals=300, n_parameters=18, n_samples=100, duration_s=1.5, band_hz=(1.0, 3.0),
                           at_band_edge=edge, converged=True, evaluations=25, names=("frequency_hz",),
                           values=(f_hz,), sigmas=(rel_sigma * f_hz,), pendulum_amplitude_rad=amplitude)


def fit(k, *, held=True, any_held=None, f=1.8, confirmed=None, order=6):
    return FitTaken(sample=k, dt=DT, detector=0, held=held, any_held=held if any_held is None else any_held,
                    candidate_frequency_hz=f if held else None, confirmed=confirmed, order=order)


def worked(k, *, confirmed=None, believed=None, last=None):
    return EstimateWorked(sample=k, dt=DT, confirmed=confirmed, believed=believed, last=last)


def test_a_candidate_then_a_believed_agreeing_estimate_swaps():
    st = SupervisorSettings()
    state, d = decide(SupervisorState(), fit(600), st)
    assert state.mode is Mode.CANDIDATE and d == Candidacy(1.8)  # the grid bank: run its controller
    state, d = decide(state, worked(601, confirmed=esprit(), believed=None), st)
    assert d is None and state.confirmed_s == pytest.approx(601 * DT)  # confirmed, waiting for the estimate
    state, d = decide(state, worked(610, confirmed=esprit(), believed=estimate(1.75)), st)
    assert isinstance(d, SwapIn) and isinstance(d.detect, Detect)
    assert d.detect.time_s == 610 * DT and d.detect.identified_frequency_hz == 1.75  # f̂, not ESPRIT's
    assert d.detect.sigma_hz == pytest.approx(0.005 * 1.75) and d.detect.esprit_frequency_hz == 1.8
    assert state == SupervisorState(mode=Mode.ADAPTED, switched_s=610 * DT, confirmed_s=None)


def test_an_estimate_that_disagrees_with_esprit_does_not_swap():
    # agreement 0.15: ESPRIT's 1.8 Hz against f̂ = 2.2 Hz (|1.8 / 2.2 - 1| = 0.18) is no swap; 2.0 Hz (0.10) is.
    state = SupervisorState(mode=Mode.CANDIDATE)
    _, d = decide(state, worked(600, confirmed=esprit(1.8), believed=estimate(2.2)))
    assert d is None
    _, d = decide(state, worked(600, confirmed=esprit(1.8), believed=estimate(2.0)))
    assert isinstance(d, SwapIn)


def test_no_swap_without_a_confirmed_candidate_or_within_the_dwell():
    state = SupervisorState(mode=Mode.CANDIDATE, confirmed_s=5.0)
    new, d = decide(state, worked(600, confirmed=None, believed=estimate()))
    assert d is None and new.confirmed_s is None  # the confirmation is forgotten
    recent = SupervisorState(mode=Mode.CANDIDATE, switched_s=600 * DT - 0.5)  # switched 0.5 s ago, dwell 1 s
    assert decide(recent, worked(600, confirmed=esprit(), believed=estimate())) == (recent, None)
    dwelt = dataclasses.replace(recent, switched_s=600 * DT - 1.0)
    assert isinstance(decide(dwelt, worked(600, confirmed=esprit(), believed=estimate()))[1], SwapIn)
    for mode in (Mode.NOMINAL, Mode.ADAPTED, Mode.HELD):  # only a held candidate swaps
        s = SupervisorState(mode=mode)
        assert decide(s, worked(600, confirmed=esprit(), believed=estimate())) == (s, None)


def test_the_model_free_route_waits_for_its_patience_and_a_plausible_swing():
    mf = ModelFree(patience_s=1.0, min_swing_rad=math.radians(2.0), min_snr=10.0)
    st = SupervisorSettings(model_free=mf)
    swing = estimate(1.85, rel_sigma=0.1, amplitude=math.radians(5.0))  # not believed, but a swing near 1.8 Hz
    state = SupervisorState(mode=Mode.CANDIDATE, confirmed_s=600 * DT)
    assert decide(state, worked(659, confirmed=esprit(), last=swing), st)[1] is None  # 0.98 s: not yet
    _, d = decide(state, worked(660, confirmed=esprit(), last=swing), st)
    assert isinstance(d, SwapIn) and d.detect.identified_frequency_hz == 1.8  # ESPRIT's own frequency
    assert math.isnan(d.detect.sigma_hz) and d.detect.record_s == 0.0 and d.detect.estimate_evaluations == 0
    late = worked(700, confirmed=esprit(), last=swing)
    for bad in (worked(700, confirmed=esprit(snr=9.0), last=swing),  # too weak for ESPRIT alone
                worked(700, confirmed=esprit(), last=dataclasses.replace(swing, pendulum_amplitude_rad=0.01)),
                worked(700, confirmed=esprit(), last=dataclasses.replace(swing, at_band_edge=True)),
                worked(700, confirmed=esprit(), last=estimate(2.3, amplitude=0.1)),  # no pendulum near 1.8 Hz
                worked(700, confirmed=esprit(), last=None)):
        assert decide(state, bad, st)[1] is None
    assert decide(state, late, SupervisorSettings(model_free=None))[1] is None  # the route switched off


def test_a_candidate_that_vanishes_returns_to_nominal_and_stops_the_candidate_controller():
    state, _ = decide(SupervisorState(), fit(600))
    state, d = decide(state, fit(602, held=False, any_held=True))  # another detector still holds one
    assert state.mode is Mode.CANDIDATE and d is None
    state, d = decide(state, fit(604, held=False, any_held=False))
    assert state.mode is Mode.NOMINAL and d == Candidacy(None)
    # on demand no candidate controller runs before the swap
    _, d = decide(SupervisorState(), fit(600), SupervisorSettings(bank=Bank.ON_DEMAND))
    assert d is None


def test_policies_after_a_swap():
    adapted = SupervisorState(mode=Mode.ADAPTED, switched_s=10.0)
    assert listening(adapted, SupervisorSettings(policy=Latch()), 4.0) is None  # latched: the fits decide nothing
    reid = SupervisorSettings(policy=Reidentify(min_snr=50.0))
    assert listening(adapted, reid, 4.0) == 50.0 and listening(SupervisorState(), reid, 4.0) == 4.0
    k = round(12.0 / DT)
    state, d = decide(adapted, fit(k, confirmed=esprit(snr=200.0), order=8), reid)
    assert isinstance(d, RevertToNominal) and isinstance(d.revert, Revert)
    assert d.revert.order == 8 and d.revert.snr == 200.0 and d.revert.controller == "nominal"
    assert state.mode is Mode.NOMINAL and state.switched_s == k * DT
    soon = round(10.5 / DT)  # within the dwell of the swap: no revert
    assert decide(adapted, fit(soon, confirmed=esprit(snr=200.0)), reid) == (adapted, None)
    assert decide(adapted, fit(k, confirmed=None), reid) == (adapted, None)  # held, not yet confirmed


def test_the_saturation_fallback_holds_and_doubles_its_hold():
    fb = SaturationFallback(window_s=0.2, fraction=0.5, hold_s=2.0)
    st = SupervisorSettings(fallback=fb)
    adapted = SupervisorState(mode=Mode.ADAPTED, switched_s=10.0)
    assert decide(adapted, Saturation(sample=700, dt=DT, fraction=None, samples_since_swap=5), st) == (adapted, None)
    assert decide(adapted, Saturation(sample=700, dt=DT, fraction=0.4, samples_since_swap=20), st)[1] is None
    state, d = decide(adapted, Saturation(sample=700, dt=DT, fraction=0.6, samples_since_swap=20), st)
    assert isinstance(d, FallBack) and isinstance(d.fallback, Fallback)
    assert d.fallback.hold_s == 2.0 and d.fallback.time_s == 701 * DT and d.fallback.window_s == 12 * DT
    assert state.mode is Mode.HELD and state.hold_until_s == 701 * DT + 2.0 and state.fallbacks == 1
    # the hold ends at its time: back to a candidate if one is held, else nominal
    assert decide(state, Tick(sample=701 + 119, dt=DT, candidate_held=True))[0].mode is Mode.HELD
    assert decide(state, Tick(sample=701 + 120, dt=DT, candidate_held=True))[0].mode is Mode.CANDIDATE
    assert decide(state, Tick(sample=701 + 120, dt=DT, candidate_held=False))[0].mode is Mode.NOMINAL
    again = dataclasses.replace(state, mode=Mode.ADAPTED)
    _, d = decide(again, Saturation(sample=900, dt=DT, fraction=1.0, samples_since_swap=20), st)
    assert d.fallback.hold_s == 4.0  # doubled
    # ten holds (of the last one, 2 s) without a fallback forget the doubling
    calm = Saturation(sample=2000, dt=DT, fraction=0.0, samples_since_swap=round(20.0 / DT))
    assert decide(again, calm, st)[0].fallbacks == 0
    off = SupervisorSettings(fallback=None)
    assert decide(adapted, Saturation(sample=700, dt=DT, fraction=1.0, samples_since_swap=20), off) == (adapted, None)


def test_decide_refuses_what_is_not_evidence():
    with pytest.raises(ParameterError, match="evidence must be a Tick, FitTaken, EstimateWorked or Saturation"):
        decide(SupervisorState(), {"kind": "swap"})
