"""The campaign store: one campaign per directory, every row checked, reports that never raise on a bad cell."""

import csv
import json
import sqlite3

import pytest

from flexarm import sweep
from flexarm.cli import main
from flexarm.sweep.campaign import parse_campaign
from flexarm.sweep.execute import read_rows
from flexarm.sweep.store import STORE_NAME, row_checksum

# 6 short disturbance cases (6 s each), one controller: 6 trials
TINY = {"campaign": {"seed": 21, "repeats": 3, "controllers": ["nominal"]},
        "scenario": [{"name": "disturbance", "pendulum_hz": [1.6, 2.2], "payload": "free", "first_impulse_s": 1.0,
                      "release_s": 3.0, "second_impulse_s": 4.0, "duration_s": 6.0,
                      "pad_mass_error": {"uniform": [-0.1, 0.1]}}]}


def other_seed(seed=22):
    data = json.loads(json.dumps(TINY))
    data["campaign"]["seed"] = seed
    return parse_campaign(data)


def strip(rows):
    drop = {"trial_wall_s", "wall_time_s", "setup_time_s", "real_time_factor"}
    return {r["trial_id"]: {k: v for k, v in r.items() if k not in drop} for r in rows}


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    return sweep.run_campaign(parse_campaign(TINY), tmp_path_factory.mktemp("whole"), workers=0)


