"""`flexarm identify`: the DaISy robot arm end to end, CSV/NPZ/MAT, JSON and PNG outputs, errors."""

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from flexarm.cli import main

DAISY = Path(__file__).resolve().parent / "data" / "daisy"


def _free_decay(n=600, dt=0.01, seed=0):
    """Two outputs of two modes, 2.0 Hz / 1 % and 5.0 Hz / 2 %, plus 0.1 % white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    modes = []
    for f, zeta, phase in [(2.0, 0.01, 0.3), (5.0, 0.02, 1.1)]:
        w = 2 * np.pi * f
        modes.append(np.exp(-zeta * w * t) * np.cos(w * np.sqrt(1 - zeta**2) * t + phase))
    y = np.column_stack([modes[0] + 0.5 * modes[1], 0.7 * modes[0] - modes[1]])
    return y + 1e-3 * rng.standard_normal(y.shape)


def test_robot_arm_table_json_and_plot(tmp_path, capsys):
    path = DAISY / "robot_arm.dat"
    out_json, out_png = tmp_path / "fit.json", tmp_path / "fit.png"
    code = main(["identify", str(path), "--dt", "1", "--inputs", "1", "--outputs", "2", "--block-rows", "20",
                 "--json", str(out_json), "--plot", str(out_png)])
    assert code == 0
    text = capsys.readouterr().out
    assert "order 4 (automatic" in text
    rows = [line.split() for line in text.splitlines() if line.strip()[:1].isdigit() and "yes" in line]
    assert [float(r[2]) for r in rows] == pytest.approx([0.05824, 0.12672], abs=2e-5)   # the f/fs column
    report = json.loads(out_json.read_text())
    assert report["order"] == 4
    assert report["inputs"] == ["col1"]
    assert [m["frequency_hz"] for m in report["modes"]] == pytest.approx([0.05824, 0.12672], rel=1e-3)
    assert all(m["confident"] for m in report["modes"])
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("fmt", ["csv", "npz", "mat"])
def test_the_three_formats_give_the_same_modes(tmp_path, capsys, fmt):
    y = _free_decay()
    path = tmp_path / f"decay.{fmt}"
    if fmt == "csv":
        np.savetxt(path, y, delimiter=",", header="a,b", comments="", fmt="%.17g")
    elif fmt == "npz":
        np.savez(path, y=y)
    else:
        scipy.io.savemat(path, {"y": y})
    out = tmp_path / "fit.json"
    assert main(["identify", str(path), "--dt", "0.01", "--block-rows", "15", "--json", str(out)]) == 0
    capsys.readouterr()
    modes = [m for m in json.loads(out.read_text())["modes"] if m["confident"]]
    assert [m["frequency_hz"] for m in modes] == pytest.approx([2.0, 5.0], rel=1e-3)
    assert [m["damping"] for m in modes] == pytest.approx([0.01, 0.02], abs=2e-3)


def test_forced_order_and_ls_solver(tmp_path, capsys):
    path = tmp_path / "decay.npz"
    np.savez(path, y=_free_decay())
    assert main(["identify", str(path), "--dt", "0.01", "--order", "6", "--solver", "ls"]) == 0
    text = capsys.readouterr().out
    assert "order 6 (forced" in text
    assert "LS" in text


def test_white_noise_reports_no_mode(tmp_path, capsys):
    path = tmp_path / "noise.csv"
    np.savetxt(path, np.random.default_rng(1).standard_normal((500, 2)), delimiter=",")
    assert main(["identify", str(path), "--dt", "0.01"]) == 0
    assert "no mode rises above the noise" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "message"), [
    (["--dt", "0.01", "--block-rows", "400"], "at least"),
    (["--dt", "0.01", "--order", "99"], "order"),
    (["--dt", "-1"], "dt"),
    (["--dt", "0.01", "--inputs", "7"], "inputs"),
])
def test_errors_exit_with_code_2_and_a_message(tmp_path, capsys, argv, message):
    path = tmp_path / "decay.csv"
    np.savetxt(path, _free_decay(), delimiter=",")
    assert main(["identify", str(path), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexarm identify: error:")
    assert message in err


def test_missing_file_is_an_error(tmp_path, capsys):
    assert main(["identify", str(tmp_path / "none.csv"), "--dt", "1"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_stabilisation_diagram_plot_and_json_mode_shapes_and_mac(tmp_path, capsys):
    y = _free_decay()
    path = tmp_path / "decay.npz"
    np.savez(path, y=y)
    out_json, out_png = tmp_path / "fit.json", tmp_path / "stab.png"
    assert main(["identify", str(path), "--dt", "0.01", "--block-rows", "15", "--json", str(out_json),
                 "--plot", f"stabilisation={out_png}"]) == 0
    text = capsys.readouterr().out
    assert "noise floor" in text and "SNR" in text
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = json.loads(out_json.read_text())
    diagram = report["stabilisation"]
    assert diagram["chosen_order"] == report["order"] == 4
    assert [row["order"] for row in diagram["orders"]] == list(range(1, len(diagram["orders"]) + 1))
    for mode in report["modes"]:
        assert len(mode["mode_shape"]) == 2                       # two outputs, [re, im] each
        assert mode["mac_next_order"] == pytest.approx(1.0, abs=1e-6)   # the same shape at order 6
        assert mode["stable_shape"]
    chosen = diagram["orders"][3]["poles"]
    assert [p["stable"] for p in chosen] == [True, True]


def test_time_column_gives_dt_and_is_not_a_signal(tmp_path, capsys):
    # Issue 14: a time column read as a signal gave two poles at +-100 % damping marked confident.
    y = _free_decay()
    t = 0.01 * np.arange(y.shape[0])
    path = tmp_path / "decay.csv"
    np.savetxt(path, np.column_stack([t, y]), delimiter=",", header="time,a,b", comments="", fmt="%.10g")
    out = tmp_path / "fit.json"
    assert main(["identify", str(path), "--block-rows", "15", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "dt = 0.01 s (from the time column 'time')" in text
    report = json.loads(out.read_text())
    assert report["outputs"] == ["a", "b"] and report["time_column"] == "time"
    assert [m["frequency_hz"] for m in report["modes"]] == pytest.approx([2.0, 5.0], rel=1e-3)
    assert main(["identify", str(path), "--dt", "0.01"]) == 0
    capsys.readouterr()
    assert main(["identify", str(path), "--dt", "0.02"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "--dt 0.02 s disagrees with the time column 'time'" in err and "0.01 s" in err


def test_no_dt_and_no_time_column_is_an_error(tmp_path, capsys):
    path = tmp_path / "decay.csv"
    np.savetxt(path, _free_decay(), delimiter=",")
    assert main(["identify", str(path)]) == 2
    assert "--dt: decay.csv has no time column" in capsys.readouterr().err


def test_mat_variables_are_named_and_a_wrong_one_lists_the_others(tmp_path, capsys):
    path = tmp_path / "run.mat"
    scipy.io.savemat(path, {"decay": _free_decay(), "gain": np.array([[2.0, 3.0]])})
    assert main(["identify", str(path), "--dt", "0.01", "--outputs", "decay", "--block-rows", "15"]) == 0
    assert "from variable(s) decay" in capsys.readouterr().out
    assert main(["identify", str(path), "--dt", "0.01", "--outputs", "y"]) == 2
    err = capsys.readouterr().err
    assert "no variable or column named 'y' (variables: decay (600 x 2), gain (2 x 1))" in err
    assert main(["identify", str(path), "--dt", "0.01", "--outputs", "gain"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexarm identify: error: run.mat, outputs [gain] of variable(s) gain (2 samples):")
    assert err.count("\n") == 1


@pytest.mark.parametrize("seed", range(4))
def test_the_table_warns_when_the_order_sits_at_the_noise_floor(tmp_path, capsys, seed):
    # A 7 Hz decay at the noise level: the order is 2, its singular values within 1.1x of the floor (measured
    # beforehand with esprit: 1.05-1.11); a clear mode (the free decay) gets no warning.
    rng = np.random.default_rng(seed)
    t = 0.01 * np.arange(400)
    y = (0.08 * np.exp(-0.3 * t) * np.cos(2 * np.pi * 7.0 * t))[:, None] + 0.05 * rng.standard_normal((400, 1))
    weak, clear = tmp_path / "weak.npz", tmp_path / "clear.npz"
    np.savez(weak, y=y)
    np.savez(clear, y=_free_decay())
    assert main(["identify", str(weak), "--dt", "0.01", "--block-rows", "10"]) == 0
    text = capsys.readouterr().out
    assert "order 2 (automatic" in text
    assert "warning: the order sits at the noise floor" in text
    assert main(["identify", str(clear), "--dt", "0.01", "--block-rows", "15"]) == 0
    assert "warning" not in capsys.readouterr().out


def test_bad_plot_kind_is_an_error(tmp_path, capsys):
    path = tmp_path / "decay.npz"
    np.savez(path, y=_free_decay())
    assert main(["identify", str(path), "--dt", "0.01", "--plot", "bode"]) == 2
    assert "--plot: expected 'poles', 'stabilisation'" in capsys.readouterr().err


def test_forced_order_is_the_diagram_row_and_max_order_is_checked(tmp_path, capsys):
    path = tmp_path / "decay.npz"
    np.savez(path, y=_free_decay())
    out = tmp_path / "fit.json"
    assert main(["identify", str(path), "--dt", "0.01", "--order", "6", "--max-order", "12", "--json", str(out)]) == 0
    capsys.readouterr()
    report = json.loads(out.read_text())
    assert report["order"] == report["stabilisation"]["chosen_order"] == 6
    assert len(report["stabilisation"]["orders"]) == 12
    assert main(["identify", str(path), "--dt", "0.01", "--max-order", "99", "--json", str(out)]) == 2
    assert "max_order: expected an integer from 1 to" in capsys.readouterr().err


def _with_a_text_column(tmp_path, label=lambda k: "nominal" if k < 300 else "bank 2.00 Hz"):
    y = _free_decay()
    path = tmp_path / "timeseries.csv"
    lines = ["time_s,y1,active_controller,y2"] + [f"{k * 0.01:.2f},{a:.6f},{label(k)},{b:.6f}"
                                                  for k, (a, b) in enumerate(y)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_column_of_text_is_left_out_with_a_note(tmp_path, capsys):
    # flexarm run's timeseries.csv ends in the text column active_controller: not a signal, and named.
    path = _with_a_text_column(tmp_path)
    assert main(["identify", str(path)]) == 0
    out = capsys.readouterr().out
    assert "2 output(s) [y1, y2]" in out and "skipped the column(s) of text active_controller" in out
    freqs = sorted(float(line.split()[1]) for line in out.splitlines() if line.strip()[:1].isdigit()
                   and len(line.split()) > 6)
    assert freqs == pytest.approx([2.0, 5.0], rel=2e-3)
    assert main(["identify", str(path), "--outputs", "active_controller"]) == 2
    assert "'active_controller' of timeseries.csv hold text, not numbers" in capsys.readouterr().err


def test_one_text_value_in_a_column_of_numbers_names_the_column(tmp_path, capsys):
    path = _with_a_text_column(tmp_path)
    lines = path.read_text().splitlines()
    lines[11] = lines[11].replace(lines[11].split(",")[3], "n/a")  # line 12 of the file (the header is line 1)
    path.write_text("\n".join(lines) + "\n")
    assert main(["identify", str(path)]) == 2
    err = capsys.readouterr().err
    assert "'n/a' in column 'y2' (column 4) on data line 12" in err


def test_the_stabilisation_plot_needs_no_max_order(tmp_path, capsys, monkeypatch):
    # Data of numerical rank 0 (a zero signal): the default highest order is 1, not an error about None.
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "zero.csv"
    path.write_text("t,y\n" + "".join(f"{k * 0.01:.2f},0\n" for k in range(400)))
    assert main(["identify", str(path), "--plot", "stabilisation"]) == 0, capsys.readouterr().err
    assert (tmp_path / "zero_stabilisation.png").stat().st_size > 5_000
    assert "wrote zero_stabilisation.png" in capsys.readouterr().out


def test_plot_into_a_folder_writes_there_and_says_so(tmp_path, capsys):
    path = tmp_path / "decay.csv"
    np.savetxt(path, _free_decay(), delimiter=",", header="y1,y2", comments="")
    figs = tmp_path / "figs"
    assert main(["identify", str(path), "--dt", "0.01", "--plot", f"poles={figs}",
                 "--plot", f"stabilisation={tmp_path / 'diagram.svg'}"]) == 0
    out = capsys.readouterr().out
    assert (figs / "decay_poles.png").stat().st_size > 5_000 and not (tmp_path / "figs.png").exists()
    assert f"wrote {figs / 'decay_poles.png'}" in out
    assert (tmp_path / "diagram.svg").exists() and f"wrote {tmp_path / 'diagram.svg'}" in out
