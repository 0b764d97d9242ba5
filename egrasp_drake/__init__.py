"""egrasp_drake: training-free ellipsoid grasp estimation with a Drake stack.

The top level exposes layer 1 (pure numpy/scipy/open3d; pydrake is imported
only when a ``RigidTransform`` is asked for).  The Drake systems live in
``egrasp_drake.systems`` and the applications in ``egrasp_drake.apps``.
"""

from egrasp_drake.estimation.ellipsoid import Ellipsoid, fit_ellipsoid
from egrasp_drake.estimation.errors import EgraspError, GraspEstimationError, PointCloudError
from egrasp_drake.estimation.grasp import GraspEstimator
from egrasp_drake.estimation.grasp_types import ApproachCone, Grasp
from egrasp_drake.estimation.gripper import (
    AG95,
    GRIPPERS,
    ROBOTIQ_2F85,
    ROBOTIQ_2F140,
    GripperSpec,
    gripper_by_name,
)
from egrasp_drake.estimation.hand import HandModel, Surroundings
from egrasp_drake.estimation.params import GraspEstimatorParams

__all__ = [
    "AG95",
    "ApproachCone",
    "EgraspError",
    "Ellipsoid",
    "GRIPPERS",
    "Grasp",
    "GraspEstimationError",
    "GraspEstimator",
    "GraspEstimatorParams",
    "GripperSpec",
    "HandModel",
    "PointCloudError",
    "ROBOTIQ_2F85",
    "ROBOTIQ_2F140",
    "Surroundings",
    "fit_ellipsoid",
    "gripper_by_name",
]
__version__ = "0.1.0"
