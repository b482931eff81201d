"""`flexarm margins`: its exit status tells whether every design holds on the uncertainty set, and stderr why not."""

import json

import numpy as np
import pytest

import flexarm as fa
from flexarm.cli import main

# Four designs (the nominal pair and one bank frequency's pair) on the set's 64 corners: a few seconds.
CHEAP = ["--draws", "0", "--bank-hz", "1.8"]


def test_an_arm_whose_designs_fail_exits_1_naming_them_and_the_worst_plant(tmp_path, capsys, monkeypatch):
    # Issue 19's second arm: a 1.2 m beam, a 0.15 kg·m² hub and a 4 kg pad. R1's design recipes leave loops of
    # its uncertainty set unstable (spectral radius above 1), so every design fails.
    arm = fa.Apparatus.reference().replace(beam={"length_m": 1.2}, hub={"inertia_kg_m2": 0.15}, pad={"mass_kg": 4.0})
    cfg = tmp_path / "long.toml"
    arm.to_toml(cfg)
    import flexarm.figures.robustness as drawing

    drawn, save = [], drawing.save
    monkeypatch.setattr(drawing, "save", lambda fig, out: drawn.append(fig) or save(fig, out))
    assert main(["margins", "--config", str(cfg), *CHEAP, "--out", str(tmp_path / "m")]) == 1
    captured = capsys.readouterr()
    report = json.loads((tmp_path / "m" / "margins.json").read_text())
    assert not any(d["passed"] for d in report["designs"])
    assert "2 of the 2 designs in use (robust) fail the uncertainty set: nominal, bank 1.8 Hz" in captured.err
    for d in report["designs"]:
        if d["recipe"] == "robust":  # the designs in use: on stderr, with the worst plant's least stable pole
            where = captured.err
            assert f"flexarm margins: {d['design']} (robust) fails: {d['failures'][0]}" in where
        else:  # the earlier recipes, for comparison: why they fail, on stdout
            where = captured.out
            assert f"{d['design']} ({d['recipe']}) fails: {d['failures'][0]}" in where
        assert f"|z| = {d['worst_spectral_radius']:.4f})" in where
    assert (captured.err + captured.out).count("its worst plant, corner ") == 4
    assert "EI +20.0 %" in captured.err or "EI -20.0 %" in captured.err
    assert "least stable pole s = +" in captured.err  # unstable: Re s > 0
    assert "not the classical gain and phase margins" in captured.out
    assert (tmp_path / "m" / "margins.png").stat().st_size > 10_000
    # margins.png clips no failing pole: every drawn pole right of σ = −1/s is inside its panel, and each failing
    # panel stars the worst plant's least stable pole.
    panels = [ax for ax in drawn[0].axes if ax.get_visible() and ax.get_title()]
    assert len(panels) == 3
    for ax in panels:
        x1, (y0, y1) = ax.get_xlim()[1], ax.get_ylim()
        for line in ax.get_lines():
            x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
            if line.get_linestyle() == "None" and x.size:
                slow = x > -1.0
                assert np.all((x[slow] <= x1) & (y[slow] <= y1) & (y[slow] >= y0)), ax.get_title()
        assert sum(line.get_marker() == "*" for line in ax.get_lines()) == 1


def test_r1_exits_0(tmp_path, capsys):
    assert main(["margins", *CHEAP, "--out", str(tmp_path / "m")]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    designs = json.loads((tmp_path / "m" / "margins.json").read_text())["designs"]
    assert [d["passed"] for d in designs if d["recipe"] == "robust"] == [True, True]
    # The earlier recipes fail R1's set too (README, Robust designs), and say why, without setting the status.
    assert [d["passed"] for d in designs if d["recipe"] in ("physics-md", "rate-weighted")] == [False, False]
    assert [d["passed"] for d in designs if d["recipe"] == "synthesised"] == [True, True]  # R1's file, in use
    assert captured.out.count("(another recipe, shown for comparison; not used by the controllers)") == 2


@pytest.mark.parametrize("option", ["--help", "--version"])
def test_help_and_version_import_no_numerical_library(option):
    # `flexarm --help` answers at once: numpy, SciPy, python-control, numba and matplotlib load with a command.
    import subprocess
    import sys

    code = (f"import sys\nfrom flexarm.cli import main\ntry:\n    main([{option!r}])\nexcept SystemExit:\n    pass\n"
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'scipy', 'control', 'numba', "
            "'matplotlib', 'threadpoolctl', 'tqdm'}))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert proc.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize("first", ["controllers", "envs", "sim", "sweep"])  # those that import the registry
def test_any_subpackage_imports_first(first):
    # The lazy names of `flexarm` load only what is asked for: a subpackage imported first (flexarm.envs imports the
    # registry, which imports flexarm.adapt through the package) must not climb back into a module under way.
    import subprocess
    import sys

    code = f"import flexarm.{first}\nimport flexarm as fa\nprint(fa.Apparatus().timing.control_rate_hz)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert float(proc.stdout.strip().splitlines()[-1]) == 60.0
