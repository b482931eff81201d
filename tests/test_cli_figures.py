"""`flexarm figures` and `flexarm locus`: every figure of the paper and Figure 4's data, from the CLI."""

import json

import pytest

from flexarm.cli import main


def test_figures_writes_the_papers_figures(tmp_path, capsys):
    assert main(["figures", "--out", str(tmp_path)]) == 0
    for name in ("figure2_pendulum_open_loop", "figure4_locus", "figure5_identification", "figure6_disturbance",
                 "figure7_drop_and_slew"):
        png = tmp_path / f"{name}.png"
        assert png.stat().st_size > 20_000  # a real picture, not an empty canvas
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert capsys.readouterr().out.count("wrote") == 5


def test_figures_only_one(tmp_path):
    assert main(["figures", "--only", "2", "--out", str(tmp_path)]) == 0
    assert [p.name for p in tmp_path.iterdir()] == ["figure2_pendulum_open_loop.png"]


def test_locus_writes_json_with_the_documented_keys(tmp_path, capsys):
    assert main(["locus", "--out", str(tmp_path), "--step-hz", "0.1"]) == 0
    data = json.loads((tmp_path / "locus.json").read_text())
    assert data["frequencies_hz"][0] == pytest.approx(1.2)
    assert data["frequencies_hz"][-1] == pytest.approx(2.5)
    assert set(data["critical_region"]) >= {"f_lo_hz", "f_hi_hz", "zeta_lo", "zeta_hi"}
    assert data["region_clear"] is True
    assert (tmp_path / "figure4_locus.png").exists()
    assert "critical region" in capsys.readouterr().out


def test_locus_rejects_a_bad_step(tmp_path, capsys):
    assert main(["locus", "--out", str(tmp_path), "--step-hz", "0"]) == 2
    assert "--step-hz must be in (0, 0.65]" in capsys.readouterr().err


def test_figure5_labels_the_star_with_the_pole_it_is_drawn_at(tmp_path, monkeypatch):
    # The star sits at the detected closed-loop pole; its label gives that pole's frequency and, apart, the
    # floating frequency looked up from it. Fits before and after the swap are told apart.
    from types import SimpleNamespace

    import numpy as np

    import flexarm.figures.adaptive as adaptive
    from flexarm.sim import RunEvent

    drawn = []
    monkeypatch.setattr(adaptive, "save", lambda fig, out: drawn.append(fig) or out)
    pole = complex(-0.6, 2 * np.pi * 1.69)
    other = complex(-8.0, 2 * np.pi * 1.1)
    history = [SimpleNamespace(time_s=t, s=np.array([pole, other]), snr=np.array([9.0, 9.0]))
               for t in (8.5, 9.0, 9.5, 10.0, 10.5)]
    region = SimpleNamespace(vertices=lambda: np.array([[-3.0, 6.0], [1.0, 6.0], [0.5, 18.0], [-4.0, 18.0]]))
    events = [RunEvent.from_dict(e) for e in (
        {"kind": "detect", "time_s": 9.17, "pole_re": pole.real, "pole_im": pole.imag,
         "identified_frequency_hz": 1.806}, {"kind": "swap", "time_s": 9.2, "identified_frequency_hz": 1.806})]
    adaptive.figure5(history, region, events=events, out=tmp_path / "f5.png", snr_threshold=3.0)
    ax = drawn[0].axes[0]
    labels = [h.get_label() for h in ax.get_legend().legend_handles]
    star = next(line for line in ax.get_lines() if line.get_marker() == "*")
    assert star.get_ydata()[0] == pytest.approx(1.69)
    assert "closed-loop pole 1.69 Hz, ζ 0.056" in star.get_label()  # ζ = 0.6 / |−0.6 + 2π·1.69j| = 0.0564
    assert "floating frequency 1.806 Hz" in star.get_label()
    assert star.get_label() in labels
    before, after = (c for c in ax.collections if "SNR >= 3" in c.get_label())
    assert "before the swap" in before.get_label() and "after the swap" in after.get_label()
    assert len(before.get_offsets()) == 2 * 2 and len(after.get_offsets()) == 3 * 2


def test_margins_checks_the_designs_in_use_from_r1s_design_file(tmp_path, capsys):
    assert main(["margins", "--out", str(tmp_path), "--draws", "0", "--bank-hz", "1.8"]) == 0
    data = json.loads((tmp_path / "margins.json").read_text())
    rows = {(d["design"], d["recipe"]): d for d in data["designs"]}
    assert rows[("nominal", "synthesised")]["passed"] and rows[("bank 1.8 Hz", "synthesised")]["passed"]
    assert not rows[("bank 1.8 Hz", "rate-weighted")]["passed"]  # the check can fail
    captured = capsys.readouterr()
    assert "synthesised" in captured.out and "warning" not in captured.err


def test_margins_warns_and_fails_for_an_arm_the_robust_recipe_does_not_hold(tmp_path, capsys):
    # issue 19's 1.2 m beam with a 0.15 kg·m² hub and a 4 kg pad: no design file, and the 'robust' recipe
    # is unstable on part of its set
    arm = tmp_path / "arm.toml"
    arm.write_text("[beam]\nlength_m = 1.2\n[hub]\ninertia_kg_m2 = 0.15\n[pad]\nmass_kg = 4.0\n")
    assert main(["margins", "--config", str(arm), "--out", str(tmp_path / "m"), "--draws", "0",
                 "--bank-hz", "1.8"]) == 1
    err = capsys.readouterr().err
    assert err.count("warning: no synthesised designs") == 1
    assert "designs in use (robust) fail the uncertainty set: nominal" in err
