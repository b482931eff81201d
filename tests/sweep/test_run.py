"""Running campaigns: rows as they arrive, resume after a kill, failures recorded, Dask = local, the report."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flexarm import sweep
from flexarm.sweep.campaign import parse_campaign
from flexarm.sweep.execute import as_stored, read_rows

# Short disturbance tests (6 s): impulse at 1 s, release at 3 s, the excitation at 4 s.
SMALL = {"campaign": {"seed": 11, "repeats": 2, "controllers": ["nominal", "oracle"]},
         "scenario": [{"name": "disturbance", "pendulum_hz": [1.6, 2.2], "payload": ["free", "locked"],
                       "first_impulse_s": 1.0, "release_s": 3.0, "second_impulse_s": 4.0, "duration_s": 6.0,
                       "pad_mass_error": {"uniform": [-0.1, 0.1]}}]}


def comparable(rows):
    """Rows without what legitimately differs between runs (wall times)."""
    drop = {"trial_wall_s", "wall_time_s", "setup_time_s", "real_time_factor"}
    return {r["trial_id"]: {k: v for k, v in r.items() if k not in drop} for r in rows}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small campaign run whole, in this process."""
    out = tmp_path_factory.mktemp("reference")
    return sweep.run_campaign(parse_campaign(SMALL), out, workers=0)


def test_rows_carry_parameters_and_metrics(reference):
    assert reference.n_trials == 16 and reference.n_run == 16 and reference.n_failed == 0
    row = reference.rows[0]
    for key in ("trial_id", "case", "controller", "param_pendulum_hz", "param_pad_mass_error", "param_payload",
                "detection_delay_s", "payload_rms_error_m", "peak_torque_n_m", "swaps", "status"):
        assert key in row
    assert isinstance(row["swaps"], list)
    # the pad mass error is the truth's: the simulated pendulum is longer or shorter for the same frequency
    lengths = {r["param_pad_mass_error"]: r["pendulum_length_m"] for r in reference.rows if r["pendulum_length_m"]}
    assert len(set(lengths.values())) == len(lengths) > 1


@pytest.mark.determinism
def test_one_trial_reproduces_alone(reference):
    trials = parse_campaign(SMALL).trials()
    t = trials[5]
    alone = sweep.run_trial(t)
    assert comparable([as_stored(alone)]) == {t.trial_id: comparable(reference.rows)[t.trial_id]}


def _die_inside_a_transaction(db_path, trial_id):
    """A process killed while it writes a row: the transaction is begun, the row inserted, never committed."""
    import sqlite3

    db = sqlite3.connect(db_path, isolation_level=None)
    db.execute("BEGIN IMMEDIATE")
    db.execute("INSERT INTO trials SELECT ?, fingerprint, row, checksum FROM trials LIMIT 1", (trial_id,))
    os._exit(9)


@pytest.mark.determinism
def test_kill_and_rerun_loses_nothing_and_repeats_nothing(tmp_path, reference):
    import multiprocessing

    c = parse_campaign(SMALL)
    first = sweep.run_campaign(c, tmp_path, workers=0, limit=5)
    assert first.n_run == 5
    # a kill in the middle of writing a row leaves no row behind (SQLite rolls the transaction back)
    proc = multiprocessing.get_context("spawn").Process(target=_die_inside_a_transaction,
                                                        args=(first.store_path, "c00007-nominal"))
    proc.start()
    proc.join(60)
    assert proc.exitcode == 9
    seen = []
    second = sweep.run_campaign(c, tmp_path, workers=0, progress=lambda done, total, row: seen.append(row["trial_id"]))
    assert second.n_skipped == 5 and second.n_run == 11 and not second.notices
    assert not set(seen) & {r["trial_id"] for r in first.rows}  # no finished trial repeated
    assert "c00007-nominal" in seen
    ids = [r["trial_id"] for r in read_rows(tmp_path / "trials.csv")]
    assert len(ids) == len(set(ids)) == 16  # nothing lost, nothing twice
    assert comparable(second.rows) == comparable(reference.rows)
    third = sweep.run_campaign(c, tmp_path, workers=0)
    assert third.n_run == 0 and third.n_skipped == 16


def test_directory_of_another_campaign_is_refused(tmp_path):
    sweep.run_campaign(parse_campaign(SMALL), tmp_path, workers=0, limit=1)
    other = json.loads(json.dumps(SMALL))
    other["campaign"]["seed"] = 12
    with pytest.raises(sweep.CampaignError, match="another campaign"):
        sweep.run_campaign(parse_campaign(other), tmp_path, workers=0)


