"""``run_pick(free_space="kinematic")``: the arm's moves through free space are
not simulated (the arm and fingers are put at the move's goal, at rest), the
rest of the pick is; the reference (``"simulated"``) stays the default.  A
benchmark grid chooses it with ``free_space: kinematic`` (its fingerprint
changes; a grid without the key keeps its own)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from egrasp_drake.apps.bench import runner
from egrasp_drake.apps.bench.grid import GridError, load_grid
from egrasp_drake.apps.pick import run_pick


def _trial(grid_name: str, cell: int, index: int = 0):
    grid = load_grid(grid_name)
    settings = runner.TrialSettings.from_grid(grid)
    trial = grid.trial("adaptive", *grid.cells()[cell], index)
    setup, options = runner.trial_pick(trial, settings)
    return settings, dict(
        scenario=runner.trial_scenario(settings, trial),
        obj=None,
        trial=setup,
        options=dataclasses.replace(options, look_at=True, free_space="simulated"),
    )


class _Steps:
    """Per controller stage: the simulator's steps, and the arm's joints at the first step of
    ``descend``."""

    def __init__(self):
        self.steps = {}
        self.q_descend = None

    def __call__(self, pick, context):
        stage = pick.diagram.GetOutputPort("status").Eval(context).stage
        self.steps[stage] = self.steps.get(stage, 0) + 1
        if stage == "descend" and self.q_descend is None:
            pc = pick.plant.GetMyContextFromRoot(context)
            self.q_descend = pick.plant.GetPositions(
                pc, pick.plant.GetModelInstanceByName(pick.scenario.arm.name)
            )


def test_a_kinematic_approach_skips_the_free_space_and_picks_alike():
    # can, 0.6-0.8 m, 5 mm; index 1: one view.  (Index 0's can is cut by the fingers in the
    # first view and looked at again; the simulated move's tracking error changes that view a
    # little, and with it the standing can's grasp, whose yaw no variance decides.)
    _, kw = _trial("paper_table1", cell=9 * 4, index=1)
    cache: dict = {}
    ref_steps, kin_steps = _Steps(), _Steps()
    ref = run_pick(**kw, cache=cache, monitor=ref_steps)
    kw["options"] = dataclasses.replace(kw["options"], free_space="kinematic")
    kin = run_pick(**kw, cache=cache, monitor=kin_steps)
    assert ref.outcome == kin.outcome == "success"
    assert abs(ref.lifted_height - kin.lifted_height) < 0.005
    # (kinematic: the steps to the next controller update on either side of the jump, 0.03 + 0.02 s
    # at most)
    assert ref_steps.steps["approach"] > 100 and kin_steps.steps.get("approach", 0) <= 11
    for stage in ("descend", "close", "lift", "hold"):  # simulated alike
        assert abs(ref_steps.steps[stage] - kin_steps.steps[stage]) <= 1, stage
    # the descent starts from the validated pregrasp, at rest, in both (the reference within its
    # tracking error)
    assert np.max(np.abs(kin_steps.q_descend - ref_steps.q_descend)) < 0.01
    assert ref.stage_times["descend"] == pytest.approx(kin.stage_times["descend"])


def test_free_space_is_checked_and_kept_out_of_the_reference_fingerprint(tmp_path):
    _, kw = _trial("quick", cell=0)
    with pytest.raises(
        ValueError, match="free_space must be one of simulated, kinematic, got 'teleport'"
    ):
        # (the options refuse it, before any diagram is built)
        run_pick(
            kw["scenario"],
            None,
            kw["trial"],
            dataclasses.replace(kw["options"], free_space="teleport"),
        )
    ref = load_grid("paper_table1")
    kin = load_grid("paper_table1_kinematic")
    assert ref.free_space == "simulated" and kin.free_space == "kinematic"
    assert "free_space" not in ref.spec() and kin.spec()["free_space"] == "kinematic"
    assert runner.TrialSettings.from_grid(kin).free_space == "kinematic"
    bad = tmp_path / "bad.yaml"
    text = (ref.source and open(ref.source).read()).replace(
        "seed: 0", "seed: 0\nfree_space: teleport"
    )
    bad.write_text(text.replace("scenario: ../tabletop.yaml", f"scenario: {ref.scenario}"))
    with pytest.raises(GridError, match="key 'free_space': must be one of simulated, kinematic"):
        load_grid(str(bad))
