"""Every example of examples/ runs in its short mode (--quick), so that none goes stale."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _run(name: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), "--quick", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=180, check=False)
    assert proc.returncode == 0, f"{name} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return proc


def test_every_example_has_a_test():
    tested = {"figures_6_and_7.py", "identify_measured_data.py", "regulator_own_loop.py", "dask_campaign.py",
              "gym_policy.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


def test_figures_6_and_7(tmp_path):
    out = _run("figures_6_and_7.py", "--out", str(tmp_path), cwd=tmp_path).stdout
    assert out.count("swap") == 2  # both experiments adapt
    assert (tmp_path / "figure6_disturbance.png").stat().st_size > 10_000
    assert (tmp_path / "figure7_drop_and_slew.png").stat().st_size > 10_000


def test_identify_measured_data(tmp_path):
    out = _run("identify_measured_data.py", "--out", str(tmp_path), cwd=tmp_path).stdout
    assert "command line and library agree: True" in out and "<- off" not in out
    assert (tmp_path / "measured.csv").exists() and (tmp_path / "fit.json").exists()


def test_regulator_own_loop(tmp_path):
    out = _run("regulator_own_loop.py", cwd=tmp_path).stdout
    assert "181 ticks of 16.7 ms" in out  # 3 s at 60 Hz, every tick stepped
    assert re.search(r"deadline \(16\.7 ms\) (met by every step|MISSED by \d+ of 181 steps)", out)


def test_regulator_own_loop_counts_the_missed_deadlines():
    import importlib.util

    spec = importlib.util.spec_from_file_location("regulator_own_loop", EXAMPLES / "regulator_own_loop.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    assert example.deadline_line([1.0, 2.0, 3.0], 16.7) == "deadline (16.7 ms) met by every step"
    assert example.deadline_line([1.0, 40.0, 3.0, 16.7], 16.7) == "deadline (16.7 ms) MISSED by 2 of 4 steps"


def test_dask_campaign(tmp_path):
    pytest.importorskip("distributed", reason="dask[distributed] is a test dependency: pip install -e '.[test]'")
    out = _run("dask_campaign.py", "--out", str(tmp_path / "campaign"), cwd=tmp_path).stdout
    assert "LocalCluster at tcp://127.0.0.1:" in out and "4 trials run (0 already done, 0 failed)" in out
    assert (tmp_path / "campaign" / "report.html").exists()


def test_gym_policy(tmp_path):
    out = _run("gym_policy.py", cwd=tmp_path).stdout
    assert "the same torques as in the environment: True" in out
