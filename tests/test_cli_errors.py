"""Bad input on the command line: one line on stderr naming the argument, key or file, exit status 2, no traceback
(issue 14 item 4)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import flexarm
from flexarm.cli import main

CAMPAIGN = Path(__file__).resolve().parents[1] / "campaigns" / "default.toml"
BINARY = b"\x89PNG\r\n\x1a\n\xff\xfe\x00 not text"


@pytest.fixture
def files(tmp_path):
    """A binary file, a plain file where a directory is expected, and configurations a user might write."""
    made = {"binary": tmp_path / "binary.toml", "afile": tmp_path / "afile"}
    made["binary"].write_bytes(BINARY)
    made["afile"].write_text("not a directory\n")
    for name, text in {"geometry": "[pendulum]\nmin_length_m = 0.5\npivot_height_m = 0.3\n",
                       "mast": "[pendulum]\npivot_height_m = 0.1\n",
                       "rate": "[timing]\ncontrol_rate_hz = 10\n",
                       "torque": "[hub]\ntorque_limit_n_m = 0.01\n"}.items():
        made[name] = tmp_path / f"{name}.toml"
        made[name].write_text(text)
    return made


RUN = ["run", "disturbance", "--controller", "nominal", "--no-progress"]
CASES = {
    # name: (arguments, with {file} placeholders; fragments the message must contain)
    "binary config": ([*RUN, "--config", "{binary}"], ["configuration file", "binary.toml", "not a UTF-8 text file"]),
    "binary campaign": (["sweep", "{binary}", "--out", "{tmp}/sweep"], ["campaign file", "binary.toml",
                                                                         "not a UTF-8 text file"]),
    "run --out a file": ([*RUN, "--out", "{afile}"], ["--out", "afile", "is an existing file, not a directory"]),
    "locus --out a file": (["locus", "--out", "{afile}"], ["--out", "afile", "existing file"]),
    "figures --out a file": (["figures", "--only", "2", "--out", "{afile}"], ["--out", "afile", "existing file"]),
    "sweep --out a file": (["sweep", str(CAMPAIGN), "--out", "{afile}"], ["--out", "afile", "existing file"]),
    "duration before the excitation": ([*RUN, "--duration", "3", "--out", "{tmp}/o"],
                                       ["duration_s = 3 s ends before", "impulse", "(the excitation) at 8 s"]),
    "absurd duration": ([*RUN, "--duration", "1e6", "--out", "{tmp}/o"], ["MAX_DURATION_S = 3600 s"]),
    "seed 1e20": ([*RUN, "--seed", "1e20"], ["argument --seed", "non-negative integer", "'1e20'"]),
    "negative seed": ([*RUN, "--seed", "-3"], ["argument --seed", "'-3'"]),
    "non-integer seed": ([*RUN, "--seed", "1.5"], ["argument --seed", "'1.5'"]),
    "negative limit": (["sweep", str(CAMPAIGN), "--out", "{tmp}/s", "--limit", "-3"], ["argument --limit", "'-3'"]),
    "negative workers": (["sweep", str(CAMPAIGN), "--out", "{tmp}/s", "--workers", "-1"], ["argument --workers"]),
    "min length above the mast": ([*RUN, "--config", "{geometry}"],
                                  ["geometry.toml", "pendulum.min_length_m = 0.5", "pendulum.pivot_height_m = 0.3"]),
    "mast too short for 1.2 Hz": ([*RUN, "--config", "{mast}"],
                                  ["mast.toml", "pendulum.pivot_height_m = 0.1", "1.2–1.65 Hz cannot be set"]),
    "control rate too low": ([*RUN, "--config", "{rate}"],
                             ["rate.toml", "timing.control_rate_hz = 10 Hz", "does not stabilise"]),
    "torque limit too small": ([*RUN, "--config", "{torque}"],
                               ["torque.toml", "hub.torque_limit_n_m = 0.01", "feedforward peak", "0.746 N·m",
                                "tip impulse"]),
    "unknown option": ([*RUN, "--bogus"], ["unrecognized arguments: --bogus"]),
    "identify --dt not a number": (["identify", "{afile}", "--dt", "fast"], ["argument --dt", "'fast'"]),
    "identify --block-rows not an integer": (["identify", "{afile}", "--dt", "0.1", "--block-rows", "2.5"],
                                             ["argument --block-rows", "'2.5'"]),
}


def _expand(args, files, tmp_path):
    names = {k: str(v) for k, v in files.items()} | {"tmp": str(tmp_path)}
    return [a.format(**names) for a in args]


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_one_line_naming_it(case, files, tmp_path, capsys):
    args, fragments = CASES[case]
    rc = main(_expand(args, files, tmp_path))
    err = capsys.readouterr().err
    assert rc == 2
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith("flexarm"), err
    for fragment in fragments:
        assert fragment in err
    assert not (tmp_path / "o").exists() and not (tmp_path / "s").exists()  # refused before any work


def test_no_traceback_from_a_real_process(files, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(Path(flexarm.__file__).parents[1]))
    for args in (["run", "disturbance", "--config", str(files["binary"])],
                 ["run", "disturbance", "--controller", "nominal", "--out", str(files["afile"])],
                 ["run", "disturbance", "--seed", "1e20"]):
        proc = subprocess.run([sys.executable, "-m", "flexarm.cli", *args], env=env, capture_output=True, text=True,
                              timeout=120, check=False)
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr
        assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("flexarm run: error: "), proc.stderr


def test_help_and_version_return_zero(capsys):
    assert main(["run", "--help"]) == 0
    assert "--duration" in capsys.readouterr().out
    assert main(["--version"]) == 0


def test_a_warning_is_one_line_naming_the_command(monkeypatch, capsys):
    # e.g. UnverifiedDesignWarning for an arm without a design file: one line, not Python's file:line + source
    import warnings

    import flexarm.cli.locus as locus

    def warns(args):
        warnings.warn("no synthesised designs for this apparatus", UserWarning, stacklevel=2)
        return 0

    monkeypatch.setattr(locus, "_cmd_locus", warns)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert main(["locus", "--out", "unused"]) == 0
    assert capsys.readouterr().err == "flexarm locus: warning: no synthesised designs for this apparatus\n"
