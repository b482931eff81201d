"""Clean ends: a sweep killed by SIGTERM, SIGINT (Ctrl-C to the process group), SIGHUP or SIGKILL leaves no
worker process behind after 10 s, ends with one line (SIGINT: exit 130, SIGTERM: 143, SIGHUP: 129), and resumes
losing and repeating nothing. Real sweeps in a subprocess with 2 real worker processes; processes are read from
/proc."""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flexarm import sweep

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc (Linux)")

# 32 short trials of the nominal LQG (the cheapest kind: what is tested is the processes and the store, not the
# controller), 0.2-0.7 s each: the signal is sent once 2 rows are stored, with 30 trials (several seconds on 2
# workers) still to run, and the in-process resume of the rest costs seconds, not the minutes of adaptive trials
N_TRIALS = 32
CAMPAIGN = """\
[campaign]
name = "kill-me"
seed = 5
repeats = 8
controllers = ["nominal"]

[[scenario]]
name = "disturbance"
payload = ["free", "locked"]
pendulum_hz = [1.6, 2.2]
first_impulse_s = 1.0
release_s = 3.0
second_impulse_s = 4.0
duration_s = 6.0
"""
SRC = str(Path(sweep.__file__).resolve().parents[2])


def _stat(pid: int) -> tuple[int, str, int] | None:
    """(parent pid, state, start time) of a process, or None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    fields = text[text.rindex(")") + 2:].split()
    return int(fields[1]), fields[0], int(fields[19])


def _descendants(root: int) -> dict[int, int]:
    """pid -> start time of every process below ``root``."""
    parents = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and (st := _stat(int(d.name))) is not None:
            parents[int(d.name)] = st
    out, todo = {}, [root]
    while todo:
        p = todo.pop()
        for pid, (ppid, _, start) in parents.items():
            if ppid == p and pid not in out:
                out[pid] = start
                todo.append(pid)
    return out


def _alive(pid: int, start: int) -> bool:
    st = _stat(pid)
    return st is not None and st[2] == start and st[1] not in ("Z", "X")


def _stored(out: Path) -> int:
    try:
        with sqlite3.connect(f"file:{out / 'trials.sqlite'}?mode=ro", uri=True, timeout=1) as db:
            return db.execute("SELECT count(*) FROM trials").fetchone()[0]
    except sqlite3.Error:
        return 0


def _start(tmp_path: Path) -> tuple[subprocess.Popen, Path, Path]:
    camp = tmp_path / "kill.toml"
    camp.write_text(CAMPAIGN)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "flexarm.cli", "sweep", str(camp), "--out", str(out), "--workers",
                             "2", "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                            start_new_session=True, text=True)
    return proc, camp, out


@pytest.mark.parametrize(("how", "code"), [("SIGTERM", 143), ("SIGINT", 130), ("SIGHUP", 129), ("SIGKILL", -9)])
def test_killed_sweep_leaves_no_worker_and_resumes(tmp_path, how, code):
    proc, camp, out = _start(tmp_path)
    try:
        end = time.monotonic() + 120
        while _stored(out) < 2:  # the workers are up and running trials
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < end, "no trial stored within 120 s"
            time.sleep(0.05)
        kids = _descendants(proc.pid)
        assert len(kids) >= 2  # the two workers (and the resource tracker)
        if how == "SIGINT":
            os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C at a terminal: the whole process group
        else:
            os.kill(proc.pid, getattr(signal, how))
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    killed_at = time.monotonic()
    while any(_alive(p, s) for p, s in kids.items()) and time.monotonic() < killed_at + 10:
        time.sleep(0.1)
    assert not [p for p, s in kids.items() if _alive(p, s)], "worker processes outlived the sweep by 10 s"
    assert proc.returncode == code
    if how != "SIGKILL":
        assert "Traceback" not in err
        lines = err.strip().splitlines()
        assert lines[0].startswith("campaign 'kill-me'") and len(lines) == 2, err
        assert ("interrupted" if how == "SIGINT" else f"terminated ({how})") in lines[1]
        assert "run the same command again to resume" in lines[1]
    # resume: the stored rows are kept (none rerun), the rest run once
    before = _stored(out)
    campaign = sweep.load_campaign(camp)
    seen = []
    done = sweep.run_campaign(campaign, out, workers=0, progress=lambda d, n, row: seen.append(row["trial_id"]))
    assert done.n_skipped == before and done.n_run == N_TRIALS - before and not done.notices
    assert len(seen) == len(set(seen)) == N_TRIALS - before
    assert len(done.rows) == N_TRIALS and {r["status"] for r in done.rows} == {"ok"}
    assert json.loads((out / "campaign.json").read_text())["fingerprint"] == campaign.fingerprint
