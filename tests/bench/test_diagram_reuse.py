"""A worker reuses one pick diagram across the trials of an object; a trial's
outcome must not depend on which trials ran before it in that worker."""

from __future__ import annotations

import pytest

from egrasp_drake.apps.bench import runner
from egrasp_drake.apps.bench.grid import GRID_DIR, grid_from_dict


def test_reused_diagram_aims_the_camera_at_the_trials_own_bin():
    # d1 first, then d3: the second trial reuses the first one's diagram, whose
    # scenario holds the d1 annulus; the camera must look at d3's (a regression:
    # it looked at d1's, the can was out of view and the trial failed "perception")
    grid = grid_from_dict(
        {
            "name": "reuse",
            "scenario": "../tabletop.yaml",
            "trials": 1,
            "objects": ["can"],
            "distances": [
                {"name": "d1", "min": 0.6, "max": 0.8},
                {"name": "d3", "min": 1.0, "max": 1.2},
            ],
            "noise_mm": [5],
            "seed": 0,
        },
        base_dir=GRID_DIR,
    )
    settings = runner.TrialSettings.from_grid(grid)
    trials = grid.all_trials(["adaptive"])
    assert [t.bin.name for t in trials] == ["d1", "d3"]
    runner._DIAGRAMS.clear()
    reused = [runner.run_trial(t, settings, reuse=True) for t in trials]
    fresh = [runner.run_trial(t, settings, reuse=False) for t in trials]
    for r, f in zip(reused, fresh, strict=True):
        assert (r["outcome"], r["reason"]) == (f["outcome"], f["reason"]), r["cell"]
        assert r["lifted_height"] == pytest.approx(f["lifted_height"], abs=1e-6)
    # and the can was seen at d3 (the view, not luck, decided the stage)
    assert reused[1]["failure_stage"] != "perception", reused[1]["reason"]