def test_a_failing_trial_is_recorded_and_the_campaign_goes_on(tmp_path, monkeypatch):
    from flexarm.sweep import trial as trial_module

    real = trial_module.make_trial_controller

    def flaky(kind, design, **kw):
        if kind == "oracle":
            raise RuntimeError("oracle exploded\non two lines")
        return real(kind, design, **kw)

    monkeypatch.setattr(trial_module, "make_trial_controller", flaky)
    done = sweep.run_campaign(parse_campaign(SMALL), tmp_path, workers=0)
    assert done.n_run == 16 and done.n_failed == 8
    bad = [r for r in read_rows(tmp_path / "trials.csv") if r["status"] == "error"]
    assert len(bad) == 8 and all(r["controller"] == "oracle" for r in bad)
    assert "RuntimeError: oracle exploded | on two lines" in bad[0]["error"]
    # a rerun skips them, unless asked to retry
    assert sweep.run_campaign(parse_campaign(SMALL), tmp_path, workers=0).n_run == 0
    monkeypatch.setattr(trial_module, "make_trial_controller", real)
    again = sweep.run_campaign(parse_campaign(SMALL), tmp_path, workers=0, retry_errors=True)
    assert again.n_run == 8 and again.n_failed == 0


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float) -> None:
    end = time.monotonic() + timeout
    while not path.exists():
        if proc.poll() is not None or time.monotonic() > end:
            raise RuntimeError(f"dask process did not start (exit code {proc.poll()})")
        time.sleep(0.1)


@pytest.mark.determinism
def test_dask_cluster_gives_the_same_rows(tmp_path, reference):
    """A real dask.distributed cluster: scheduler and worker are separate processes on 127.0.0.1."""
    pytest.importorskip("distributed", reason="dask[distributed] is a test dependency: pip install -e '.[test]'")
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    file = tmp_path / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    logs = (tmp_path / "scheduler.log").open("w"), (tmp_path / "worker.log").open("w")
    scheduler = subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
                                  str(file)], stdout=logs[0], stderr=subprocess.STDOUT, env=env)
    workers = []
    try:
        _wait_for(file, scheduler, 60)
        for _ in range(2):  # two worker processes, one thread each
            workers.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                             str(file), "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard",
                                             "--no-nanny"], stdout=logs[1], stderr=subprocess.STDOUT, env=env))
        address = json.loads(file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=90)  # bounded: fails instead of hanging if a worker cannot start
            assert all(w.startswith("tcp://127.0.0.1:") for w in client.scheduler_info()["workers"])
        done = sweep.run_campaign(parse_campaign(SMALL), tmp_path / "out", scheduler=address)
        assert done.n_run == 16 and done.n_failed == 0
        assert comparable(done.rows) == comparable(reference.rows)
    finally:
        procs = [*workers, scheduler]
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for log in logs:
            log.close()


@pytest.mark.determinism
@pytest.mark.parametrize("workers", [1, 2])
def test_local_pool_gives_the_same_rows(tmp_path, reference, workers):
    # bit for bit (==, not approx): the in-process reference and the workers all compute on one BLAS thread
    done = sweep.run_campaign(parse_campaign(SMALL), tmp_path, workers=workers)
    assert comparable(done.rows) == comparable(reference.rows)


@pytest.mark.determinism
def test_a_trial_in_process_ignores_the_process_blas_threads():
    # a process that lets BLAS use two threads (OpenBLAS's default on 2 cores) still runs a trial on one: the row
    # is the row of a process held to one thread, bit for bit
    from threadpoolctl import threadpool_info, threadpool_limits

    trial = parse_campaign(SMALL).trials()[6]  # oracle, free pendulum: a design at the true frequency
    def blas_threads():
        return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]

    with threadpool_limits(limits=2, user_api="blas"):
        before = blas_threads()
        two = sweep.run_trial(trial)
        assert blas_threads() == before  # the process's own setting is back after the trial
    with threadpool_limits(limits=1, user_api="blas"):
        one = sweep.run_trial(trial)
    assert two["status"] == one["status"] == "ok"
    assert comparable([as_stored(two)]) == comparable([as_stored(one)])


def test_report(tmp_path, reference):
    summary = sweep.write_report(reference.rows, tmp_path, title="small")
    for name in ("summary.json", "report.png", "report.html"):
        assert (tmp_path / name).stat().st_size > 0
    assert json.loads((tmp_path / "summary.json").read_text())["trials"] == 16
    nominal = summary["controllers"]["nominal"]
    # 4 locked cases per controller, 4 free; the nominal LQG never swaps
    assert nominal["false_swaps_locked"]["n"] == 4 and nominal["false_swaps_locked"]["count"] == 0
    assert nominal["detection"]["n"] == 4 and nominal["detection"]["count"] == 0
    assert {r["controller"] for r in summary["table"]} == {"nominal", "oracle"}


