"""The robot's models in a MultibodyPlant: the arm welded at its base pose, the
gripper on the flange, cameras on the flange (wrist) or in the world.

One builder for every plant that holds the robot: the simulated station
(:func:`~egrasp_drake.systems.station.add_station_models`, which adds the
supports and objects), the grasp validator's collision model
(:class:`~egrasp_drake.systems.validation.GraspValidator`) and the hardware
station's wrist-camera kinematics (:class:`~egrasp_drake.systems.hardware.ArmCameraPose`);
and :func:`model_frame_pose`, a frame's pose in one model file (a camera's
optical frame in its mount frame, a support's surface in its model frame).

It imports :mod:`.models` only, so the scenario, station and hardware modules
can all use it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from egrasp_drake.systems import models

__all__ = ["RobotCamera", "RobotInstances", "add_robot_models", "model_frame_pose"]


@dataclass(frozen=True)
class RobotCamera:
    """A camera body to weld: ``model`` (a key of ``models.CAMERAS``), its
    model-instance ``name`` (None: the model's), ``wrist`` (on the arm's flange,
    else in the world) and ``X_PM``, its mount frame's pose in that parent."""

    model: str
    X_PM: RigidTransform
    wrist: bool = True
    name: str | None = None


@dataclass
class RobotInstances:
    """The model instances :func:`add_robot_models` added (``cameras``: name -> instance)."""

    arm: ModelInstanceIndex
    gripper: ModelInstanceIndex
    cameras: dict = field(default_factory=dict)


def add_robot_models(
    plant: MultibodyPlant,
    arm: str,
    gripper: str,
    X_WB: RigidTransform,
    cameras: tuple[RobotCamera, ...] | list[RobotCamera] = (),
    *,
    arm_name: str | None = None,
    gripper_name: str | None = None,
    parser: Parser | None = None,
) -> RobotInstances:
    """Parses the arm (``models.ARMS`` key ``arm``) and welds its base frame at
    ``X_WB``, the gripper (``models.GRIPPERS`` key) on its flange, and the
    ``cameras``; ``plant`` is not finalized.  ``arm_name``/``gripper_name``
    name the model instances (default: the model names)."""
    if arm not in models.ARMS:
        raise ValueError(f"unknown arm {arm!r}; known: {sorted(models.ARMS)}")
    if gripper not in models.GRIPPERS:
        raise ValueError(f"unknown gripper {gripper!r}; known: {sorted(models.GRIPPERS)}")
    parser = parser or Parser(plant)
    arm_spec, gripper_spec = models.ARMS[arm], models.GRIPPERS[gripper]
    arm_inst = models.add_model(parser, arm, model_name=arm_name)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(arm_spec.base_frame, arm_inst), X_WB)
    flange = plant.GetFrameByName(arm_spec.flange_frame, arm_inst)
    gripper_inst = models.add_model(parser, gripper, model_name=gripper_name)
    plant.WeldFrames(flange, plant.GetFrameByName(gripper_spec.mount_frame, gripper_inst))
    cams = {}
    for cam in cameras:
        inst = models.add_model(parser, cam.model, model_name=cam.name)
        parent = flange if cam.wrist else plant.world_frame()
        plant.WeldFrames(
            parent, plant.GetFrameByName(models.CAMERAS[cam.model].mount_frame, inst), cam.X_PM
        )
        cams[cam.name or cam.model] = inst
    return RobotInstances(arm_inst, gripper_inst, cams)


def model_frame_pose(model: str, frame: str, relative_to: str | None = None) -> RigidTransform:
    """X_RF: the pose of ``frame`` in ``relative_to`` (default the model's body
    frame) of one model file, from its SDF (a plant of that model alone)."""
    plant = MultibodyPlant(0.0)
    inst = models.add_model(Parser(plant), model)
    X_BF = plant.GetFrameByName(frame, inst).GetFixedPoseInBodyFrame()
    if relative_to is None:
        return X_BF
    return plant.GetFrameByName(relative_to, inst).GetFixedPoseInBodyFrame().inverse() @ X_BF
