"""Parameters: R1's derived numbers, TOML round trip, and clear errors on bad input."""

import math

import pytest

import flexarm as fa
from flexarm.errors import ConfigError, ParameterError


def test_r1_derived_numbers():
    # physics.md §1.2 and §10 item 14: EI = E b h³/12 = 375.10 N·m², rho A = 1.9237 kg/m.
    arm = fa.Apparatus.reference()
    assert arm.beam.flexural_rigidity == pytest.approx(375.10, abs=0.01)
    assert arm.beam.mass_per_length == pytest.approx(1.9237, abs=1e-4)
    assert arm.timing.dt == pytest.approx(1 / 60)


@pytest.mark.parametrize(("f_hz", "length_cm"), [(2.5, 4.37), (1.2, 18.98)])
def test_pendulum_length_from_floating_frequency(f_hz, length_cm):
    # l = (g / omega²)(1 + m / M_eff), physics.md §1.2: 4.37 cm at 2.5 Hz, 18.98 cm at 1.2 Hz.
    arm = fa.Apparatus.reference()
    length = fa.Payload.pendulum(f_hz).length(arm)
    assert length * 100 == pytest.approx(length_cm, abs=0.005)
    assert arm.floating_frequency_for(length) == pytest.approx(f_hz, rel=1e-12)


def test_recoil_uses_pivot_offset_moment_arm():
    # 1/M_eff = 1/M_p + d²/I_p: an offset pivot lowers the effective pad mass and raises the recoil.
    arm = fa.Apparatus.reference().replace(pad={"pivot_offset_m": 0.05})
    m_eff = 1.0 / (1.0 / 2.0 + 0.05**2 / 0.015)
    assert arm.effective_pad_mass == pytest.approx(m_eff)


def test_toml_round_trip(tmp_path):
    arm = fa.Apparatus.reference().replace(beam={"length_m": 1.2}, sensors={"vision_latency_frames": 2})
    path = tmp_path / "arm.toml"
    arm.to_toml(path)
    assert fa.Apparatus.from_toml(path) == arm


def test_partial_toml_defaults_to_r1(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text("[pad]\nmass_kg = 3.0\n")
    arm = fa.Apparatus.from_toml(path)
    assert arm.pad.mass_kg == 3.0
    assert arm.beam == fa.Apparatus.reference().beam


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[beam]\nlenght_m = 1.0\n", r"unknown key beam\.lenght_m"),
        ("[motor]\ntorque = 1.0\n", r"unknown table \[motor\]"),
        ("[pad]\nmass_kg = -2.0\n", r"pad\.mass_kg must be > 0, got -2\.0"),
        ("[beam]\nlength_m = 0\n", r"beam\.length_m must be > 0, got 0"),
        ('[hub]\ninertia_kg_m2 = "heavy"\n', r"hub\.inertia_kg_m2 must be a number, got 'heavy'"),
        ("[sensors]\nvision_latency_frames = 1.5\n", r"sensors\.vision_latency_frames must be an integer"),
        ("[timing]\ncontrol_rate_hz = true\n", r"timing\.control_rate_hz must be a number, got True"),
        ("[beam\nlength_m = 1\n", r"malformed TOML"),
        ("beam = 3\n", r"\[beam\] must be a table"),
    ],
)
def test_bad_config_is_rejected_naming_the_key(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        fa.Apparatus.from_toml(path)


def test_missing_config_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read configuration file"):
        fa.Apparatus.from_toml(tmp_path / "nope.toml")


def test_frequency_outside_geometry():
    arm = fa.Apparatus.reference()
    # 0.5 Hz needs l = 1.09 m, longer than the 0.25 m mast.
    with pytest.raises(ParameterError, match=r"floating_frequency_hz=0\.5 needs a pendulum length of 1\.09"):
        fa.Payload.pendulum(0.5).length(arm)
    with pytest.raises(ParameterError, match=r"outside what the geometry allows"):
        fa.Payload.pendulum(10.0).length(arm)
    with pytest.raises(ParameterError, match=r"floating_frequency_hz must be > 0"):
        fa.Payload.pendulum(-1.0)
    with pytest.raises(ParameterError, match=r"floating_frequency_hz must be finite"):
        fa.Payload.pendulum(math.nan)


def test_payload_constructors_and_errors():
    pend = fa.Payload.pendulum(1.8)
    assert pend.is_dynamic
    locked = pend.locked(math.pi / 4)
    assert not locked.is_dynamic and locked.lock_angle_rad == pytest.approx(math.pi / 4)
    assert locked.released() == pend
    assert not fa.Payload.rigid().is_dynamic
    with pytest.raises(ParameterError, match="exactly one of"):
        fa.Payload(kind="pendulum")
    with pytest.raises(ParameterError, match="lock_angle_rad must be within"):
        pend.locked(2.0)
    with pytest.raises(ParameterError, match="cannot be released"):
        fa.Payload.rigid().released()
    with pytest.raises(ParameterError, match="kind must be"):
        fa.Payload(kind="fluid")


def test_replace_rejects_unknown_section_and_key():
    arm = fa.Apparatus.reference()
    with pytest.raises(ParameterError, match="no section 'motor'"):
        arm.replace(motor={"x": 1})
    with pytest.raises(ParameterError, match=r"unknown key\(s\) \['mass'\]"):
        arm.replace(pad={"mass": 1})
    with pytest.raises(ParameterError, match=r"pad\.mass_kg must be > 0"):
        arm.replace(pad={"mass_kg": 0.0})