def _wilson_closed_form(k, n, z=1.959963984540054):
    """The interval as flexarm computed it by hand before scipy (E. B. Wilson 1927)."""
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * (p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5
    return (0.0 if k == 0 else centre - half), (1.0 if k == n else centre + half)


def test_wilson_interval():
    # 0 of 140: upper bound z²/(n + z²) = 3.8415/143.84 = 0.02671
    lo, hi = sweep.wilson_interval(0, 140)
    assert lo == 0.0 and hi == pytest.approx(3.841458820694124 / (140 + 3.841458820694124), rel=1e-12)
    # symmetric: k of n and n - k of n mirror each other
    lo1, hi1 = sweep.wilson_interval(7, 20)
    lo2, hi2 = sweep.wilson_interval(13, 20)
    assert lo1 == pytest.approx(1 - hi2) and hi1 == pytest.approx(1 - lo2)
    # 50 of 100: 0.5 ± 1.96 sqrt(0.25/100 + 1.96²/40000) / (1 + 1.96²/100) = [0.4038, 0.5962]
    assert sweep.wilson_interval(50, 100) == pytest.approx((0.40383, 0.59617), abs=1e-5)
    # scipy's binomtest(k, n).proportion_ci(method="wilson") gives the hand-written values, at every k
    for n in (1, 2, 5, 20, 70, 140, 1000):
        for k in range(n + 1):
            assert sweep.wilson_interval(k, n) == pytest.approx(_wilson_closed_form(k, n), abs=1e-15)
    assert sweep.wilson_interval(0, 0) == (0.0, 1.0)
    # a lower confidence level gives a narrower interval
    lo90, hi90 = sweep.wilson_interval(7, 20, confidence_level=0.90)
    assert lo1 < lo90 < hi90 < hi1
    with pytest.raises(ValueError, match="successes"):
        sweep.wilson_interval(3, 2)


def _blas_and_env():
    import threadpoolctl

    return threadpoolctl.threadpool_info(), {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                                            "MKL_NUM_THREADS")}


def test_workers_limit_blas_with_threadpoolctl_not_the_environment():
    from flexarm.sweep.execute import worker_pool

    with worker_pool(1) as pool:
        info, env = pool.submit(_blas_and_env).result(timeout=120)
    blas = [i for i in info if i.get("user_api") == "blas"]
    assert blas and all(i["num_threads"] == 1 for i in blas)
    assert env == _blas_and_env()[1]  # the workers' environment is this process's, untouched


