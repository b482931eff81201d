"""Parameters: R1's derived numbers, TOML round trip, and clear errors on bad input."""

import math

import pytest

import flexarm as fa
from flexarm.errors import ConfigError, ParameterError
from flexarm.feasibility import check_usable, load_apparatus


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


# -- issue 14 item 4: files and tables that cannot work, refused at load naming the keys -------------------------
def test_binary_file_is_refused_naming_it(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\xff")
    with pytest.raises(ConfigError, match=r"configuration file '.*arm\.toml' is not a UTF-8 text file"):
        fa.Apparatus.from_toml(path)


def test_min_length_above_the_mast_names_both_keys(tmp_path):
    with pytest.raises(ParameterError, match=r"pendulum\.min_length_m = 0\.5 must be below pendulum\.pivot_height_m "
                                             r"= 0\.3"):
        fa.Pendulum(min_length_m=0.5, pivot_height_m=0.3)
    path = tmp_path / "geo.toml"
    path.write_text("[pendulum]\nmin_length_m = 0.5\npivot_height_m = 0.3\n")
    with pytest.raises(ConfigError, match=r"geo\.toml: pendulum\.min_length_m = 0\.5 must be below"):
        fa.Apparatus.from_toml(path)


def test_pendulum_range_must_reach_the_papers_frequencies():
    arm = fa.Apparatus.reference()
    check_usable(arm)
    # l(f) = g (1 + m/M) / (2 pi f)²: a 0.10 m mast floats at 1.653 Hz at the longest, a 0.06 m shortest length
    # at 2.134 Hz at the highest; both bounds are the recoil formula, each way.
    with pytest.raises(ParameterError, match=r"allow floating frequencies of 1\.653–3\.697 Hz only .* payloads at "
                                             r"1\.2–1\.65 Hz cannot be set"):
        arm.replace(pendulum={"pivot_height_m": 0.10}).check_pendulum_range()
    with pytest.raises(ParameterError, match=r"0\.955–2\.134 Hz only .* payloads at 2\.13–2\.5 Hz cannot be set"):
        arm.replace(pendulum={"min_length_m": 0.06}).check_pendulum_range()
    # the experiments' check begins with the range
    with pytest.raises(ParameterError, match=r"payloads at 2\.13–2\.5 Hz cannot be set"):
        check_usable(arm.replace(pendulum={"min_length_m": 0.06}))
    assert arm.floating_frequency_for(0.10) == pytest.approx(1.6533, abs=1e-4)


def test_torque_limit_below_the_slews_feedforward_peak():
    # Rigid-body inertia about the hub: J = J_hub + rho A L³/3 + (M_p + m) L² + I_p = 2.9062 kg·m²; the minimum-
    # jerk slew of 0.4 rad in 3 s peaks at 5.7735 · 0.4 / 9 rad/s², so its feedforward at J times that.
    arm = fa.Apparatus.reference()
    j = 0.05 + arm.beam.mass_per_length / 3 + 2.2 + 0.015
    peak = j * 10 / math.sqrt(3) * 0.4 / 9
    assert peak == pytest.approx(0.7457, abs=1e-4)
    check_usable(arm.replace(hub={"torque_limit_n_m": peak * 1.01}))
    with pytest.raises(ParameterError, match=r"hub\.torque_limit_n_m = 0\.74 N·m is too small .* feedforward peak "
                                             r"\(0\.4 rad in 3 s with J = 2\.91 kg·m²\): 0\.746 N·m$"):
        check_usable(arm.replace(hub={"torque_limit_n_m": 0.74}))
    # 0.5 N·s at 1 m stopped within 1/1.2 s needs 0.6 N·m: below that both reasons are given
    with pytest.raises(ParameterError, match=r"0\.746 N·m and the torque that stops .* 0\.5 N·s tip impulse within "
                                             r"one period of a 1\.2 Hz pendulum: 0\.6 N·m"):
        check_usable(arm.replace(hub={"torque_limit_n_m": 0.01}))


@pytest.mark.parametrize(("rate", "ok"), [(10.0, False), (14.0, False), (15.0, True), (100.0, True)])
def test_control_rate_the_nominal_design_cannot_stabilise(rate, ok, tmp_path):
    path = tmp_path / "rate.toml"
    path.write_text(f"[timing]\ncontrol_rate_hz = {rate}\n")
    # reading the file designs nothing: it loads whatever the rate (e.g. to study that loop)
    assert fa.Apparatus.from_toml(path).timing.control_rate_hz == rate
    if ok:
        assert load_apparatus(path).timing.control_rate_hz == rate
        return
    with pytest.raises(ConfigError, match=rf"rate\.toml: timing\.control_rate_hz = {rate:g} Hz: the nominal LQG "
                                          r"designed at that rate does not stabilise the loop"):
        load_apparatus(path)


def test_reading_a_file_designs_nothing(tmp_path, monkeypatch):
    # from_toml checks parameters only; the experiments' check (an LQG design, closed loops) is
    # flexarm.feasibility's. A design called while reading fails the test.
    import flexarm.control.analysis as analysis
    import flexarm.control.design as design

    def refuse(*args, **kwargs):
        raise AssertionError("from_toml designed or analysed a loop")

    monkeypatch.setattr(design, "nominal_design", refuse)
    monkeypatch.setattr(analysis, "closed_loop", refuse)
    path = tmp_path / "arm.toml"
    fa.Apparatus.reference().replace(hub={"torque_limit_n_m": 0.5}).to_toml(path)
    arm = fa.Apparatus.from_toml(path)  # a torque limit the experiments cannot use: read all the same
    assert arm.hub.torque_limit_n_m == 0.5
    monkeypatch.undo()
    with pytest.raises(ConfigError, match=r"arm\.toml: hub\.torque_limit_n_m = 0\.5 N·m is too small"):
        load_apparatus(path)
