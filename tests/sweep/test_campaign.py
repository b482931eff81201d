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
