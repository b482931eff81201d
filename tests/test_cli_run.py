"""`flexarm run`: the files it writes and what they contain."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import flexarm as fa
from flexarm.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_run_disturbance_writes_everything(tmp_path, capsys):
    out = tmp_path / "dist"
    rc = main(["run", "disturbance", "--controller", "nominal", "--duration", "9", "--seed", "2", "--out", str(out)])
    assert rc == 0
    captured = capsys.readouterr()
    assert "disturbance with the nominal controller, pendulum 1.80 Hz" in captured.out
    assert captured.err == ""  # stderr is not a terminal here: no progress bar
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"] == "disturbance" and metrics["controller"] == "nominal" and metrics["seed"] == 2
    assert metrics["duration_s"] == pytest.approx(9.0)
    assert metrics["excitation_time_s"] == 8.0 and metrics["swaps"] == []
    events = json.loads((out / "events.json").read_text())
    assert [e["kind"] for e in events] == ["impulse", "release", "impulse"]
    with (out / "timeseries.csv").open() as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert header[0] == "time_s" and header[-1] == "active_controller"
    assert "pendulum_angle_rad" in header and "torque_applied_n_m" in header and "payload_error_m" in header
    assert len(rows) == 1 + 541  # 9 s at 60 Hz, both ends included
    assert {r[-1] for r in rows[1:]} == {"nominal"}
    t = np.array([float(r[0]) for r in rows[1:]])
    np.testing.assert_allclose(np.diff(t), 1 / 60, rtol=1e-6)
    assert (out / "figure6_disturbance.png").read_bytes()[:8] == PNG_MAGIC
    # flexarm identify reads the run's own output: the text column is named and left out, the time column is dt.
    assert main(["identify", str(out / "timeseries.csv"), "--outputs", "payload_position_m,pad_yaw_rad"]) == 0
    shown = capsys.readouterr().out
    assert "skipped the column(s) of text active_controller" in shown
    assert "dt = 0.0166667 s (from the time column 'time_s')" in shown


def test_run_shows_a_progress_bar_on_a_terminal(tmp_path, on_a_terminal):
    shown = on_a_terminal(["run", "disturbance", "--controller", "nominal", "--duration", "9", "--out",
                           str(tmp_path / "out")])
    assert "simulated: 100%" in shown and "9.00/9.00 s" in shown


def test_run_drop_and_slew_locked(tmp_path, capsys):
    out = tmp_path / "slew"
    rc = main(["run", "drop-and-slew", "--controller", "nominal", "--payload", "locked", "--duration", "7",
               "--no-progress", "--out", str(out)])
    assert rc == 0
    assert capsys.readouterr().err == ""
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["payload_locked"] is True and metrics["n_swaps"] == 0
    assert abs(metrics["slew_final_error_m"]) < 0.01
    assert (out / "figure7_drop_and_slew.png").read_bytes()[:8] == PNG_MAGIC


def test_run_with_a_config_file(tmp_path):
    arm = fa.Apparatus.reference().replace(hub={"torque_limit_n_m": 2.0})
    cfg = tmp_path / "arm.toml"
    arm.to_toml(cfg)
    out = tmp_path / "cfg"
    rc = main(["run", "disturbance", "--controller", "nominal", "--config", str(cfg), "--duration", "9",
               "--no-progress", "--out", str(out)])
    assert rc == 0
    metrics = json.loads((out / "metrics.json").read_text())
    # The 0.5 N·s impulses ask for more than 2 N·m; the motor of this apparatus gives 2 N·m at most.
    assert metrics["peak_torque_n_m"] == pytest.approx(2.0)
    assert metrics["saturated_fraction"] > 0


def test_run_errors_are_reported(tmp_path, capsys):
    rc = main(["run", "disturbance", "--pendulum-hz", "9", "--controller", "nominal", "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "floating_frequency_hz" in capsys.readouterr().err


def test_run_with_a_policy(tmp_path, capsys, monkeypatch):
    import flexarm.adapt
    import flexarm.controllers

    made = []

    class Recording(flexarm.adapt.SelfTuningRegulator):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(flexarm.controllers, "SelfTuningRegulator", Recording)  # the registry builds it
    rc = main(["run", "drop-and-slew", "--policy", "reidentify", "--duration", "2.5", "--no-progress",
               "--out", str(tmp_path / "a")])
    assert rc == 0
    assert [reg.settings.supervisor.policy for reg in made] == [fa.adapt.Reidentify()]
    assert made[0].slew_duration_s == fa.sim.get_scenario("drop-and-slew").slew_duration_s
    assert json.loads((tmp_path / "a" / "metrics.json").read_text())["controller"] == "adaptive"
    capsys.readouterr()
    rc = main(["run", "disturbance", "--controller", "nominal", "--policy", "latch", "--out", str(tmp_path / "b")])
    assert rc == 2
    assert "--policy applies to --controller adaptive only" in capsys.readouterr().err


class Swapper:
    """A user controller that reports a swap half-way, to exercise the figure's event marks."""

    def __init__(self, inner):
        self.inner, self.dt, self.name = inner, inner.dt, "swapper"
        self.reset()

    def reset(self):
        self.inner.reset()
        self.k, self._pending = 0, []
        self.active_name = "nominal"

    def drain_events(self):
        out, self._pending = self._pending, []
        return out

    def step(self, y, r):
        if self.k == 180:
            self._pending.append({"kind": "swap", "identified_frequency_hz": 1.83})
            self.active_name = "bank 1.83 Hz"
        self.k += 1
        return self.inner.step(y, r)

    @property
    def reference(self):
        return self.inner.reference


