"""Campaign files: parsing, errors that name the key, seeds, impossible trials rejected before running."""

import numpy as np
import pytest

from flexarm import sweep
from flexarm.sweep.campaign import CampaignError, parse_campaign


def base(**scenario):
    return {"campaign": {"seed": 3, "controllers": ["nominal"]},
            "scenario": [{"name": "disturbance", **scenario}]}


def test_grid_times_repeats_and_controllers():
    data = base(pendulum_hz=[1.5, 2.0], payload=["free", "locked"])
    data["campaign"].update(repeats=2, controllers=["nominal", "oracle"])
    trials = parse_campaign(data).trials()
    # 2 frequencies x 2 payloads x 2 repeats = 8 cases, x 2 controllers
    assert len(trials) == 16
    assert len({t.trial_id for t in trials}) == 16
    cases = {t.case: t.params for t in trials}
    assert sorted({(p["pendulum_hz"], p["payload"]) for p in cases.values()}) == [
        (1.5, "free"), (1.5, "locked"), (2.0, "free"), (2.0, "locked")]
    # every controller of a case sees the same parameters and the same seed
    by_case = {}
    for t in trials:
        by_case.setdefault(t.case, []).append(t)
    for group in by_case.values():
        assert len({repr(sorted(t.params.items())) for t in group}) == 1
        assert len({t.sensor_seed.spawn_key for t in group}) == 1


@pytest.mark.determinism
def test_seeds_are_spawned_and_reproducible_alone():
    data = base(second_impulse_s={"uniform": [7.0, 9.0]})
    data["campaign"]["repeats"] = 5
    c = parse_campaign(data)
    draws = [p["second_impulse_s"] for _, p in c.cases()]
    assert len(set(draws)) == 5 and all(7.0 <= d <= 9.0 for d in draws)
    assert draws == [p["second_impulse_s"] for _, p in parse_campaign(data).cases()]
    # case i's sensor seed is child i of SeedSequence(seed) (spawn key (i, 1) under it)
    t = c.trials()[3]
    child = np.random.SeedSequence(3).spawn(4)[3]
    assert t.sensor_seed.spawn_key == (*child.spawn_key, 1)
    assert t.sensor_seed.generate_state(4).tolist() == np.random.SeedSequence(3, spawn_key=(3, 1)).generate_state(
        4).tolist()
    # a different campaign seed changes the draws
    data["campaign"]["seed"] = 4
    assert draws != [p["second_impulse_s"] for _, p in parse_campaign(data).cases()]


@pytest.mark.parametrize(("data", "key"), [
    ({"campaign": {"seed": 1}, "scenario": [{"name": "disturbance", "pendulum_hz": "fast"}]}, "pendulum_hz"),
    ({"campaign": {"seed": 1}, "scenario": [{"name": "disturbance", "impulse_ns": 0.5}]}, "impulse_ns"),
    ({"campaign": {"seed": 1}, "scenario": [{"name": "drop-and-slew", "impulse_n_s": 0.5}]}, "impulse_n_s"),
    ({"campaign": {"seed": 1}, "scenario": [{"name": "disturbance", "pad_mass_error": {"uniform": [0.2, 0.1]}}]},
     "pad_mass_error"),
    ({"campaign": {"seed": 1}, "scenario": [{"name": "disturbance", "payload": ["free", "loose"]}]}, "payload"),
    ({"campaign": {"seed": 1}, "scenario": [{"name": "spin"}]}, "name"),
    ({"campaign": {"seed": -1}, "scenario": [{"name": "disturbance"}]}, "seed"),
    ({"campaign": {"seed": 1, "controllers": ["pid"]}, "scenario": [{"name": "disturbance"}]}, "controllers"),
    ({"campaign": {"seed": 1, "workers": 2}, "scenario": [{"name": "disturbance"}]}, "workers"),
    ({"campaign": {"seed": 1}}, "scenario"),
])
def test_malformed_campaign_names_the_key(data, key):
    with pytest.raises(CampaignError, match=key):
        parse_campaign(data)


