"""The harness end to end on the quick grid: pool run and report, resume after
kill -9 of the driver and of a worker, Ray (local, loopback only) against the
pool, replay of a stored trial, and the errors of the command line."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections import Counter

import pytest

from tests.bench.conftest import QUICK, ROOT, db_rows, egrasp


def _report_totals(out) -> dict:
    import csv

    with open(out / "tgsr.csv") as f:
        return {
            (r["method"], r["noise_mm"], r["object"], r["bin"]): (
                int(r["successes"]),
                int(r["trials"]),
            )
            for r in csv.DictReader(f)
        }


def _check_report_matches(db, out):
    r = egrasp("report", db, "--out", out)
    assert r.returncode == 0, r.stderr
    rows = db_rows(db)
    totals = _report_totals(out)
    for m in {x["method"] for x in rows}:
        mine = [x for x in rows if x["method"] == m]
        assert totals[(m, "all", "all", "all")] == (sum(x["success"] for x in mine), len(mine))
        for x in mine:
            k = (m, f"{1e3 * x['noise']:g}", x["object"], x["bin"])
            cell = [y for y in mine if (f"{1e3 * y['noise']:g}", y["object"], y["bin"]) == k[1:]]
            assert totals[k] == (sum(y["success"] for y in cell), len(cell))
    return rows


def test_quick_grid_end_to_end(quick_pool_db, tmp_path):
    rows = _check_report_matches(quick_pool_db, tmp_path / "rep")
    assert len(rows) == 8 and {r["method"] for r in rows} == {"adaptive", "paper"}
    assert all(r["code_version"] and r["code_version"].startswith("0.") for r in rows)
    assert {r["outcome"] for r in rows} <= {
        "success",
        "perception",
        "estimation",
        "no_valid_candidate",
        "execution",
        "slip",
    }
    for r in rows:
        assert r["t_total"] > 0 and r["t_simulation"] is not None
        assert r["success"] == (r["outcome"] == "success")
        assert r["success"] == 0 or r["lifted_height"] >= 0.20
    # same placements and noise draws for both methods
    seeds = {}
    for r in rows:
        seeds.setdefault((r["cell"], r["idx"]), set()).add((r["placement_seed"], r["noise_seed"]))
    assert all(len(v) == 1 for v in seeds.values())
    # re-running the same command resumes: nothing to do, nothing duplicated
    again = egrasp("bench", "--grid", QUICK, "--trials", 1, "--workers", 2, "--db", quick_pool_db)
    assert again.returncode == 0 and "nothing to run" in again.stderr
    assert len(db_rows(quick_pool_db)) == 8


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(x) for x in f.read().split()]
    except OSError:
        return []


def _wait_rows(db, n, proc, timeout=120):
    t0 = time.time()
    while time.time() - t0 < timeout:
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else "bench exited early"
        try:
            conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1)
            k = conn.execute("SELECT count(*) FROM trials").fetchone()[0]
            conn.close()
            if k >= n:
                return k
        except sqlite3.OperationalError:
            pass
        time.sleep(0.2)
    raise AssertionError(f"fewer than {n} rows after {timeout} s")


def _start(db, *extra):
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "egrasp_drake.apps.cli",
            "bench",
            "--grid",
            str(QUICK),
            "--workers",
            "2",
            "--db",
            str(db),
            "--quiet",
            *extra,
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def _assert_complete(db, expected):
    rows = db_rows(db)
    keys = Counter((r["grid"], r["method"], r["cell"], r["idx"]) for r in rows)
    assert len(rows) == expected and max(keys.values()) == 1
    return rows


def test_resume_after_kill_9_of_the_driver(tmp_path):
    db = tmp_path / "resume.sqlite"
    proc = _start(db)
    _wait_rows(db, 3, proc)
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    n_killed = len(db_rows(db))
    assert 3 <= n_killed < 16
    # orphaned workers notice the driver is gone and exit: their watch polls every 0.5 s, but a
    # worker inside a simulation step gets the GIL back only when the step yields it, which
    # under load takes seconds (a loaded run of 4014261: 1.5 s was not enough); they must not
    # run on
    deadline = time.monotonic() + 30.0
    while True:
        alive = [
            w
            for w in workers
            if os.path.exists(f"/proc/{w}") and open(f"/proc/{w}/stat").read().split()[2] != "Z"
        ]
        if not alive or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert not alive, "pool workers outlived the driver by 30 s"
    again = egrasp("bench", "--grid", QUICK, "--workers", 2, "--db", db, "--quiet")
    assert again.returncode == 0, again.stderr
    assert f"{16 - n_killed} trials to run ({n_killed} of 16 already stored)" in again.stderr
    _assert_complete(db, 16)
    _check_report_matches(db, tmp_path / "rep")


def test_kill_9_of_a_worker_loses_and_duplicates_nothing(tmp_path):
    db = tmp_path / "worker.sqlite"
    proc = _start(db, "--trials", "1")
    _wait_rows(db, 2, proc)
    kids = [c for c in _children(proc.pid) if "spawn_main" in open(f"/proc/{c}/cmdline").read()]
    assert kids, "no pool worker found"
    os.kill(kids[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 0, err
    assert "a worker process died" in err
    _assert_complete(db, 8)


@pytest.fixture(scope="module")
def ray_db(tmp_path_factory):
    pytest.importorskip("ray")
    db = tmp_path_factory.mktemp("ray") / "quick_ray.sqlite"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "egrasp_drake.apps.cli",
            "bench",
            "--grid",
            str(QUICK),
            "--trials",
            "1",
            "--ray",
            "auto",
            "--workers",
            "2",
            "--db",
            str(db),
            "--quiet",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # while it runs: every socket Ray's processes listen on is on the loopback interface
    listening = set()
    while proc.poll() is None:
        listening |= _listening_of_descendants(proc.pid)
        time.sleep(0.5)
    out, err = proc.communicate()
    assert proc.returncode == 0, err
    return db, listening, err


def _descendants(pid):
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        for task in os.listdir(f"/proc/{p}/task") if os.path.exists(f"/proc/{p}/task") else []:
            try:
                with open(f"/proc/{p}/task/{task}/children") as f:
                    kids = [int(x) for x in f.read().split()]
            except OSError:
                kids = []
            for k in kids:
                if k not in out:
                    out.add(k)
                    todo.append(k)
    return out


def _listening_of_descendants(pid) -> set[str]:
    pids = _descendants(pid) | {pid}
    try:
        ss = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        pytest.skip("ss is not available")
    found = set()
    for line in ss.splitlines():
        if any(f"pid={p}," in line for p in pids):
            found.add(line.split()[3])
    return found


def test_ray_local_matches_the_pool_and_binds_loopback_only(ray_db, quick_pool_db):
    db, listening, err = ray_db
    assert "started a local Ray on 127.0.0.1" in err
    assert listening, "found no listening socket of the Ray processes"
    assert all(a.startswith(("127.0.0.1:", "[::ffff:127.0.0.1]:", "[::1]:")) for a in listening), (
        listening
    )
    ray_rows = {(r["method"], r["cell"], r["idx"]): r for r in db_rows(db)}
    pool_rows = {(r["method"], r["cell"], r["idx"]): r for r in db_rows(quick_pool_db)}
    assert ray_rows.keys() == pool_rows.keys() and len(ray_rows) == 8
    for k, a in pool_rows.items():
        b = ray_rows[k]
        assert (a["outcome"], a["placement_seed"], a["noise_seed"]) == (
            b["outcome"],
            b["placement_seed"],
            b["noise_seed"],
        )
        if a["lifted_height"] is None:
            assert b["lifted_height"] is None
        else:
            assert abs(a["lifted_height"] - b["lifted_height"]) < 1e-9, k


def test_replay_reproduces_a_stored_trial(quick_pool_db, tmp_path):
    rows = db_rows(quick_pool_db)
    r0 = next(r for r in rows if r["outcome"] == "success")
    trial_id = f"{r0['method']}/{r0['cell']}/{r0['idx']}"
    res = egrasp("demo", "--replay", quick_pool_db, trial_id, "--out", tmp_path / "replay")
    assert res.returncode == 0, res.stderr
    assert "the replay reproduced it" in res.stdout
    import json

    summary = json.loads((tmp_path / "replay" / "summary.json").read_text())
    assert summary["outcome"] == r0["outcome"] and summary["replay"]["row_id"] == r0["id"]
    assert abs(summary["lifted_height"] - r0["lifted_height"]) < 1e-9
    assert (tmp_path / "replay" / "recording.html").exists()
    bad = egrasp(
        "demo", "--replay", quick_pool_db, "adaptive/can/d9/5mm/0", "--out", tmp_path / "x"
    )
    assert bad.returncode == 2 and "has no trial" in bad.stderr


def test_cli_errors_are_clear_and_keep_finished_trials(quick_pool_db, tmp_path):
    import shutil

    before = db_rows(quick_pool_db)
    r = egrasp("bench", "--grid", QUICK, "--methods", "adaptive,nosuch", "--db", quick_pool_db)
    assert r.returncode == 2 and "unknown grasp method 'nosuch'" in r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text(QUICK.read_text().replace("objects: [can, apple]", "objects: [can, unicorn]"))
    r = egrasp("bench", "--grid", bad, "--db", quick_pool_db)
    assert (
        r.returncode == 2
        and "key 'objects[1]': unknown object 'unicorn'" in r.stderr
        and str(bad) in r.stderr
    )
    bad.write_text("name: x\ntrials: [1\n")
    r = egrasp("bench", "--grid", bad, "--db", quick_pool_db)
    assert r.returncode == 2 and "not valid YAML" in r.stderr
    # read-only copy
    ro = tmp_path / "ro.sqlite"
    shutil.copy(quick_pool_db, ro)
    ro.chmod(0o444)
    r = egrasp("bench", "--grid", QUICK, "--trials", 2, "--db", ro)
    assert r.returncode == 2 and "read-only" in r.stderr
    assert len(db_rows(ro)) == len(before)
    # locked by another program
    other = sqlite3.connect(quick_pool_db, isolation_level=None)
    other.execute("BEGIN EXCLUSIVE")
    try:
        r = egrasp(
            "bench", "--grid", QUICK, "--trials", 2, "--db", quick_pool_db, "--busy-timeout", "0.5"
        )
    finally:
        other.execute("ROLLBACK")
        other.close()
    assert r.returncode == 2 and "write lock" in r.stderr
    assert db_rows(quick_pool_db) == before