def test_figure_marks_a_swap(tmp_path):
    from flexarm.controllers import make_controller
    from flexarm.figures import figure7

    arm = fa.Apparatus.reference()
    res = fa.run("drop-and-slew", apparatus=arm, controller=Swapper(make_controller("nominal", arm)),
                     duration_s=6.0, vision_dropouts=((4.0, 0.3),))
    assert res.metrics.swaps == ({"time_s": pytest.approx(3.0), "identified_frequency_hz": 1.83},)
    assert res.metrics.detection_delay_s == pytest.approx(1.0)
    assert res.metrics.frequency_error_pct == pytest.approx(100 * 0.03 / 1.8)
    path = figure7(res, out=tmp_path / "f7.png")
    assert path.read_bytes()[:8] == PNG_MAGIC


def test_every_controller_the_help_lists_runs(tmp_path, capsys):
    # The --help choices are the registry's names; each baseline runs end to end and writes its files (the RLS
    # regulator has a history and a locus, and Figure 5 is the ESPRIT regulator's only).
    from flexarm.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command").choices["run"]
    listed = next(a for a in sub._actions if a.dest == "controller").choices
    assert set(listed) == set(fa.controllers.CONTROLLERS)
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    assert f"[--controller {'|'.join(listed)}]" in readme
    for scenario, controller, duration in (("disturbance", "rls-str", "9"), ("drop-and-slew", "rls-str", "5.5"),
                                           ("disturbance", "multiple-model", "9")):
        out = tmp_path / f"{scenario}-{controller}"
        rc = main(["run", scenario, "--controller", controller, "--duration", duration, "--no-progress",
                   "--out", str(out)])
        captured = capsys.readouterr()
        assert rc == 0, captured.err
        assert json.loads((out / "metrics.json").read_text())["controller"] == controller
        assert not (out / "figure5_identification.png").exists()


def test_the_default_out_never_overwrites_an_earlier_run(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["run", "disturbance", "--controller", "nominal", "--duration", "8.5", "--no-progress"]
    assert main(argv) == 0
    assert main(argv) == 0
    first, second = tmp_path / "out" / "disturbance-nominal", tmp_path / "out" / "disturbance-nominal-2"
    assert (first / "metrics.json").exists() and (second / "metrics.json").exists()
    assert f"wrote {Path('out') / 'disturbance-nominal-2' / 'metrics.json'}" in capsys.readouterr().out
    # An explicit --out that holds a run is refused (before anything runs), unless --force.
    before = (first / "metrics.json").stat().st_mtime_ns
    assert main([*argv, "--out", str(first)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "holds an earlier run" in err and "--force" in err
    assert (first / "metrics.json").stat().st_mtime_ns == before
    assert main([*argv, "--out", str(first), "--force"]) == 0
    assert not (tmp_path / "out" / "disturbance-nominal-3").exists()
