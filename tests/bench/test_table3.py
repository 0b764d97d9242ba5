"""The paper's Table 3 as a clearing grid (sim/benchmarks/paper_table3.yaml):
a short grid of the same kind (3 targets, 1 attempt each, both experiments)
run through ``egrasp bench`` and ``egrasp report``, its attempts checked on
the simulated truth and the placement geometry; the grid file's errors."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest

from tests.bench.conftest import ROOT, bench_short_grid, db_rows, egrasp

SHORT = f"""
name: table3_short
scenario: {ROOT / "sim" / "table3.yaml"}
trials: 1
methods: [adaptive]
distances:
  - {{name: table, min: 0.5, max: 0.9}}
noise_mm: [5]
seed: 3
clearing:
  targets: 3
  attempts: 1
  experiments:
    - {{name: front}}
    - {{name: back, base_xyz: [1.4, 0, 0], base_yaw_deg: 180}}
"""


@pytest.fixture(scope="module")
def short_db(tmp_path_factory):
    return bench_short_grid(tmp_path_factory, "table3_short", SHORT)


def test_a_clearing_run_is_one_trial_whose_attempts_are_judged_on_the_plant(short_db):
    from egrasp_drake.apps.bench.grid import load_grid
    from egrasp_drake.systems.scenario import load_scenario, sample_placements

    grid, db = short_db
    rows = db_rows(db)
    assert sorted(r["cell"] for r in rows) == ["back/table/5mm", "front/table/5mm"]
    assert len({r["placement_seed"] for r in rows}) == 1  # both sides clear one arrangement
    g = load_grid(grid)
    sc = load_scenario(g.scenario)
    sc = dataclasses.replace(sc, objects=sc.objects[:3])  # (the run places its targets only)
    placed = sample_placements(sc, rows[0]["placement_seed"])
    names = ["bottle_1", "cup_1", "gamepad_1"]  # the scenario's first three objects
    bases = {"front": np.array([0.0, 0.0]), "back": np.array([1.4, 0.0])}
    for r in rows:
        res = json.loads(r["result_json"])
        assert res["targets"] == names and res["max_attempts"] == 1
        attempts = res["attempts"]
        # one attempt a target, each target once, numbered in order
        assert sorted(a["target"] for a in attempts) == names
        assert [a["number"] for a in attempts] == [1, 2, 3]
        assert all(a["attempt"] == 1 for a in attempts)
        # the first target: the object nearest to this experiment's arm base
        dist = {n: np.hypot(*(placed[n].translation()[:2] - bases[r["object"]])) for n in names}
        assert attempts[0]["target"] == min(dist, key=dist.get)
        assert attempts[0]["distance"] == pytest.approx(dist[attempts[0]["target"]], abs=2e-3)
        # success is the plant's: lifted over the grid's 0.20 m
        for a in attempts:
            assert (a["outcome"] == "success") == (a["lifted_height"] >= 0.20 and not a["reason"])
        ok = [a["target"] for a in attempts if a["outcome"] == "success"]
        assert res["cleared"] == ok and res["n_cleared"] == len(ok)
        assert r["success"] == int(len(ok) == 3)
        assert r["outcome"] == ("success" if len(ok) == 3 else "incomplete")
        assert r["t_cpu"] > 0
    # the arm base of the back experiment is where the grid puts it: its targets are nearer x=1.4
    back = json.loads(next(r for r in rows if r["object"] == "back")["result_json"])
    assert back["attempts"][0]["distance"] < 1.0


def test_the_report_shows_table_3_and_counts_every_attempt(short_db, tmp_path):
    grid, db = short_db
    r = egrasp("report", db, "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    md = (tmp_path / "report.md").read_text()
    assert "Beside the paper's Table 3" in md and "paper (real): GPD" in md
    rows = db_rows(db)
    with open(tmp_path / "clearing.csv") as f:
        table = {(x["method"], x["experiment"]): x for x in csv.DictReader(f)}
    with open(tmp_path / "attempts.csv") as f:
        attempts = list(csv.DictReader(f))
    assert len(attempts) == sum(len(json.loads(x["result_json"])["attempts"]) for x in rows)
    for x in rows:
        res = json.loads(x["result_json"])
        t = table[("adaptive", x["object"])]
        assert (int(t["targets"]), int(t["cleared"]), int(t["attempts"])) == (
            3,
            res["n_cleared"],
            res["n_attempts"],
        )
    total = table[("adaptive", "all")]
    assert int(total["cleared"]) == sum(json.loads(x["result_json"])["n_cleared"] for x in rows)
    assert int(total["targets"]) == 6
    # resuming: nothing left to run
    again = egrasp("bench", "--grid", grid, "--workers", 1, "--db", db, "--quiet")
    assert again.returncode == 0 and "nothing to run" in again.stderr


@pytest.mark.parametrize(
    "edit, message",
    [
        ("  attempts: 1\n", "  attempts: 0\n"),
        ("  targets: 3\n", "  targets: -1\n"),
        ("    - {name: front}\n", "    - {name: fr/ont}\n"),
        ("base_xyz: [1.4, 0, 0]", "base_xyz: [1.4, 0]"),
        ("trials: 1\n", "trials: 1\nobjects: [can]\n"),
    ],
)
def test_a_bad_clearing_grid_is_refused_naming_the_key(edit, message):
    from egrasp_drake.apps.bench.grid import GridError, grid_from_text

    text = SHORT.replace(edit, message)
    assert text != SHORT
    key = {
        "  attempts: 0\n": "clearing.attempts",
        "  targets: -1\n": "clearing.targets",
        "    - {name: fr/ont}\n": "clearing.experiments[0].name",
        "base_xyz: [1.4, 0]": "clearing.experiments[1].base_xyz",
        "trials: 1\nobjects: [can]\n": "objects",
    }[message]
    with pytest.raises(GridError, match=key.replace("[", r"\[").replace("]", r"\]")):
        grid_from_text(text, "short.yaml")


def test_the_paper_table3_grid_loads_with_its_cells():
    from egrasp_drake.apps.bench.grid import load_grid

    g = load_grid("paper_table3")
    assert g.objects == ["front", "back"] and g.clearing.targets == 20
    trials = g.all_trials(["adaptive", "antipodal"])
    assert sorted(t.trial_id for t in trials) == [
        "adaptive/back/table/5mm/0",
        "adaptive/front/table/5mm/0",
        "antipodal/back/table/5mm/0",
        "antipodal/front/table/5mm/0",
    ]
    assert len({t.placement_seed for t in trials}) == 1


def test_a_clearing_run_is_not_replayed_by_the_demo_but_says_how(short_db):
    _, db = short_db
    r = egrasp("demo", "--replay", db, "adaptive/front/table/5mm/0")
    assert r.returncode != 0
    assert "clearing run" in r.stderr and "benchmarks/clearing_pictures.py" in r.stderr


@pytest.mark.slow
def test_the_pictures_script_re_runs_a_stored_clearing_run_as_it_ran(short_db, tmp_path):
    import subprocess
    import sys

    _, db = short_db
    key = "adaptive/back/table/5mm/0"
    r = subprocess.run(
        [sys.executable, "benchmarks/clearing_pictures.py", db, key, "--out", tmp_path],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    stored = json.loads(
        next(x for x in db_rows(db) if x["cell"].startswith("back/"))["result_json"]
    )["attempts"]
    again = json.loads((tmp_path / "attempts.json").read_text())
    assert [(a["target"], a["outcome"]) for a in again] == [
        (a["target"], a["outcome"]) for a in stored
    ]
    for a in again:
        assert a["lifted_height"] == pytest.approx(
            stored[a["number"] - 1]["lifted_height"], abs=1e-6
        )
        assert (tmp_path / f"{a['number']:02d}_{a['target']}_{a['outcome']}" / "grasp.png").exists()
