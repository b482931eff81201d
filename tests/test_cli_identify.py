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
