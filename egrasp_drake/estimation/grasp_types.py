"""What the estimator returns and what it is asked: :class:`Grasp` and :class:`ApproachCone`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from egrasp_drake.estimation.ellipsoid import Ellipsoid
from egrasp_drake.estimation.frames import to_rigid_transform
from egrasp_drake.estimation.gripper import AG95, GripperSpec


@dataclass(frozen=True)
class ApproachCone:
    """Approach directions (+z_G, in W) within ``half_angle`` of ``direction``."""

    direction: np.ndarray
    half_angle: float

    def __post_init__(self):
        d = np.asarray(self.direction, dtype=float)
        if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) < 1e-9:
            raise ValueError(
                f"ApproachCone direction must be a non-zero 3-vector, got {self.direction!r}"
            )
        if not 0 < self.half_angle <= np.pi:
            raise ValueError(
                f"ApproachCone half_angle must be in (0, pi] rad, got {self.half_angle!r}"
            )
        object.__setattr__(self, "direction", d / np.linalg.norm(d))

    @classmethod
    def from_above(cls, half_angle_deg: float = 60.0) -> ApproachCone:
        """Top-down grasps: the approach within ``half_angle_deg`` of -z_W."""
        return cls(np.array([0.0, 0.0, -1.0]), np.radians(half_angle_deg))

    def admits(self, approaches: np.ndarray) -> np.ndarray:
        return approaches @ self.direction >= np.cos(self.half_angle) - 1e-12


@dataclass
class Grasp:
    """A grasp: the pose of G in W and what it took to find it.

    ``X_WG`` is a pydrake RigidTransform; ``T_WG`` the same pose as a 4x4 array.
    ``pitch`` is the elevation of the approach below the base's horizontal
    (rad, positive: downwards); ``yaw`` the rotation about the closing axis from
    the initial pose (rad); ``cost`` the estimator's score, lower is better.
    ``width`` is the pre-grasp opening (m): how far apart the pads are on the
    approach, which clears the object with the gripper's ``width_margin``
    where the stroke allows; the hand model tested the hand at it.
    ``depth_shift`` is how far the hand backed off along -z_G from the centre
    it was placed on (the ellipsoid's, or a part's) to pass the hand model.
    """

    T_WG: np.ndarray
    width: float
    ellipsoid: Ellipsoid
    pitch: float
    yaw: float
    cost: float
    closing_axis: int = 2
    depth_shift: float = 0.0
    mode: str = "adaptive"
    candidates: list[Grasp] = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    gripper: GripperSpec | None = None

    @property
    def X_WG(self):
        return to_rigid_transform(self.T_WG)

    @property
    def position(self) -> np.ndarray:
        return self.T_WG[:3, 3].copy()

    @property
    def approach(self) -> np.ndarray:
        """+z_G in W."""
        return self.T_WG[:3, 2].copy()

    @property
    def closing(self) -> np.ndarray:
        """+x_G in W."""
        return self.T_WG[:3, 0].copy()

    @property
    def score(self) -> float:
        """1 / (1 + cost), in (0, 1], higher is better."""
        return float(1.0 / (1.0 + max(self.cost, 0.0)))

    def fingertip_positions(self) -> np.ndarray:
        """(2, 3): the pad centres at the grasp width, in W."""
        half = 0.5 * self.width
        return self.position + np.outer([-half, half], self.closing)

    def to_graspnet_array(self, object_id: int = -1) -> np.ndarray:
        """The 17-column graspnetAPI row
        ``[score, width, height, depth, R (9, row-major), t (3), object_id]``.

        graspnet's gripper frame has x = approach and y = closing, so
        ``R = [z_G, x_G, y_G]``; ``t`` is the origin of G and the fingertips lie
        ``depth`` beyond it along the approach (half a pad length); ``height``
        is the pad width.
        """
        g = self.gripper or AG95
        R = np.column_stack((self.T_WG[:3, 2], self.T_WG[:3, 0], self.T_WG[:3, 1]))
        return np.concatenate(
            (
                [self.score, self.width, g.pad_width, g.tip_offset],
                R.reshape(-1),
                self.T_WG[:3, 3],
                [float(object_id)],
            )
        )

    def to_dict(self) -> dict:
        return {
            "T_WG": self.T_WG.tolist(),
            "width": float(self.width),
            "pitch": float(self.pitch),
            "yaw": float(self.yaw),
            "cost": float(self.cost),
            "closing_axis": int(self.closing_axis),
            "depth_shift": float(self.depth_shift),
            "mode": self.mode,
            "ellipsoid": self.ellipsoid.to_dict(),
            "timings": {k: float(v) for k, v in self.timings.items()},
            "num_candidates": len(self.candidates),
        }