def test_malformed_file_names_file_and_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[campaign]\nseed = 1\n[[scenario]]\nname = "disturbance"\nslew_rad = 0.3\n')
    with pytest.raises(CampaignError, match=r"bad\.toml.*slew_rad"):
        sweep.load_campaign(path)


def test_impossible_trial_rejected_before_running(tmp_path):
    # 5 Hz needs a pendulum shorter than the geometry allows (Apparatus.pendulum_length_for raises)
    c = parse_campaign(base(pendulum_hz=[1.8, 5.0]))
    with pytest.raises(CampaignError, match=r"impossible trial: case 1 .*pendulum_hz=5\.0.*geometry"):
        c.trials()
    with pytest.raises(CampaignError, match="impossible trial"):
        sweep.run_campaign(c, tmp_path / "out", workers=0)
    assert not (tmp_path / "out").exists()  # nothing ran, nothing was written
    # event times out of order are impossible too
    with pytest.raises(CampaignError, match="second_impulse_s"):
        parse_campaign(base(release_s=9.0)).trials()


def test_every_element_of_the_robustness_set_can_be_varied():
    from flexarm.params import GRAVITY, Apparatus
    from flexarm.sweep.cases import truth_apparatus

    r1 = Apparatus.reference()
    params = {"bob_mass_error": 0.2, "pad_mass_error": -0.1, "beam_stiffness_error": 0.15, "hub_inertia_error": -0.2,
              "hub_friction_n_m_s": 0.03, "vision_latency_frames": 2}
    truth = truth_apparatus(r1, params)
    assert truth.pendulum.bob_mass_kg == pytest.approx(r1.pendulum.bob_mass_kg * 1.2, rel=1e-15)
    assert truth.pad.mass_kg == pytest.approx(r1.pad.mass_kg * 0.9, rel=1e-15)
    assert truth.beam.youngs_modulus_pa == pytest.approx(r1.beam.youngs_modulus_pa * 1.15, rel=1e-15)
    assert truth.hub.inertia_kg_m2 == pytest.approx(r1.hub.inertia_kg_m2 * 0.8, rel=1e-15)
    assert truth.hub.friction_n_m_s == 0.03 and truth.sensors.vision_latency_frames == 2
    assert r1.hub.friction_n_m_s == 0.0 and r1.sensors.vision_latency_frames == 1  # the design is untouched
    # the floating formula L = g / w^2 (1 + m_bob / m_pad,eff): a heavier bob needs a longer pendulum for 1.8 Hz
    w2 = (2 * np.pi * 1.8) ** 2
    ratio = truth.pendulum_length_for(1.8) / r1.pendulum_length_for(1.8)
    assert ratio == pytest.approx((1 + truth.pendulum.bob_mass_kg / truth.effective_pad_mass)
                                  / (1 + r1.pendulum.bob_mass_kg / r1.effective_pad_mass), rel=1e-12)
    assert truth.pendulum_length_for(1.8) == pytest.approx(
        GRAVITY / w2 * (1 + truth.pendulum.bob_mass_kg / truth.effective_pad_mass), rel=1e-12)
    # relative friction on a design that has some
    rough = r1.replace(hub={"friction_n_m_s": 0.02})
    assert truth_apparatus(rough, {"hub_friction_factor": 1.5}).hub.friction_n_m_s == pytest.approx(0.03)


@pytest.mark.parametrize(("spec", "match"), [
    ({"bob_mass_error": 0.7}, r"bob_mass_error must be within \[-0.5, 0.5\].*0.7"),
    ({"hub_friction_n_m_s": -0.01}, r"hub_friction_n_m_s must be >= 0.*-0.01"),
    ({"vision_latency_frames": 1.5}, r"vision_latency_frames must be an integer.*1.5"),
    ({"vision_latency_frames": 11}, r"vision_latency_frames must be an integer within \[0, 10\].*11"),
    ({"vision_latency_frames": {"uniform": [1, 2]}}, "vision_latency_frames"),
    ({"hub_friction_factor": 2.0}, r"hub_friction_factor scales the design's \[hub\] friction_n_m_s, which is 0"),
    ({"hub_friction_factor": 2.0, "hub_friction_n_m_s": 0.01}, "not both"),
])
def test_new_uncertainty_keys_are_validated(spec, match):
    with pytest.raises(CampaignError, match=match):
        parse_campaign(base(**spec))


