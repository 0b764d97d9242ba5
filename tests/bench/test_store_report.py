"""The store (unique keys, duplicates, read-only and locked databases, the
pending file) and the report's statistics, on synthetic rows (no simulation)."""

from __future__ import annotations

import itertools
import math
import sqlite3

import pytest

from egrasp_drake.apps.bench.report import tgsr_table, wilson, write_report
from egrasp_drake.apps.bench.store import DatabaseError, ResultStore


def row(method="adaptive", obj="can", b="d1", noise=0.005, idx=0, outcome="success"):
    return {
        "grid": "g",
        "method": method,
        "cell": f"{obj}/{b}/{1e3 * noise:g}mm",
        "idx": idx,
        "object": obj,
        "bin": b,
        "bin_min": 0.6,
        "bin_max": 0.8,
        "noise": noise,
        "placement_seed": 1,
        "noise_seed": 2,
        "outcome": outcome,
        "success": int(outcome == "success"),
        "failure_stage": "" if outcome == "success" else outcome,
        "reason": "",
        "lifted_height": 0.21,
        "t_estimation": 0.004,
        "code_version": "test",
        "finished_at": 0.0,
        "trial_json": "{}",
    }


def test_wilson_known_values():
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    assert wilson(0, 5)[0] == 0.0 and wilson(5, 5)[1] == 1.0
    # exactly at every n (in floating point 14/14 gave an upper bound 1 ulp below the rate,
    # and the report's plot refused the negative error bar)
    for n in range(1, 200):
        assert wilson(n, n)[1] == 1.0 and wilson(0, n)[0] == 0.0
        lo, hi = wilson(n // 3, n)
        assert lo <= (n // 3) / n <= hi


def test_paired_difference_agrees_with_the_large_sample_interval_and_is_symmetric():
    from egrasp_drake.apps.bench.report import paired_difference

    d, lo, hi = paired_difference(
        1000, 300, 350, 8350
    )  # n = 10,000: as the Wald interval of (c - b) / n
    se = math.sqrt((300 + 350) - 50**2 / 10_000) / 10_000
    assert d == pytest.approx(0.005) and lo == pytest.approx(d - 1.96 * se, abs=2e-5)
    assert hi == pytest.approx(d + 1.96 * se, abs=2e-5)
    assert paired_difference(1000, 350, 300, 8350) == pytest.approx((-d, -hi, -lo))
    d0, lo0, hi0 = paired_difference(400, 0, 0, 100)  # no flip: 0, within a narrow interval
    assert d0 == 0 and -0.01 < lo0 < 0 < hi0 < 0.01 and lo0 == pytest.approx(-hi0)
    d1, lo1, hi1 = paired_difference(12, 5, 2, 21)  # a small sample: wide, and it holds d
    assert d1 == pytest.approx(-3 / 40) and lo1 < d1 < hi1 and hi1 - lo1 > 0.2


def test_unique_key_ignores_duplicates(tmp_path):
    with ResultStore(tmp_path / "r.sqlite") as s:
        assert s.add(row(idx=0)) is True
        assert s.add(row(idx=0, outcome="slip")) is False  # same (grid, method, cell, index)
        assert s.add(row(idx=1)) is True
        assert s.done_keys("g") == {("adaptive", "can/d1/5mm", 0), ("adaptive", "can/d1/5mm", 1)}
        assert s.conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert s.row("adaptive/can/d1/5mm/1")["idx"] == 1 and s.row("1")["outcome"] == "success"
        with pytest.raises(DatabaseError, match="no trial"):
            s.row("adaptive/can/d1/5mm/9")


def test_grid_with_other_settings_is_refused(tmp_path):
    with ResultStore(tmp_path / "r.sqlite") as s:
        s.register_grid("g", "aaaa", {})
        s.register_grid("g", "aaaa", {})
        with pytest.raises(DatabaseError, match="different settings"):
            s.register_grid("g", "bbbb", {})


def test_read_only_database_is_refused_and_untouched(tmp_path):
    db = tmp_path / "r.sqlite"
    with ResultStore(db) as s:
        s.add(row(idx=0))
    db.chmod(0o444)
    with pytest.raises(DatabaseError, match="read-only"):
        ResultStore(db)
    with ResultStore(db, readonly=True) as s:
        assert s.count() == 1


def test_locked_database_is_refused_then_pending_rows_are_kept(tmp_path):
    db = tmp_path / "r.sqlite"
    with ResultStore(db) as s:
        s.add(row(idx=0))
    other = sqlite3.connect(db, isolation_level=None)
    other.execute("BEGIN EXCLUSIVE")
    with pytest.raises(DatabaseError, match="write lock"):
        ResultStore(db, busy_timeout=0.2)
    other.execute("ROLLBACK")
    # locked while a run is going: the finished row goes to the pending file
    s = ResultStore(db, busy_timeout=0.2)
    other.execute("BEGIN EXCLUSIVE")
    with pytest.raises(DatabaseError, match="pending"):
        s.add(row(idx=1))
    s.save_pending([row(idx=2)])
    s.close()
    other.execute("ROLLBACK")
    other.close()
    assert (tmp_path / "r.sqlite.pending.jsonl").exists()
    with ResultStore(db) as s:  # the next run takes them first
        assert s.count() == 3
    assert not (tmp_path / "r.sqlite.pending.jsonl").exists()


def test_report_counts_match_rows(tmp_path):
    db = tmp_path / "r.sqlite"
    outcomes = ["success", "success", "slip", "no_valid_candidate", "success", "execution"]
    with ResultStore(db) as s:
        for i, o in enumerate(outcomes):
            s.add(row(idx=i, outcome=o, b="d1" if i % 2 else "d2"))
            s.add(row(method="paper", idx=i, outcome="success" if i % 3 else "error"))
        rows = s.rows()
    t = tgsr_table(rows)
    assert (t[("g", "adaptive", None, None, None)].k, t[("g", "adaptive", None, None, None)].n) == (
        3,
        6,
    )
    assert t[("g", "paper", 0.005, "can", "d1")].k == 4
    files = write_report(db, tmp_path / "rep")
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "3/6" in md and "4/6" in md and "paper's Gazebo results" in md and "85.6" in md
    assert {f.name for f in files} >= {
        "report.md",
        "tgsr.csv",
        "failures.csv",
        "tgsr_by_object.png",
        "estimation_time.png",
    }
    import csv

    with open(tmp_path / "rep" / "tgsr.csv") as f:
        all_rows = [
            r
            for r in csv.DictReader(f)
            if r["object"] == "all" and r["bin"] == "all" and r["noise_mm"] == "all"
        ]
    assert {(r["method"], r["successes"], r["trials"]) for r in all_rows} == {
        ("adaptive", "3", "6"),
        ("paper", "4", "6"),
    }
    with open(tmp_path / "rep" / "failures.csv") as f:
        fails = list(csv.DictReader(f))
    assert sum(int(r["trials"]) for r in fails) == 12
    assert sum(int(r["slip"]) for r in fails) == 1 and sum(int(r["error"]) for r in fails) == 2


def test_database_locked_mid_run_keeps_every_finished_trial(tmp_path, monkeypatch):
    """run_grid: when the database locks part-way, that row and every later
    finished one go to the pending file; the next run stores them all."""
    from egrasp_drake.apps.bench import runner
    from egrasp_drake.apps.bench.grid import load_grid

    grid = load_grid("quick")
    db = tmp_path / "r.sqlite"
    other = sqlite3.connect(db, isolation_level=None)
    seen = []

    def fake_pool(todo, settings, workers, on_result, reuse, ray, log):
        for i, t in enumerate(
            list(itertools.islice(todo, 5))
        ):  # (taking a trial claims it: before the lock)
            if i == 2:
                other.execute("BEGIN EXCLUSIVE")  # another program takes the lock
            seen.append(t.key)
            try:
                on_result(runner.error_row(t, settings, "fake"))
            except DatabaseError:
                pass  # (the real runners stop here; keep going to check later rows are kept too)

    monkeypatch.setattr(runner, "_run_pool", fake_pool)
    store = ResultStore(db, busy_timeout=0.2)
    runner.run_grid(grid, store, methods=["adaptive"], workers=1)
    store.close()
    other.execute("ROLLBACK")
    other.close()
    with ResultStore(db) as s:
        keys = {(r["grid"], r["method"], r["cell"], r["idx"]) for r in s.rows()}
    assert keys == set(seen) and len(seen) == 5


def test_table2_grids_are_reported_in_the_papers_table2_layout(tmp_path):
    from egrasp_drake.apps.bench.grid import load_grid

    grid = load_grid("paper_table2")
    assert list(grid.objects) == ["box", "bottle", "glasses_case", "scissors", "pen", "tape"]
    db = tmp_path / "t2.sqlite"
    with ResultStore(db) as s:
        for i in range(4):
            r = row(obj="scissors", b="reach", idx=i, outcome="success" if i < 3 else "execution")
            r["grid"] = "paper_table2"
            s.add(r)
    write_report(db, tmp_path / "rep")
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "Beside the paper's Table 2" in md and "Beside the paper's Table 1" not in md
    line = next(x for x in md.splitlines() if x.startswith("| ours: `adaptive`"))
    assert (
        line.split(" | ")[4].startswith("75.0") and "3/4" in line
    )  # our scissors (4th column): 3 of 4
    assert "| paper (real): GPD | 50 % | 45 % | 45 % | 50 % | 30 % | 55 % | 45.8 % |" in md
