"""``PickOptions(physics="fast")``: the free space kinematic once the objects are at rest,
no render engine after the last look, the lift and hold stepped only until the outcome is
settled; the contact phases simulated as in the reference, which stays the default.  A
grid chooses it with ``physics: fast`` or ``egrasp bench --physics fast`` (its fingerprint
changes)."""

from __future__ import annotations

import dataclasses

import pytest

from egrasp_drake.apps.bench import runner
from egrasp_drake.apps.bench.grid import GridError, load_grid
from egrasp_drake.apps.pick import PickOptions, run_pick


def _trial(cell: int, index: int = 0):
    grid = load_grid("paper_table1")
    settings = runner.TrialSettings.from_grid(grid)
    trial = grid.trial("adaptive", *grid.cells()[cell], index)
    setup, options = runner.trial_pick(trial, settings)
    return dict(scenario=runner.trial_scenario(settings, trial), obj=None, trial=setup), options


class _Steps:
    """The plant's steps per controller stage (the monitor also sees the ends of the fast
    mode's controller periods, which are not the plant's steps: the time step's grid)."""

    def __init__(self):
        self.steps = {}

    def __call__(self, pick, context):
        dt = pick.plant.time_step()
        if abs(context.get_time() / dt - round(context.get_time() / dt)) > 1e-6:
            return
        stage = pick.diagram.GetOutputPort("status").Eval(context).stage
        self.steps[stage] = self.steps.get(stage, 0) + 1


def test_a_fast_pick_ends_its_hold_once_settled_and_lifts_alike():
    kw, options = _trial(cell=9 * 7 + 1, index=1)  # glasses case, 0.6-0.8 m, 10 mm
    cache: dict = {}
    ref_steps, fast_steps = _Steps(), _Steps()
    ref = run_pick(**kw, options=options, cache=cache, monitor=ref_steps)
    fast = run_pick(
        **kw,
        options=dataclasses.replace(options, physics="fast"),
        cache=cache,
        monitor=fast_steps,
        details=True,
    )
    assert ref.outcome == fast.outcome == "success"
    assert abs(ref.lifted_height - fast.lifted_height) < 0.002
    # the same plan; the hold ended when the case was at rest in the grip, well before its end
    assert fast.stage_times["hold"] == pytest.approx(ref.stage_times["hold"], abs=0.03)
    assert fast.stage_times["hold"] < fast.stage_times["settled"] < fast.stage_times["end"] - 0.3
    assert fast_steps.steps["hold"] < ref_steps.steps["hold"] - 60
    # the approach simulated only until the case came to rest, then skipped
    assert fast_steps.steps.get("approach", 0) < ref_steps.steps["approach"] - 20
    for stage in ("descend", "close", "lift"):  # simulated alike
        assert abs(ref_steps.steps[stage] - fast_steps.steps[stage]) <= 1, stage
    # nothing renders after the last look: the trial's context holds no render engine, the
    # diagram (reused by the next trial) keeps its own
    d = fast.details
    scene_graph = d.pick.station.GetSubsystemByName("scene_graph")
    name = d.pick.scenario.cameras[0].config.renderer_name
    assert not scene_graph.HasRenderer(scene_graph.GetMyContextFromRoot(d.context), name)
    assert scene_graph.HasRenderer(name)


def test_a_missed_grasp_is_settled_in_the_lift_or_hold_and_judged_alike():
    kw, options = _trial(cell=9 * 5 + 1)  # gamepad, 0.6-0.8 m, 10 mm: the pads pinch nothing
    cache: dict = {}
    ref = run_pick(**kw, options=options, cache=cache)
    fast = run_pick(**kw, options=dataclasses.replace(options, physics="fast"), cache=cache)
    assert ref.outcome == fast.outcome == "execution"
    assert abs(ref.lifted_height - fast.lifted_height) < 0.002
    assert fast.stage_times["settled"] < fast.stage_times["end"] - 0.3


def test_physics_is_checked_and_kept_out_of_the_reference_fingerprint(tmp_path):
    with pytest.raises(ValueError, match="physics must be one of reference, fast, got 'warp'"):
        PickOptions(physics="warp")
    ref = load_grid("paper_table1")
    fast = dataclasses.replace(ref, physics="fast")
    assert ref.physics == "reference" and "physics" not in ref.spec()
    assert fast.spec()["physics"] == "fast" and fast.fingerprint() != ref.fingerprint()
    settings = runner.TrialSettings.from_grid(fast)
    trial = fast.trial("adaptive", *fast.cells()[0], 0)
    assert runner.trial_pick(trial, settings)[1].physics == "fast"
    bad = tmp_path / "bad.yaml"
    text = open(ref.source).read().replace("seed: 0", "seed: 0\nphysics: warp")
    bad.write_text(text.replace("scenario: ../tabletop.yaml", f"scenario: {ref.scenario}"))
    with pytest.raises(GridError, match="key 'physics': must be one of reference, fast"):
        load_grid(str(bad))