def edit_csv(src, dst, line, column, value):
    """Copy a trials.csv with one cell replaced by hand."""
    with src.open(newline="") as fh:
        table = list(csv.reader(fh))
    table[line][table[0].index(column)] = value
    with dst.open("w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows(table)


def stored(out):
    with sqlite3.connect(out / STORE_NAME) as db:
        return {r[0]: r[1:] for r in db.execute("SELECT trial_id, fingerprint, row, checksum FROM trials")}


def test_the_schema_carries_the_fingerprint_and_each_row_its_checksum(whole):
    c = parse_campaign(TINY)
    with sqlite3.connect(whole.store_path) as db:
        (sql,), = db.execute("SELECT sql FROM sqlite_master WHERE name = 'trials'").fetchall()
        assert f"CHECK (fingerprint = '{c.fingerprint}')" in sql
        # a row of another campaign cannot even be written
        with pytest.raises(sqlite3.IntegrityError, match="CHECK"):
            db.execute("INSERT INTO trials VALUES ('c00000-nominal', ?, '{}', 'x')", (other_seed().fingerprint,))
    rows = stored(whole.store_path.parent)
    assert len(rows) == 6
    for trial_id, (fp, text, checksum) in rows.items():
        assert fp == c.fingerprint and checksum == row_checksum(fp, trial_id, text)


def test_csv_is_an_export_of_the_store(whole):
    assert strip(read_rows(whole.path)) == strip(whole.rows)


def test_another_campaign_is_refused_even_without_campaign_json(tmp_path):
    """The issue's case: campaign.json deleted, a campaign with another seed adopted the first one's rows."""
    sweep.run_campaign(parse_campaign(TINY), tmp_path, workers=0, limit=2)
    (tmp_path / "campaign.json").unlink()
    with pytest.raises(sweep.CampaignError, match="another campaign"):
        sweep.run_campaign(other_seed(), tmp_path, workers=0, limit=1)
    assert len(stored(tmp_path)) == 2


def test_an_edited_row_is_reported_and_rerun_never_adopted(tmp_path, whole):
    c = parse_campaign(TINY)
    sweep.run_campaign(c, tmp_path, workers=0, limit=3)
    rows = stored(tmp_path)
    tid = sorted(rows)[1]
    _, text, _ = rows[tid]
    edited = json.loads(text)
    edited["n_swaps"] = 7  # a hand edit, its checksum left as it was
    with sqlite3.connect(tmp_path / STORE_NAME) as db:
        db.execute("UPDATE trials SET row = ? WHERE trial_id = ?", (json.dumps(edited), tid))
    seen = []
    again = sweep.run_campaign(c, tmp_path, workers=0, progress=lambda d, n, row: seen.append(row["trial_id"]))
    assert again.n_skipped == 2 and again.n_run == 4 and tid in seen
    assert any(tid in n and "checksum" in n for n in again.notices)
    assert strip(again.rows) == strip(whole.rows)
    with sqlite3.connect(tmp_path / STORE_NAME) as db:
        assert db.execute("SELECT trial_id, reason FROM rejected").fetchall()[0][0] == tid


def test_a_forged_row_of_another_campaign_is_reported_and_rerun(tmp_path, whole):
    """A row of another campaign given this campaign's fingerprint and a correct checksum: its parameters give it
    away."""
    foreign = sweep.run_campaign(other_seed(), tmp_path / "other", workers=0, limit=1).rows[0]
    c = parse_campaign(TINY)
    out = tmp_path / "mine"
    sweep.run_campaign(c, out, workers=0, limit=1)
    text = json.dumps(foreign)
    with sqlite3.connect(out / STORE_NAME) as db:
        db.execute("DELETE FROM trials")
        db.execute("INSERT INTO trials VALUES (?, ?, ?, ?)",
                   (foreign["trial_id"], c.fingerprint, text, row_checksum(c.fingerprint, foreign["trial_id"], text)))
    again = sweep.run_campaign(c, out, workers=0)
    assert again.n_run == 6 and again.n_skipped == 0
    assert any("param_" in n or "campaign_seed" in n for n in again.notices)
    assert strip(again.rows) == strip(whole.rows)


def test_missing_or_corrupt_campaign_json_is_rebuilt_from_the_store(tmp_path):
    c = parse_campaign(TINY)
    sweep.run_campaign(c, tmp_path, workers=0, limit=1)
    for content in (b"\x00\xff\xfe binary", b'{"fingerprint": "trunc', None):
        if content is None:
            (tmp_path / "campaign.json").unlink()
        else:
            (tmp_path / "campaign.json").write_bytes(content)
        run = sweep.run_campaign(c, tmp_path, workers=0, limit=0)
        assert run.n_skipped == 1 and any("campaign.json" in n and "rewritten" in n for n in run.notices)
        assert json.loads((tmp_path / "campaign.json").read_text())["fingerprint"] == c.fingerprint


def test_a_store_that_is_not_one_is_refused(tmp_path):
    (tmp_path / STORE_NAME).write_bytes(b"not a database, just bytes" * 100)
    with pytest.raises(sweep.CampaignError, match=r"trials\.sqlite is not a flexarm campaign store"):
        sweep.run_campaign(parse_campaign(TINY), tmp_path, workers=0)


def test_an_old_csv_without_store_is_not_adopted(tmp_path, whole):
    (tmp_path / "trials.csv").write_bytes(whole.path.read_bytes())
    with pytest.raises(sweep.CampaignError, match="not adopted"):
        sweep.run_campaign(parse_campaign(TINY), tmp_path, workers=0)


def test_an_edited_csv_changes_nothing(tmp_path, whole):
    c = parse_campaign(TINY)
    sweep.run_campaign(c, tmp_path, workers=0)
    csv_path = tmp_path / "trials.csv"
    edit_csv(csv_path, csv_path, 1, "n_swaps", "3")
    assert read_rows(csv_path)[0]["n_swaps"] == 3
    again = sweep.run_campaign(c, tmp_path, workers=0)
    assert again.n_run == 0
    assert strip(read_rows(csv_path)) == strip(whole.rows)  # rewritten from the store


def test_out_that_is_a_file_is_refused(tmp_path, capsys):
    out = tmp_path / "a-file"
    out.write_text("x")
    with pytest.raises(sweep.CampaignError, match="is a file"):
        sweep.run_campaign(parse_campaign(TINY), out, workers=0)
    camp = tmp_path / "c.toml"
    camp.write_text('[campaign]\nseed = 1\ncontrollers = ["nominal"]\n[[scenario]]\nname = "disturbance"\n')
    assert main(["sweep", str(camp), "--out", str(out), "--workers", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "existing file" in err[0] and str(out) in err[0]  # refused before any work


def test_two_sweeps_cannot_write_one_directory(tmp_path):
    c = parse_campaign(TINY)
    first = sweep.CampaignStore(tmp_path, c, c.trials())
    try:
        with pytest.raises(sweep.CampaignError, match="another sweep"):
            sweep.CampaignStore(tmp_path, c, c.trials())
    finally:
        first.close()


def test_report_never_raises_on_a_bad_cell(tmp_path, whole):
    rows = read_rows(whole.path)
    rows[0]["peak_torque_n_m"] = float("inf")  # 1e9999 in the CSV reads as inf
    rows[1]["detection_delay_s"] = "soon"
    rows[2]["param_pendulum_hz"] = "fast"
    rows[3]["n_swaps"] = "many"
    csv_path = tmp_path / "trials.csv"
    edit_csv(whole.path, csv_path, 1, "pendulum_settling_time_s", "1e9999")
    from_csv = read_rows(csv_path)
    for bad in (rows, from_csv):
        summary = sweep.write_report(bad, tmp_path / "report")
        assert summary["trials"] == 6
        json.loads((tmp_path / "report" / "summary.json").read_text())  # strict JSON: no inf/NaN
    assert sweep.summarize(rows)["bad_cells"]["count"] == 4
    assert sweep.summarize(from_csv)["bad_cells"]["first"][0]["column"] == "pendulum_settling_time_s"
    assert "1 cell(s)" in (tmp_path / "report" / "report.html").read_text()


@pytest.mark.parametrize(("flag", "value"), [("--limit", "-3"), ("--workers", "-1")])
def test_negative_limit_or_workers_is_one_line(tmp_path, capsys, flag, value):
    camp = tmp_path / "c.toml"
    camp.write_text('[campaign]\nseed = 1\ncontrollers = ["nominal"]\n[[scenario]]\nname = "disturbance"\n')
    assert main(["sweep", str(camp), "--out", str(tmp_path / "out"), flag, value, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"argument {flag}: must be a non-negative integer, got '{value}'" in err[0]
    assert not (tmp_path / "out").exists()  # nothing written


# -- damaged stores and full disks -----------------------------------------------------------------------------
# 30 disturbance trials of 1 s each (one nominal LQG design per process, then about 20 ms a trial): a store of
# about 20 pages of 4 KiB, one row a page
SHORT = {"campaign": {"seed": 4, "repeats": 15, "controllers": ["nominal"]},
         "scenario": [{"name": "disturbance", "pendulum_hz": [1.6, 2.2], "first_impulse_s": 0.2, "release_s": 0.4,
                       "second_impulse_s": 0.6, "duration_s": 1.0}]}


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    return sweep.run_campaign(parse_campaign(SHORT), tmp_path_factory.mktemp("short"), workers=0)


def damaged_copy(done, dst, how, seed):
    """A copy of a results directory whose store is damaged as a disk or a copy can damage it (seeded)."""
    import random
    import shutil

    shutil.copytree(done.store_path.parent, dst)
    path = dst / STORE_NAME
    data = bytearray(path.read_bytes())
    rng = random.Random(seed)
    if how == "2000 random bytes":  # the first case: a run of bytes in the middle
        mid = rng.randrange(len(data) // 4, 3 * len(data) // 4)
        data[mid:mid + 2000] = rng.randbytes(2000)
    elif how == "20 random bytes":  # the second: single bytes anywhere after the file header
        for _ in range(20):
            data[rng.randrange(100, len(data))] = rng.randrange(256)
    elif how == "truncated":  # a copy cut short
        del data[rng.randrange(len(data) // 3, len(data) - 1):]
    elif how == "schema destroyed":  # page 1 (the file header kept, the schema overwritten)
        data[100:4096] = rng.randbytes(3996)
    path.write_bytes(bytes(data))
    return bytes(data)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("how", ["2000 random bytes", "20 random bytes", "truncated"])
def test_a_damaged_store_is_salvaged_and_the_rest_run_again(tmp_path, short, how, seed):
    """What reads back intact (checksum, identity) is kept, the rest is reported and run again, the damaged file
    is kept aside unchanged: the campaign ends with exactly the rows of an undamaged run."""
    out = tmp_path / "out"
    damaged = damaged_copy(short, out, how, seed)
    c = parse_campaign(SHORT)
    again = sweep.run_campaign(c, out, workers=0)  # before: sqlite3.DatabaseError or OperationalError
    assert again.n_skipped + again.n_run == again.n_trials == 30
    assert strip(again.rows) == strip(short.rows)
    aside = sorted(out.glob(f"{STORE_NAME}.damaged-*"))
    if aside:  # the file was damaged in its structure: salvaged into a new store, the old one kept as it was
        assert len(aside) == 1 and aside[0].read_bytes() == damaged
        notice, = (n for n in again.notices if "was damaged" in n)
        assert f"kept as {aside[0].name}" in notice and f"{again.n_skipped} row(s) read back intact" in notice
        assert f"the other {again.n_run} trial(s)" in notice
    else:  # the structure was intact (damage in the rows' text only, or the last page cut): rejected in place
        assert again.n_run > 0 and any("failed their checks" in n for n in again.notices)
    with sqlite3.connect(out / STORE_NAME) as db:
        assert db.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    assert sweep.run_campaign(c, out, workers=0).n_run == 0  # nothing left to repeat


def test_a_store_beyond_salvage_is_one_line_and_kept(tmp_path, short, capsys):
    out = tmp_path / "out"
    damaged = damaged_copy(short, out, "schema destroyed", 0)
    with pytest.raises(sweep.StoreError, match=r"damaged beyond salvage .*Keep it aside \(mv "):
        sweep.run_campaign(parse_campaign(SHORT), out, workers=0)
    camp = tmp_path / "short.toml"
    import tomli_w

    camp.write_text(tomli_w.dumps(SHORT))
    assert main(["sweep", str(camp), "--out", str(out), "--workers", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and err[1].startswith(f"flexarm sweep: error: {out / STORE_NAME} is damaged beyond salvage")
    assert (out / STORE_NAME).read_bytes() == damaged  # never changed, never removed
    assert not list(out.glob(f"{STORE_NAME}.damaged-*"))


def count_rows(out):
    with sqlite3.connect(out / STORE_NAME) as db:
        return db.execute("SELECT count(*) FROM trials").fetchone()[0]


def test_a_full_disk_ends_with_the_cause_and_loses_no_row(tmp_path, short, monkeypatch, capsys):
    c = parse_campaign(SHORT)
    out = tmp_path / "out"
    sweep.run_campaign(c, out, workers=0, limit=4)
    from flexarm.sweep import store as store_module

    real = sqlite3.connect
    room = [3]

    def connect(path, *args, **kw):  # SQLite's page limit: the database grows by 3 pages, then SQLITE_FULL
        db = real(path, *args, **kw)
        (pages,), = db.execute("PRAGMA page_count").fetchall()
        db.execute(f"PRAGMA max_page_count = {pages + room[0]}")
        return db

    monkeypatch.setattr(store_module.sqlite3, "connect", connect)
    with pytest.raises(sweep.StoreError, match="is full") as first:
        sweep.run_campaign(c, out, workers=0)
    stored = count_rows(out)
    assert 4 < stored < 30 and f"the {stored} row(s) stored before stay stored" in str(first.value)
    assert str(out / STORE_NAME) in str(first.value) and "free on the filesystem of" in str(first.value)
    # a rerun while still full: the same cause, not "cannot rollback - no transaction is active"
    room[0] = 0
    camp = tmp_path / "short.toml"
    import tomli_w

    camp.write_text(tomli_w.dumps(SHORT))
    assert main(["sweep", str(camp), "--out", str(out), "--workers", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and err[1].startswith("flexarm sweep: error: cannot store the row of") and "is full" in err[1]
    assert "rollback" not in err[1] and count_rows(out) == stored
    # space again: the sweep resumes and ends with the rows of a run that never saw a full disk
    monkeypatch.setattr(store_module.sqlite3, "connect", real)
    done = sweep.run_campaign(c, out, workers=0)
    assert done.n_skipped == stored and strip(done.rows) == strip(short.rows)


def test_a_full_disk_when_the_report_is_written_is_one_line(tmp_path, short, monkeypatch, capsys):
    """The rows are stored, the report does not fit (matplotlib's OSError names no file): one line saying where,
    and that the rows are safe."""
    import errno
    import shutil

    import tomli_w

    out = tmp_path / "out"
    shutil.copytree(short.store_path.parent, out)
    camp = tmp_path / "short.toml"
    camp.write_text(tomli_w.dumps(SHORT))

    def no_space(*args, **kw):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(sweep, "write_report", no_space)
    assert main(["sweep", str(camp), "--out", str(out), "--workers", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and err[1] == (f"flexarm sweep: error: cannot write the report in {out}: No space left on "
                                        f"device; the 30 stored trials are safe in {out / STORE_NAME}: free some "
                                        "space and run the same command again (it writes the report)")
    assert count_rows(out) == 30


def test_a_damaged_store_of_another_campaign_is_refused_not_salvaged(tmp_path):
    other = json.loads(json.dumps(SHORT))
    other["campaign"]["seed"] = 5
    theirs = sweep.run_campaign(parse_campaign(other), tmp_path / "theirs", workers=0, limit=8)
    out = tmp_path / "out"
    damaged = damaged_copy(theirs, out, "2000 random bytes", 0)
    with pytest.raises(sweep.CampaignError, match="another campaign"):
        sweep.run_campaign(parse_campaign(SHORT), out, workers=0)
    assert (out / STORE_NAME).read_bytes() == damaged and not list(out.glob(f"{STORE_NAME}.damaged-*"))
