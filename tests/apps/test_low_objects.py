"""A low object none of whose level closings of the whole fits (the gamepad: 68 mm of body
between grips 96 mm deep, at the 2F-85's 85 mm) is held by a part before any tilted closing of
the whole (``GraspEstimatorParams.low_tilted_last``): the tilted closing put one pad above the
gamepad, which then did not come up (Table 1 seed 12, 5 mm: 5 of 12 trials failed so; with
the parts first 12 of 12 were lifted, by a grip, top-down)."""

from __future__ import annotations

import dataclasses

import numpy as np

from egrasp_drake.apps.bench import runner
from egrasp_drake.apps.bench.grid import load_grid
from egrasp_drake.apps.pick import run_pick


def test_a_gamepad_is_lifted_by_a_level_grasp_where_a_tilted_one_failed():
    grid = dataclasses.replace(load_grid("paper_table1"), seed=12, objects=["gamepad"])
    grid = dataclasses.replace(grid, physics="fast")
    settings = runner.TrialSettings.from_grid(grid)
    # gamepad, 0.6-0.8 m, 5 mm: before, a tilted closing across the body (closing 18 deg out of
    # level, the approach 20 deg off vertical) and "the object came up 0.000 m"
    trial = grid.trial("adaptive", *grid.cells()[0], 1)
    setup, options = runner.trial_pick(trial, settings)
    r = run_pick(runner.trial_scenario(settings, trial), None, setup, options)
    assert r.outcome == "success", r.reason
    assert r.lifted_height >= 0.2
    T_OG = np.linalg.inv(r.X_WO_start) @ r.X_WG
    closing_O, approach_O = T_OG[:3, 0], T_OG[:3, 2]
    # level (both pads as low, within 3 deg of the support) and from above
    assert abs(closing_O[2]) < np.sin(np.radians(3.0)), closing_O
    assert approach_O[2] < -np.cos(np.radians(10.0)), approach_O
