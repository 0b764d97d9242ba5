"""The store opens only its own databases (a marker and a schema version),
migrates its own older ones, says a damaged one is corrupt, and lets two
runs on one database share the trials instead of each running them all."""

from __future__ import annotations

import hashlib
import itertools
import sqlite3
import subprocess
import sys
import threading
import time

import pytest

from egrasp_drake.apps.bench import runner
from egrasp_drake.apps.bench.grid import load_grid
from egrasp_drake.apps.bench.store import (
    APPLICATION_ID,
    COLUMNS,
    SCHEMA_VERSION,
    DatabaseError,
    ResultStore,
)
from egrasp_drake.apps.cli import main
from tests.bench.test_store_report import row

#: The store's tables as egrasp wrote them before the marker (commit 7421f18).
LEGACY_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS trials (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  {", ".join(f"{k} {t}" for k, t in COLUMNS.items() if k not in ("t_cpu", "node"))},
  UNIQUE (grid, method, cell, idx)
);
CREATE TABLE IF NOT EXISTS grids (
  name TEXT PRIMARY KEY, fingerprint TEXT NOT NULL, spec_json TEXT NOT NULL, created_at REAL
);
"""


def digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def foreign_db(
    path,
    script="CREATE TABLE trials (name TEXT, score REAL); INSERT INTO trials VALUES ('x', 1.0);",
):
    conn = sqlite3.connect(path)
    conn.executescript(script)
    conn.commit()
    conn.close()
    return path


@pytest.mark.parametrize(
    "script",
    [
        "CREATE TABLE trials (name TEXT, score REAL); INSERT INTO trials VALUES ('x', 1.0);",
        LEGACY_SCHEMA + "CREATE TABLE notes (t TEXT);",  # our tables beside someone else's
        LEGACY_SCHEMA.replace(
            "UNIQUE (grid, method, cell, idx)", "finished INTEGER"
        ),  # no unique key
        "PRAGMA application_id = 1234; CREATE TABLE t (x);",
    ],
)
def test_a_foreign_database_is_refused_untouched(tmp_path, capsys, script):
    db = foreign_db(tmp_path / "theirs.sqlite", script)
    before = digest(db)
    with pytest.raises(DatabaseError, match="is not an egrasp results database .* left untouched"):
        ResultStore(db)
    with pytest.raises(DatabaseError, match="is not an egrasp results database"):
        ResultStore(db, readonly=True)
    assert main(["bench", "--grid", "quick", "--db", str(db)]) == 2
    assert "not an egrasp results database" in capsys.readouterr().err
    assert digest(db) == before and not (tmp_path / "theirs.sqlite-wal").exists()


def test_a_new_database_carries_the_marker(tmp_path):
    db = tmp_path / "new.sqlite"
    with ResultStore(db) as s:
        s.add(row(idx=0))
    conn = sqlite3.connect(db)
    assert conn.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    conn.close()
    with ResultStore(db) as s:  # and opens again
        assert s.count() == 1


@pytest.mark.parametrize("with_t_cpu", [True, False])
def test_an_egrasp_store_of_before_the_marker_is_migrated(tmp_path, with_t_cpu):
    db = tmp_path / "old.sqlite"
    schema = (
        LEGACY_SCHEMA
        if not with_t_cpu
        else LEGACY_SCHEMA.replace("trial_json TEXT", "trial_json TEXT, t_cpu REAL")
    )
    conn = sqlite3.connect(db)
    conn.executescript(schema)
    old = {k: v for k, v in row(idx=4).items() if k != "t_cpu"}
    conn.execute(
        f"INSERT INTO trials ({', '.join(old)}) VALUES ({', '.join('?' * len(old))})",
        tuple(old.values()),
    )
    conn.commit()
    conn.close()
    with ResultStore(db, readonly=True) as s:  # a report reads it as it is
        assert s.count() == 1
    with ResultStore(db) as s:
        assert s.done_keys("g") == {("adaptive", "can/d1/5mm", 4)}
        assert s.add(row(idx=5)) and not s.add(row(idx=4))
        assert {r[1] for r in s.conn.execute("PRAGMA table_info(trials)")} >= set(COLUMNS)
        assert s.conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION


def test_a_newer_schema_is_refused(tmp_path):
    db = tmp_path / "future.sqlite"
    ResultStore(db).close()
    conn = sqlite3.connect(db)
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.close()
    with pytest.raises(DatabaseError, match=f"schema {SCHEMA_VERSION + 1}, newer than"):
        ResultStore(db)


def test_a_schema_2_store_gains_the_node_column(tmp_path):
    """A store of schema 2 (before the trials' ``node``) keeps its trials and takes new rows with a
    node."""
    db = tmp_path / "v2.sqlite"
    conn = sqlite3.connect(db)
    conn.executescript(LEGACY_SCHEMA.replace("trial_json TEXT", "trial_json TEXT, t_cpu REAL"))
    old = row(idx=1)
    conn.execute(
        f"INSERT INTO trials ({', '.join(old)}) VALUES ({', '.join('?' * len(old))})",
        tuple(old.values()),
    )
    conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
    conn.execute("PRAGMA user_version = 2")
    conn.commit()
    conn.close()
    with ResultStore(db) as s:
        assert s.conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 3
        assert s.add({**row(idx=2), "node": "ab12"}) and not s.add(row(idx=1))
        nodes = {r["idx"]: r["node"] for r in s.rows()}
    assert nodes == {1: None, 2: "ab12"}


def corrupt_db(path):
    with ResultStore(path) as s:
        for i in range(300):
            s.add({**row(idx=i), "result_json": "x" * 500})
    assert path.stat().st_size > 8 * 4096 and not path.with_name(path.name + "-wal").exists()
    with open(path, "r+b") as f:  # three pages of the trials table
        f.seek(5 * 4096)
        f.write(bytes(range(256)) * 48)
    return path


def test_a_corrupt_page_is_reported_naming_the_file(tmp_path, capsys):
    db = corrupt_db(tmp_path / "damaged.sqlite")
    for argv in (
        ["report", str(db), "--out", str(tmp_path / "rep")],
        ["bench", "--grid", "quick", "--db", str(db)],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and "corrupt" in err and str(db) in err, err


# -- two runs on one database ----------------------------------------------------------


def fake_pool(seen: list, delay: float):
    """A stand-in for the process pool: every trial 'runs' for ``delay`` s and fails."""

    def run(todo, settings, workers, on_result, reuse, ray, log):
        for t in todo:
            seen.append(t.key)
            time.sleep(delay)
            on_result(runner.error_row(t, settings, "fake"))

    return run


def test_two_runs_on_one_database_share_the_trials(tmp_path, monkeypatch):
    grid = load_grid("quick")
    db = tmp_path / "shared.sqlite"
    ResultStore(db).close()
    seen = {"a": [], "b": []}
    logs = {"a": [], "b": []}
    pools = {"a": fake_pool(seen["a"], 0.02), "b": fake_pool(seen["b"], 0.02)}
    # each run's thread uses its own pool stand-in
    monkeypatch.setattr(runner, "_run_pool", lambda *a: pools[threading.current_thread().name](*a))
    summaries = {}

    def run(name):
        with ResultStore(db) as store:
            summaries[name] = runner.run_grid(
                grid, store, methods=["adaptive"], trials=6, workers=1, log=logs[name].append
            )

    a = threading.Thread(target=run, args=("a",), name="a")
    a.start()
    while not seen["a"]:  # a is running
        time.sleep(0.01)
    b = threading.Thread(target=run, args=("b",), name="b")
    b.start()
    a.join()
    b.join()
    total = grid.count_trials(["adaptive"], 6)
    assert len(seen["a"]) + len(seen["b"]) == total == 24
    assert not set(seen["a"]) & set(seen["b"]) and seen["b"], seen
    assert any("another egrasp bench run is using" in line for line in logs["b"]), logs["b"]
    assert summaries["a"].taken + summaries["b"].taken > 0
    with ResultStore(db) as s:
        assert s.count() == 24
        assert s.conn.execute("SELECT count(*) FROM claims").fetchone()[0] == 0  # both ended


def test_the_claims_of_a_killed_run_lapse(tmp_path, monkeypatch):
    grid = load_grid("quick")
    db = tmp_path / "killed.sqlite"
    gone = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    dead_pid = int(gone.stdout)
    with ResultStore(db) as s:  # a run that was kill -9'd holding every trial of one cell
        import socket

        s.conn.execute(
            "INSERT INTO runs VALUES ('dead', ?, ?, ?, ?)",
            (socket.gethostname(), dead_pid, time.time(), time.time()),
        )
        for t in itertools.islice(grid.iter_trials(["adaptive"], 2), 3):
            s.conn.execute(
                "INSERT INTO claims VALUES (?, ?, ?, ?, 'dead', ?)", (*t.key, time.time())
            )
    seen = []
    monkeypatch.setattr(runner, "_run_pool", fake_pool(seen, 0.0))
    logs = []
    with ResultStore(db) as s:
        summary = runner.run_grid(
            grid, s, methods=["adaptive"], trials=2, workers=1, log=logs.append
        )
    assert summary.ran == len(seen) == 8 and summary.taken == 0
    assert not any("another egrasp bench run" in line for line in logs)


def test_trials_are_planned_lazily(tmp_path, monkeypatch):
    import tracemalloc

    grid = load_grid("quick")
    seen = []
    monkeypatch.setattr(runner, "_run_pool", fake_pool(seen, 0.0))
    with ResultStore(tmp_path / "lazy.sqlite") as s:
        tracemalloc.start()
        summary = runner.run_grid(
            grid, s, trials=10**5, max_trials=1, workers=1, log=lambda _: None
        )
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert summary.ran == 1 and summary.total == 8 * 10**5
        assert peak < 20e6, f"{peak / 1e6:.0f} MB for one trial of 800000"
        summary = runner.run_grid(
            grid, s, trials=10**9, max_trials=2, workers=1, log=lambda _: None
        )
        assert summary.ran == 2 and summary.already == 1 and summary.total == 8 * 10**9
    assert len(seen) == 3