def test_new_uncertainty_keys_reach_the_truth_and_not_the_controllers(monkeypatch):
    """Short nominal-LQG trials: each element changes the simulated run; the controller is the same design."""
    from flexarm.params import Apparatus
    from flexarm.sweep import trial as trial_module

    designs = []
    real = trial_module.make_trial_controller

    def recording(kind, design, **kw):
        designs.append(design)
        return real(kind, design, **kw)

    monkeypatch.setattr(trial_module, "make_trial_controller", recording)
    short = {"first_impulse_s": 1.0, "release_s": 3.0, "second_impulse_s": 4.0, "duration_s": 6.0}
    rows = {}
    for name, extra in [("r1", {}), ("latency", {"vision_latency_frames": 2}),
                        ("friction", {"hub_friction_n_m_s": 0.05}), ("bob", {"bob_mass_error": 0.2})]:
        t = parse_campaign(base(**short, **extra)).trials()[0]
        rows[name] = sweep.run_trial(t)
        assert rows[name]["status"] == "ok", rows[name]["error"]
        for k, v in extra.items():
            assert rows[name][f"param_{k}"] == v
    for name in ("latency", "friction", "bob"):
        assert rows[name]["payload_rms_error_m"] != rows["r1"]["payload_rms_error_m"], name
    # the heavier bob: a longer pendulum for the same floating frequency on the simulated arm
    assert rows["bob"]["pendulum_length_m"] > rows["r1"]["pendulum_length_m"]
    # every controller was built for the design apparatus (R1), whatever the truth
    assert designs and all(d == Apparatus.reference() for d in designs)


def test_robust_campaign_file():
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "campaigns" / "robust.toml"
    c = sweep.load_campaign(path)
    trials = c.trials()
    header = path.read_text().splitlines()[:12]
    assert any(f"{len(trials)} trials" in line for line in header)  # the header states the trial count
    assert set(c.controllers) == set(sweep.CONTROLLERS)
    cases = c.cases()
    assert {n for n, _ in cases} == {"disturbance", "drop-and-slew"}
    assert {p["payload"] for _, p in cases} == {"free", "locked"}
    for key in ("beam_stiffness_error", "pad_mass_error", "hub_inertia_error", "bob_mass_error"):
        values = [p[key] for _, p in cases]
        assert min(values) >= -0.2 and max(values) <= 0.2 and max(values) - min(values) > 0.3, key
    friction = [p["hub_friction_n_m_s"] for _, p in cases]
    assert min(friction) >= 0 and max(friction) <= 0.06
    assert {p["vision_latency_frames"] for _, p in cases} == {1, 2}
    impulses = [p["impulse_n_s"] for n, p in cases if n == "disturbance"]
    assert min(impulses) >= 0.4 and max(impulses) <= 1.5 and max(impulses) - min(impulses) > 0.8


def test_binary_campaign_or_config_file_is_one_line(tmp_path, capsys):
    from flexarm.cli import main

    path = tmp_path / "bin.toml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00binary")
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bin.toml" in err[0] and "not a UTF-8 text file" in err[0] and "0x89" in err[0]
    (tmp_path / "arm.toml").write_bytes(b"\xff\xfe\x00binary")
    (tmp_path / "c.toml").write_text('[campaign]\nseed = 1\nconfig = "arm.toml"\n[[scenario]]\nname = "disturbance"\n')
    with pytest.raises(CampaignError, match=r"campaign\.config: .*arm\.toml.* is not a UTF-8 text file .*0xff"):
        sweep.load_campaign(tmp_path / "c.toml")


