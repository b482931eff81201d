"""The typed events: the dicts they serialise to (the shape events.json keeps) and how the engine reads them."""

from collections.abc import Mapping

import pytest

from flexarm.adapt.events import (
    ControllerEvent,
    Detect,
    Disturbance,
    Fallback,
    ModelDetect,
    ModelRevert,
    ModelSwap,
    Revert,
    RlsDetect,
    Swap,
)
from flexarm.errors import SimulationError
from flexarm.sim.engine import event_dict


def test_the_baselines_events_serialise_to_the_dicts_they_used_to_log():
    # the keys, their order and the values of the dicts the baselines appended before they were typed
    assert RlsDetect(time_s=2.5, identified_frequency_hz=1.8, pole_re=-0.3, pole_im=11.0, damping=0.027,
                     order=4, window_s=6.0).to_dict() == {
        "time_s": 2.5, "kind": "detect", "identified_frequency_hz": 1.8, "pole_re": -0.3, "pole_im": 11.0,
        "damping": 0.027, "order": 4, "window_s": 6.0}
    assert list(RlsDetect(time_s=0.0).to_dict()) == ["time_s", "kind", "identified_frequency_hz", "pole_re",
                                                       "pole_im", "damping", "order", "window_s"]
    assert list(ModelDetect(time_s=1.0, identified_frequency_hz=2.2, probability=0.9).to_dict().items()) == [
        ("time_s", 1.0), ("kind", "detect"), ("identified_frequency_hz", 2.2), ("probability", 0.9)]
    assert list(ModelSwap(time_s=1.0, identified_frequency_hz=2.2, grid_frequency_hz=2.2,
                          controller="bank 2.2 Hz", probability=0.9).to_dict().items()) == [
        ("time_s", 1.0), ("kind", "swap"), ("identified_frequency_hz", 2.2), ("grid_frequency_hz", 2.2),
        ("controller", "bank 2.2 Hz"), ("probability", 0.9)]
    assert list(ModelRevert(time_s=3.0, probability=0.7).to_dict().items()) == [
        ("time_s", 3.0), ("kind", "revert"), ("controller", "nominal"), ("probability", 0.7)]
    assert isinstance(ModelSwap(time_s=0.0), Swap)


def test_events_are_records_not_mappings():
    for cls in (Disturbance, Detect, Swap, Revert, Fallback, RlsDetect, ModelDetect, ModelSwap, ModelRevert):
        ev = cls(time_s=1.25)
        assert isinstance(ev, ControllerEvent) and not isinstance(ev, Mapping)
        d = ev.to_dict()
        assert d["time_s"] == 1.25 and d["kind"] == cls.kind == ev.kind
        with pytest.raises(TypeError):
            ev["kind"]  # read by attribute
    # tuples become lists in the dict (JSON arrays), and the record stays frozen
    ev = Detect(time_s=1.0, confirming_fit_times_s=(0.5, 1.0))
    assert ev.to_dict()["confirming_fit_times_s"] == [0.5, 1.0]
    with pytest.raises(AttributeError):
        ev.time_s = 2.0


def test_the_engine_reads_typed_events_and_dicts_and_refuses_the_rest():
    ev = Swap(time_s=2.0, identified_frequency_hz=1.8, grid_frequency_hz=1.8, controller="bank 1.8 Hz")
    assert event_dict(ev) == ev.to_dict()
    assert event_dict({"kind": "swap", "identified_frequency_hz": 1.8}) == {"kind": "swap",
                                                                            "identified_frequency_hz": 1.8}
    with pytest.raises(SimulationError, match="to_dict"):
        event_dict(("swap", 1.8))
