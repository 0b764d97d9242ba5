"""PickController through its context, with fixed input values."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.framework import Context

from egrasp_drake.systems.grasp_systems import GraspOutcome
from egrasp_drake.systems.pick import PickController, PickParams
from tests.grasp_systems.conftest import HOME


def make(
    controller: PickController,
    outcome: GraspOutcome,
    validation,
    perception: str = "",
    opening: float = 0.085,
):
    ctx = controller.CreateDefaultContext()
    controller.GetInputPort("arm.position_measured").FixValue(ctx, HOME)
    controller.GetInputPort("gripper.state_measured").FixValue(ctx, [opening, 0.0])
    controller.GetInputPort("grasp").FixValue(ctx, outcome)
    controller.GetInputPort("validation").FixValue(ctx, validation)
    controller.GetInputPort("perception_status").FixValue(ctx, perception)
    return ctx


class Runner:
    """Runs the controller's own events (initialisation, periodic updates) in one simulator."""

    def __init__(self, controller: PickController, ctx: Context):
        from pydrake.systems.analysis import Simulator

        self.controller, self.ctx = controller, ctx
        self.sim = Simulator(controller, ctx)
        self.sim.Initialize()

    def to(self, t: float):
        self.sim.AdvanceTo(t)
        return self.controller.GetOutputPort("status").Eval(self.ctx)


def test_failures_before_motion_are_reported_and_the_arm_holds(validator, scene_and_grasp):
    scene, grasp, validation = scene_and_grasp
    c = PickController(6)
    for outcome, perception, stage in (
        (GraspOutcome(None, "object too wide"), "", "estimation"),
        (GraspOutcome(grasp), "empty view: no valid depth pixels", "perception"),
    ):
        ctx = make(c, outcome, validation, perception)
        status = Runner(c, ctx).to(0.2)
        assert status.stage == "failed" and status.failed_stage == stage
        assert status.reason in ("object too wide", "empty view: no valid depth pixels")
        np.testing.assert_allclose(c.GetOutputPort("arm.position").Eval(ctx), HOME)


def test_plan_realises_the_validated_joint_targets_and_the_lift_profile(validator, scene_and_grasp):
    scene, grasp, validation = scene_and_grasp
    p = PickParams()
    c = PickController(6, p, max_opening=0.085)
    ctx = make(c, GraspOutcome(grasp), validation)
    run = Runner(c, ctx)
    status = run.to(p.settle_time + p.period)
    assert status.stage == "approach", status.reason
    v = status.validation
    traj = status.arm_trajectory
    T = status.times
    np.testing.assert_allclose(traj.value(T["descend"])[:, 0], v.q_pregrasp, atol=1e-9)
    np.testing.assert_allclose(traj.value(T["close"])[:, 0], v.q_grasp, atol=1e-9)
    np.testing.assert_allclose(traj.value(T["hold"])[:, 0], v.q_lift, atol=1e-9)
    # speeds within the free-motion limit, and the lift's Cartesian acceleration ~ 4 m/s^2
    ts = np.linspace(T["approach"], T["descend"], 200)
    qd = np.array([traj.EvalDerivative(t, 1)[:, 0] for t in ts])
    assert np.abs(qd).max() <= 1.5 * p.max_joint_speed + 1e-6
    plant = validator.plant
    pc = plant.CreateDefaultContext()

    def p_WG(q):
        full = plant.GetPositions(pc)
        full[validator.arm_q_index] = q
        plant.SetPositions(pc, full)
        return validator.G.CalcPoseInWorld(pc).translation()

    ts = np.linspace(T["lift"], T["hold"], 201)
    z = np.array([p_WG(traj.value(t)[:, 0]) for t in ts])
    acc = np.linalg.norm(np.diff(z, 2, axis=0), axis=1) / (ts[1] - ts[0]) ** 2
    assert 3.5 <= acc.max() <= 4.5, acc.max()
    assert z[-1, 2] - z[0, 2] == pytest.approx(p.lift_height, abs=0.005)
    # the gripper opens to the planned width, then closes at the close stage
    run.to(T["descend"] + 0.05)
    assert c.GetOutputPort("gripper.position").Eval(ctx)[0] == pytest.approx(
        min(0.085, status.grasp.width)
    )
    run.to(T["close"] + 0.05)
    assert c.GetOutputPort("gripper.position").Eval(ctx)[0] == 0.0


def test_the_close_stage_waits_for_the_fingers_to_travel_the_opening(validator, scene_and_grasp):
    # a 2F-85 finger closes at 0.075 m/s: the pre-grasp opening takes opening / 0.15 s to close,
    # then the squeeze (close_time); without a finger speed the close stage is the squeeze alone
    scene, grasp, validation = scene_and_grasp
    p = PickParams()
    durations = {}
    for speed in (None, 0.075):
        c = PickController(6, p, max_opening=0.085, finger_speed=speed)
        status = Runner(c, make(c, GraspOutcome(grasp), validation)).to(p.settle_time + p.period)
        assert status.stage == "approach", status.reason
        durations[speed] = status.times["lift"] - status.times["close"]
    opening = min(0.085, status.grasp.width)
    assert durations[None] == pytest.approx(p.close_time)
    assert durations[0.075] == pytest.approx(p.close_time + 0.5 * opening / 0.075)
    with pytest.raises(ValueError, match="finger_speed must be a positive speed"):
        PickController(6, p, finger_speed=0.0)


def test_fingers_closing_on_nothing_is_an_execution_failure(validator, scene_and_grasp):
    scene, grasp, validation = scene_and_grasp
    c = PickController(6)
    ctx = make(c, GraspOutcome(grasp), validation, opening=0.0005)
    run = Runner(c, ctx)
    status = run.to(0.1)
    status = run.to(status.times["lift"] + 0.05)
    assert status.stage == "failed" and status.failed_stage == "execution"
    assert "closed on nothing" in status.reason