@pytest.mark.parametrize("duration", [4000.0, [20.0, 4000.0], {"uniform": [20.0, 5000.0]}, {"choice": [20.0, 3601.0]}])
def test_a_duration_over_the_limit_of_one_run_is_refused_at_load(duration):
    """flexarm.sim.run refuses a run over MAX_DURATION_S (one hour): the campaign file is refused when read, naming
    the key, instead of every trial failing."""
    from flexarm.sim.scenarios import MAX_DURATION_S

    assert MAX_DURATION_S == 3600.0
    with pytest.raises(CampaignError, match=r"scenario\[0\]\.duration_s must be within \(0, 3600\]"):
        parse_campaign(base(duration_s=duration))
    assert parse_campaign(base(duration_s=3600.0)).cases()[0][1]["duration_s"] == 3600.0


def test_a_duration_over_the_limit_is_one_line_and_exit_2(tmp_path, capsys):
    from flexarm.cli import main

    path = tmp_path / "long.toml"
    path.write_text('[campaign]\nseed = 1\ncontrollers = ["nominal"]\n[[scenario]]\nname = "disturbance"\n'
                    'duration_s = {uniform = [20.0, 7200.0]}\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "long.toml" in err[0] and "duration_s" in err[0] and "7200" in err[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("key", "normal", "drawn"), [
    # the cases: negative impulses (down to -5.4 N·s), a stiffness error of -0.88
    ("impulse_n_s", [0.8, 1.5], "-5.2"),
    ("beam_stiffness_error", [0.0, 0.3], "-1.2"),
    ("impulse_n_s", [0.5, 0.2], "-0.3"),  # 2.5 sd from the bound: 0.6 % of the draws would be negative
    ("vision_latency_frames", [1.0, 0.5], "-1"),
])
def test_a_normal_that_can_leave_the_range_is_refused_at_load(key, normal, drawn):
    with pytest.raises(CampaignError, match=rf"scenario\[0\]\.{key}\.normal .* can draw {drawn}\b.* {key} must be"):
        parse_campaign(base(**{key: {"normal": normal}}))


def test_normal_draws_stay_in_range_and_are_the_truncated_normal(monkeypatch):
    """Accepted normals: every draw within mean ± 4 sd, hence in the key's range; and the draws are the truncated
    normal, shown with the truncation at ±1 sd, where it matters: the sample standard deviation against the
    truncated normal's, sd·sqrt(1 - 2·φ(1)/(2·Φ(1) - 1)) = 0.5396·sd (scipy.stats.truncnorm)."""
    from scipy import stats

    from flexarm.sweep import campaign as campaign_module

    c = parse_campaign({"campaign": {"seed": 5, "repeats": 400, "controllers": ["nominal"]},
                        "scenario": [{"name": "disturbance", "impulse_n_s": {"normal": [1.0, 0.2]},
                                      "beam_stiffness_error": {"normal": [0.0, 0.1]}}]})
    cases = [p for _, p in c.cases()]
    assert all(0.2 <= p["impulse_n_s"] <= 1.8 and abs(p["beam_stiffness_error"]) <= 0.4 for p in cases)
    c.trials()  # every case possible

    monkeypatch.setattr(campaign_module, "NORMAL_TRUNCATION_SD", 1.0)
    n, sd = 3000, 10.0
    wide = parse_campaign({"campaign": {"seed": 9, "repeats": n, "controllers": ["nominal"]},
                           "scenario": [{"name": "drop-and-slew", "hold_angle_deg": {"normal": [0.0, sd]}}]})
    draws = np.array([p["hold_angle_deg"] for _, p in wide.cases()])
    assert np.abs(draws).max() <= sd
    want = stats.truncnorm(-1, 1, scale=sd).std()
    assert want == pytest.approx(0.5396 * sd, rel=1e-3)
    # the standard error of a sample sd is about sd / sqrt(2 n) (0.07 here, a little less for the truncated
    # normal); 5 of them: the untruncated normal (sd 10) is 60 standard errors away
    assert abs(draws.std(ddof=1) - want) < 5 * want / np.sqrt(2 * n)
