"""What a new user meets first: the headless demo (quiet about Meshcat, no
torch or Ray loaded, a frame ``egrasp estimate --rgbd`` reads), one success
criterion everywhere, and the trial keys of a benchmark database."""

from __future__ import annotations

import inspect
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from egrasp_drake.apps import success
from egrasp_drake.apps.bench.grid import Grid, load_grid
from egrasp_drake.apps.bench.store import trial_key, trial_lines
from egrasp_drake.apps.cli import main
from tests.apps.test_cli import _env

REPO = Path(__file__).resolve().parents[2]

DEMO_SCRIPT = """
import json, sys
from egrasp_drake.apps.cli import main
status = main(["demo", "--object", "can", "--seed", "0", "--out", sys.argv[1]])
loaded = sorted({m.split(".")[0] for m in sys.modules} & {"torch", "ray", "pytest"})
print(json.dumps({"status": status, "loaded": loaded}))
"""


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "out"
    done = subprocess.run(
        [sys.executable, "-c", DEMO_SCRIPT, str(out)],
        capture_output=True,
        text=True,
        env=_env(),
        stdin=subprocess.DEVNULL,
        timeout=600,
    )
    return out, done


def test_the_headless_demo_says_nothing_of_meshcat_and_loads_no_torch_or_ray(demo_run):
    out, done = demo_run
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result == {"status": 0, "loaded": []}, done.stdout + done.stderr
    assert "meshcat" not in (done.stdout + done.stderr).lower(), done.stdout + done.stderr
    assert "frame.npz" in done.stdout and (out / "recording.html").stat().st_size > 1000


def test_the_demo_writes_a_frame_that_estimate_rgbd_reads(demo_run, capsys):
    from egrasp_drake.estimation.rgbd import load_rgbd

    out, _ = demo_run
    frame = load_rgbd(out / "frame.npz")
    depth = frame.depth
    assert frame.shape == (480, 848) and np.all(np.isfinite(depth)) and depth.max() < 6.0
    # the gripper's finger in the lower right: nearer than the depth range, so no depth there
    assert np.mean(depth[350:, 600:] == 0) > 0.9 and np.mean(depth[:200] > 0) > 0.9
    summary = json.loads((out / "summary.json").read_text())
    assert "frame.npz" in summary["files"]
    status = main(["estimate", "--rgbd", str(out / "frame.npz"), "--prompt", "320,250", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert status == 0 and d["inputs"]["target_points"] > 300


def test_the_demo_picture_has_the_view_and_the_target_enlarged(demo_run):
    import matplotlib.image

    out, _ = demo_run
    picture = matplotlib.image.imread(out / "grasp.png")
    camera = matplotlib.image.imread(out / "camera.png")
    assert camera.shape[:2] == (480, 848)
    assert picture.shape[1] == 2 * 848 and picture.shape[0] > 480


# -- one success criterion -----------------------------------------------------------------
def test_one_success_criterion_for_the_demo_the_tests_and_the_grids():
    from egrasp_drake.apps.demo import run_demo
    from egrasp_drake.apps.pick import SUCCESS_HEIGHT, PickOptions, default_pick_params

    assert (
        success.SUCCESS_HEIGHT == 0.20 and success.LIFT_HEIGHT == 0.22
    )  # the paper's "lifted over 20 cm"
    assert SUCCESS_HEIGHT == success.SUCCESS_HEIGHT
    # the demo runs with run_pick's default options unless given others
    assert inspect.signature(run_demo).parameters["options"].default is None
    assert PickOptions().success_height == success.SUCCESS_HEIGHT  # run_pick's default options
    p = default_pick_params()
    assert (p.lift_height, p.lift_peak_acceleration, p.hold_time) == (
        success.LIFT_HEIGHT,
        success.LIFT_PEAK_ACCELERATION,
        success.HOLD_TIME,
    )
    for name in ("quick", "paper_table1", "paper_table1_clutter"):
        g = load_grid(name)
        assert (g.success_height, g.lift_height, g.lift_peak_acceleration, g.hold_time) == (
            success.SUCCESS_HEIGHT,
            success.LIFT_HEIGHT,
            success.LIFT_PEAK_ACCELERATION,
            success.HOLD_TIME,
        ), name
    assert inspect.signature(Grid).parameters["success_height"].default == success.SUCCESS_HEIGHT
    # ... and it is the one the README and the demo's help state
    readme = (REPO / "README.md").read_text()
    assert (
        "at least\n0.20 m up after the 0.22 m lift" in readme
        or "at least 0.20 m up after the 0.22 m lift" in readme
    )
    assert success.describe() in " ".join(_demo_help().split())


def _demo_help() -> str:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        main(["demo", "--help"])
    return buf.getvalue()


def test_the_pick_lifts_far_enough_for_the_criterion_and_judges_by_it():
    # by default the arm lifts 0.22 m, so a held can ends over 0.20 m up (with the old 0.20 m lift
    # it ended 0.197 m up, under the paper's 20 cm); the height asked for is the one judged
    from egrasp_drake.apps.pick import PickOptions, TrialSetup, run_pick

    r = run_pick("tabletop", "can", TrialSetup(seed=0), PickOptions(success_height=0.30))
    assert r.outcome == "execution" and "needs 0.3 m" in r.reason
    assert success.SUCCESS_HEIGHT <= r.lifted_height < success.LIFT_HEIGHT + 0.01


# -- trial keys -----------------------------------------------------------------------------------
ROWS = [
    {
        "grid": "quick",
        "method": "adaptive",
        "cell": "can/d2/5mm",
        "idx": 0,
        "outcome": "success",
        "lifted_height": 0.216,
        "reason": "",
    },
    {
        "grid": "quick",
        "method": "paper",
        "cell": "apple/d2/15mm",
        "idx": 1,
        "outcome": "no_valid_candidate",
        "lifted_height": None,
        "reason": "no valid candidate: #0: ...",
    },
]


def test_trial_lines_give_the_keys_replay_takes():
    lines = trial_lines(ROWS)
    assert lines[0].split() == ["key", "outcome", "lifted", "reason"]
    assert lines[1].split() == ["adaptive/can/d2/5mm/0", "success", "0.216"]
    assert lines[2].split()[:3] == ["paper/apple/d2/15mm/1", "no_valid_candidate", "-"]
    two_grids = trial_lines(ROWS + [{**ROWS[0], "grid": "paper_table1"}])
    assert two_grids[1].startswith("quick:adaptive/can/d2/5mm/0") and two_grids[3].startswith(
        "paper_table1:"
    )
    assert trial_key(ROWS[0]) == "adaptive/can/d2/5mm/0"


def test_report_trials_lists_a_database_by_keys_that_name_its_rows(tmp_path, capsys):
    from egrasp_drake.apps.bench.store import ResultStore

    db = tmp_path / "r.sqlite"
    assert (
        main(
            [
                "bench",
                "--grid",
                "quick",
                "--methods",
                "adaptive",
                "--trials",
                "1",
                "--max-new",
                "1",
                "--workers",
                "1",
                "--db",
                str(db),
                "--quiet",
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert main(["report", str(db), "--trials"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[0].startswith("key")
    key = lines[1].split()[0]
    store = ResultStore(db, readonly=True)
    try:
        assert store.row(key)["outcome"] == lines[1].split()[1]
    finally:
        store.close()
    assert main(["report", str(db), "--trials", "--grid", "nope"]) == 0
    assert "no trials" in capsys.readouterr().out