def test_progress_bar_onlyon_a_terminal(tmp_path, capsys, on_a_terminal):
    camp = tmp_path / "c.toml"
    camp.write_text('[campaign]\nseed = 1\nrepeats = 3\ncontrollers = ["nominal"]\n[[scenario]]\n'
                    'name = "disturbance"\nfirst_impulse_s = 1.0\nrelease_s = 3.0\nsecond_impulse_s = 4.0\n'
                    'duration_s = 5.0\n')
    shown = on_a_terminal(["sweep", str(camp), "--out", str(tmp_path / "tty"), "--workers", "0"], tmp_path)
    assert "trials: 100%" in shown and "3/3" in shown and "failed=0" in shown
    from flexarm.cli import main

    assert main(["sweep", str(camp), "--out", str(tmp_path / "pipe"), "--workers", "0"]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err and "100%" not in err and len(err.strip().splitlines()) == 1  # the campaign line only


def test_a_sweep_whose_trials_fail_does_not_exit_0(tmp_path, capsys, monkeypatch):
    """Every trial failing (here: every controller raising) is a sweep that produced nothing: exit status 1 and one
    line naming the count and the first error; the rows stay stored, and --retry-errors reruns them."""
    from flexarm.cli import main
    from flexarm.sweep import trial as trial_module

    def broken(kind, design, **kw):
        raise RuntimeError("no controller today")

    monkeypatch.setattr(trial_module, "make_trial_controller", broken)
    camp = tmp_path / "c.toml"
    camp.write_text('[campaign]\nseed = 1\nrepeats = 3\ncontrollers = ["nominal"]\n[[scenario]]\n'
                    'name = "disturbance"\nduration_s = 9.0\n')
    argv = ["sweep", str(camp), "--out", str(tmp_path / "out"), "--workers", "0", "--no-progress"]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("flexarm sweep: 3 of 3 trials failed") and "c00000-nominal: RuntimeError: no controller "\
        "today" in err[-1] and "--retry-errors" in err[-1]
    assert main(argv) == 1  # still failed, still said
    assert "3 of 3 trials failed" in capsys.readouterr().err


# -- across machines: another OpenBLAS kernel (another machine's floating point, on this one) ---------------------
# What README.md ("Campaigns") promises across machines, key by key: the decisions exactly; the response to the
# excitation to 1e-5 relative; the rms values to 1 %; the noise floor after it (where the encoder's quantum and
# the motor's saturation make last-bit differences visible) to the noise's own size. Measured between OpenBLAS's
# Haswell and Sandybridge kernels on 36 drop-and-slew and disturbance rows: 1.7e-9, 3.1e-4, and 0.36 mm, 3.6 mrad,
# 0.11 /s, with the 'robust' recipes; with R1's synthesised designs (the file in use since issue 19) the response
# reached 4.0e-6 (the oracle's maximum payload error), hence 1e-5.
SAME = ("status", "detected", "controlled", "pendulum_settled", "pendulum_over_the_top", "pendulum_rotating_at_end",
        "saturated_at_end", "n_swaps", "final_controller", "controllers_used", "swaps_before_excitation",
        "vision_lost_samples", "pendulum_decay_from_s", "slew_time_to_1cm_s")
RESPONSE_REL = ("peak_torque_n_m", "payload_max_error_m", "pendulum_peak_rad", "max_deflection_m",
                "identified_frequency_hz", "detection_delay_s", "swap_delay_s",
                "frequency_error_pct", "pendulum_length_m")
RMS_REL = ("payload_rms_error_m", "torque_rms_n_m", "saturated_fraction")
# the settling time is a threshold crossing of the envelope: a last-bit difference can move it by a sample (measured
# 0.013 s with the synthesised designs), so it is promised to one control period
NOISE_ABS = {"pendulum_settling_time_s": 1 / 60, "payload_final_error_m": 1e-3, "slew_final_error_m": 1e-3,
             "slew_overshoot_m": 1e-3,
             "pendulum_final_rms_rad": 0.01, "pendulum_late_rms_rad": 0.01, "pendulum_envelope_floor_rad": 0.01,
             "pendulum_decay_rate_per_s": 0.5}
WALL = {"trial_wall_s", "wall_time_s", "setup_time_s", "real_time_factor"}


def _close(a, b, rel):
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= rel * max(abs(a), abs(b))


def _other_kernel() -> str:
    from threadpoolctl import threadpool_info

    here = {i.get("architecture") for i in threadpool_info() if i.get("internal_api") == "openblas"}
    if not here:
        pytest.skip("numpy's BLAS is not OpenBLAS: no second kernel to choose")
    return "Nehalem" if "Sandybridge" in here else "Sandybridge"  # both run on any x86_64 CPU of this decade


@pytest.mark.determinism
def test_another_blas_kernel_gives_the_same_decisions_and_rows_within_their_tolerance(tmp_path, reference):
    import platform

    if platform.machine() not in ("x86_64", "AMD64"):
        pytest.skip("OpenBLAS's x86_64 kernels")
    kernel = _other_kernel()
    out = tmp_path / "rows.json"
    code = ("import json, sys; from flexarm import sweep; from flexarm.sweep.campaign import parse_campaign; "
            "from flexarm.sweep.store import as_stored; "
            "rows = [as_stored(sweep.run_trial(t)) for t in parse_campaign(json.loads(sys.argv[1])).trials()]; "
            "open(sys.argv[2], 'w').write(json.dumps(rows))")
    env = {**os.environ, "OPENBLAS_CORETYPE": kernel}
    subprocess.run([sys.executable, "-c", code, json.dumps(SMALL), str(out)], env=env, check=True, timeout=600)
    other = {r["trial_id"]: r for r in json.loads(out.read_text())}
    here = {r["trial_id"]: r for r in reference.rows}
    assert other.keys() == here.keys()
    for tid, a in here.items():
        b = other[tid]
        known = set(SAME) | set(RESPONSE_REL) | set(RMS_REL) | set(NOISE_ABS) | WALL
        for key in a:
            if key.startswith("param_") or (key not in known and key != "swaps"):
                assert a[key] == b[key], (tid, key)  # identity and parameters
        for key in SAME:
            assert a[key] == b[key], (tid, key)
        for key in RESPONSE_REL:
            assert _close(a[key], b[key], 1e-5), (tid, key, a[key], b[key])
        for key in RMS_REL:
            assert _close(a[key], b[key], 0.01), (tid, key, a[key], b[key])
        for key, tol in NOISE_ABS.items():
            assert (a[key] is None) == (b[key] is None) and (a[key] is None or abs(a[key] - b[key]) <= tol), (tid, key)
        assert [s["time_s"] for s in a["swaps"]] == [s["time_s"] for s in b["swaps"]]
        for sa, sb in zip(a["swaps"], b["swaps"], strict=True):
            assert _close(sa["identified_frequency_hz"], sb["identified_frequency_hz"], 1e-5)
