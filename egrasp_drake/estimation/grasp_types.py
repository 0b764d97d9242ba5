"""What the estimators return and what they are asked: :class:`Grasp` (one grasp and how it was
found), :class:`GraspGroup` (ranked grasps as arrays, graspnetAPI's model: one N x 17 array out,
``sort_by_score``, ``nms``), :class:`ApproachCone`, and when two hands are the same grasp."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace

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
    candidates: GraspGroup = field(default_factory=lambda: GraspGroup())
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
        """The 17-column graspnetAPI row (:meth:`GraspGroup.to_graspnet_array`)."""
        return GraspGroup.from_grasps([self]).to_graspnet_array(object_id)[0]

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


#: two candidates closer than this in position (m) and in angle (rad) are the same grasp
SAME_POSITION = 0.005
SAME_ANGLE = np.radians(5.0)


def same_grasp(T1: np.ndarray, T2: np.ndarray) -> bool:
    """True when two grasps are within 5 mm and 5 degrees (a parallel hand turned half a
    turn about its approach is the same hand)."""
    return bool(
        same_grasps(T1[None, :3, 3], T1[None, :3, :3], T2[None, :3, 3], T2[None, :3, :3])[0, 0]
    )


def same_grasps(p_a: np.ndarray, R_a: np.ndarray, p_b: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """(a, b): which hands (positions (a, 3), rotations (a, 3, 3)) are the same grasp
    (:func:`same_grasp`) as which of (b, 3), (b, 3, 3)."""
    if p_a.shape[0] == 0 or p_b.shape[0] == 0:
        return np.zeros((p_a.shape[0], p_b.shape[0]), dtype=bool)
    d = p_a[:, None, :] - p_b[None, :, :]
    near = np.einsum("abi,abi->ab", d, d) < SAME_POSITION**2
    # column by column: the trace of R_a^T R_b, and that of diag(-1, -1, 1) R_a^T R_b
    cols = np.einsum("aik,bik->abk", R_a, R_b)
    cos_direct = 0.5 * (cols.sum(axis=2) - 1.0)
    cos_flip = 0.5 * (cols[:, :, 2] - cols[:, :, 0] - cols[:, :, 1] - 1.0)
    return near & (np.maximum(cos_direct, cos_flip) > np.cos(SAME_ANGLE))


def _zeros(dtype=float):
    return lambda: np.zeros(0, dtype=dtype)


@dataclass
class GraspGroup:
    """Grasps as arrays over K of them, best first where a method ranked them (graspnetAPI's
    ``GraspGroup`` model): ``T_WG`` (K, 4, 4) and per-grasp ``width``, ``cost`` (lower is
    better), ``pitch``, ``yaw``, ``closing_axis``, ``depth_shift`` (K,), as in :class:`Grasp`;
    what they share: the target's ``ellipsoid``, the ``mode`` that found them and the
    ``gripper``.

    Indexing with an int gives a :class:`Grasp`, with a slice, an index array or a mask a
    ``GraspGroup``; iterating gives the :class:`Grasp` objects in order.
    """

    T_WG: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    width: np.ndarray = field(default_factory=_zeros())
    cost: np.ndarray = field(default_factory=_zeros())
    pitch: np.ndarray = field(default_factory=_zeros())
    yaw: np.ndarray = field(default_factory=_zeros())
    closing_axis: np.ndarray = field(default_factory=_zeros(int))
    depth_shift: np.ndarray = field(default_factory=_zeros())
    ellipsoid: Ellipsoid | None = None
    mode: str = "adaptive"
    gripper: GripperSpec | None = None

    #: the fields that hold one row per grasp (a subclass adds its own)
    ARRAY_FIELDS = ("T_WG", "width", "cost", "pitch", "yaw", "closing_axis", "depth_shift")

    def __post_init__(self):
        T = np.asarray(self.T_WG, dtype=float)
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise ValueError(f"GraspGroup.T_WG must be (K, 4, 4), got shape {T.shape}")
        self.T_WG = T
        for name in self.ARRAY_FIELDS[1:]:
            v = np.asarray(getattr(self, name))
            if v.shape[:1] != (T.shape[0],):
                raise ValueError(
                    f"GraspGroup.{name} must have one row per grasp ({T.shape[0]}), "
                    f"got shape {v.shape}"
                )
            setattr(self, name, v)

    @classmethod
    def from_grasps(cls, grasps: Sequence[Grasp]) -> GraspGroup:
        """The group of ``grasps`` (in their order); they share the first one's ellipsoid, mode
        and gripper."""
        if not grasps:
            return cls()
        first = grasps[0]
        return cls(
            T_WG=np.array([g.T_WG for g in grasps], dtype=float).reshape(-1, 4, 4),
            width=np.array([g.width for g in grasps], dtype=float),
            cost=np.array([g.cost for g in grasps], dtype=float),
            pitch=np.array([g.pitch for g in grasps], dtype=float),
            yaw=np.array([g.yaw for g in grasps], dtype=float),
            closing_axis=np.array([g.closing_axis for g in grasps], dtype=int),
            depth_shift=np.array([g.depth_shift for g in grasps], dtype=float),
            ellipsoid=first.ellipsoid,
            mode=first.mode,
            gripper=first.gripper,
        )

    def __len__(self) -> int:
        return int(self.T_WG.shape[0])

    def __getitem__(self, index) -> Grasp | GraspGroup:
        if isinstance(index, (int, np.integer)):
            i = int(index)
            if not -len(self) <= i < len(self):
                raise IndexError(f"grasp index {i} out of range for {len(self)} grasps")
            return Grasp(
                self.T_WG[i].copy(),
                float(self.width[i]),
                self.ellipsoid,
                float(self.pitch[i]),
                float(self.yaw[i]),
                float(self.cost[i]),
                closing_axis=int(self.closing_axis[i]),
                depth_shift=float(self.depth_shift[i]),
                mode=self.mode,
                gripper=self.gripper,
            )
        return self.take(index)

    def __iter__(self) -> Iterator[Grasp]:
        for i in range(len(self)):
            yield self[i]

    def take(self, index) -> GraspGroup:
        """The grasps at ``index`` (a slice, indices or a mask), every per-grasp field with them."""
        if isinstance(index, slice):
            rows = index
        else:
            rows = np.asarray(index)
            if rows.dtype != bool:
                rows = rows.astype(int).reshape(-1)
        return replace(self, **{name: getattr(self, name)[rows] for name in self.ARRAY_FIELDS})

    @property
    def score(self) -> np.ndarray:
        """(K,) 1 / (1 + cost), in (0, 1], higher is better (:attr:`Grasp.score`)."""
        return 1.0 / (1.0 + np.maximum(self.cost, 0.0))

    def sort_by_score(self, reverse: bool = False) -> GraspGroup:
        """The grasps by score, best first (``reverse``: worst first), ties in their order."""
        order = np.argsort(self.cost, kind="stable")
        return self.take(order[::-1] if reverse else order)

    def nms(self, translation: float = SAME_POSITION, rotation: float = SAME_ANGLE) -> GraspGroup:
        """Greedy non-maximum suppression in the current order: a grasp within ``translation``
        (m) and ``rotation`` (rad, a parallel hand's half-turn symmetry included) of one kept
        before it is dropped.  Sort first (:meth:`sort_by_score`) to keep the best of each."""
        p, R = self.T_WG[:, :3, 3], self.T_WG[:, :3, :3]
        d = p[:, None, :] - p[None, :, :]
        near = np.einsum("abi,abi->ab", d, d) < translation**2
        cols = np.einsum("aik,bik->abk", R, R)
        cos_direct = 0.5 * (cols.sum(axis=2) - 1.0)
        cos_flip = 0.5 * (cols[:, :, 2] - cols[:, :, 0] - cols[:, :, 1] - 1.0)
        same = near & (np.maximum(cos_direct, cos_flip) > np.cos(rotation))
        kept: list[int] = []
        for i in range(len(self)):
            if not same[i, kept].any():
                kept.append(i)
        return self.take(np.array(kept, dtype=int))

    def to_graspnet_array(self, object_id: int = -1) -> np.ndarray:
        """(K, 17) graspnetAPI rows ``[score, width, height, depth, R (9, row-major), t (3),
        object_id]``.

        graspnet's gripper frame has x = approach and y = closing, so ``R = [z_G, x_G, y_G]``;
        ``t`` is the origin of G and the fingertips lie ``depth`` beyond it along the approach
        (half a pad length); ``height`` is the pad width.
        """
        g = self.gripper or AG95
        K = len(self)
        R = self.T_WG[:, :3, [2, 0, 1]]
        return np.column_stack(
            (
                self.score,
                self.width,
                np.full(K, g.pad_width),
                np.full(K, g.tip_offset),
                R.reshape(K, 9),
                self.T_WG[:, :3, 3],
                np.full(K, float(object_id)),
            )
        )
