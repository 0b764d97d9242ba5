"""Judge grasps on the exact geometry of a :class:`~egrasp_drake.estimation.truth.TruthScene`.

The judge is independent of the estimator: it builds its own hand (two
fingers at least ``min_finger_thickness`` x ``min_pad_width`` in size, as long
as the gripper's, and its housing) and asks Drake's SceneGraph for the signed
distance between every hand box and every exact solid (target, neighbours,
and the support as a thick slab).  A grasp, opened to its returned width, is
*acceptable* when

* no hand box penetrates the support, a neighbour or the target by more than
  ``tolerance`` (0.25 mm), and
* a closing line of the pads (between them, along their centre line, at some
  depth within them) passes through the target: the fingers close across it.

:meth:`GraspJudge.witness` searches for an acceptable grasp on the truth
(approaches within 50 degrees of the support's normal, closing directions
every 15 degrees, centres on every solid of the target and along it, the
deepest free depth): a scene is *feasible* when it finds one.  That is a
lower bound of feasibility: a grasp outside its grid is not looked for.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import (
    Box,
    Cylinder,
    Ellipsoid,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    ProximityProperties,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix

from egrasp_drake.estimation.frames import make_transform
from egrasp_drake.estimation.grasp import view_argument
from egrasp_drake.estimation.gripper import GripperSpec
from egrasp_drake.estimation.truth import Solid, TruthScene

__all__ = ["GraspJudge", "Verdict"]


@dataclass
class Verdict:
    """What the judge found of one grasp: ``ok``, the first ``reason`` it failed, the
    deepest penetration (m) of each hand part into each thing it hit, and whether
    the hand entered the support."""

    ok: bool
    reason: str = ""
    depths: dict = field(default_factory=dict)
    support_hit: bool = False
    misses: bool = False


def _shape(solid: Solid):
    s = solid.size
    if solid.kind == "box":
        return Box(*s)
    if solid.kind == "cylinder":
        return Cylinder(s[0], s[1])
    return Ellipsoid(*s)


def _rigid(T: np.ndarray) -> RigidTransform:
    return RigidTransform(RotationMatrix.ProjectToRotationMatrix(T[:3, :3]), T[:3, 3])


class GraspJudge:
    """The exact geometry of one scene in a SceneGraph, and a hand to test in it."""

    def __init__(
        self,
        scene: TruthScene,
        gripper: GripperSpec,
        min_finger_thickness: float = 0.008,
        min_pad_width: float = 0.024,
        tolerance: float = 2.5e-4,
    ):
        self.scene, self.gripper, self.tolerance = scene, gripper, tolerance
        self.finger = np.array(
            [
                max(gripper.finger_thickness, min_finger_thickness),
                max(gripper.pad_width, min_pad_width),
                gripper.finger_length,
            ]
        )
        sg = SceneGraph()
        self._sg = sg
        src = sg.RegisterSource("judge")
        self._src = src
        self._owner: dict = {}

        def anchor(shape, T, name):
            inst = GeometryInstance(_rigid(T), shape, f"{name} {len(self._owner)}")
            inst.set_proximity_properties(ProximityProperties())
            self._owner[sg.RegisterAnchoredGeometry(src, inst)] = name

        for s in scene.target:
            anchor(_shape(s), s.X, "target")
        for i, obj in enumerate(scene.neighbours):
            for s in obj:
                anchor(_shape(s), s.X, f"neighbour {i}")
        # the support as a 2 m x 2 m x 0.4 m slab whose top is the plane
        n = scene.support.normal
        helper = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
        u = np.cross(n, helper)
        u /= np.linalg.norm(u)
        R = np.column_stack((u, np.cross(n, u), n))
        anchor(Box(2.0, 2.0, 0.4), make_transform(R, scene.support.point - 0.2 * n), "support")
        self._frames = {}
        for part in ("finger_left", "finger_right", "housing"):
            f = sg.RegisterFrame(src, GeometryFrame(part))
            self._frames[part] = f
        g = gripper
        self._part_size = {
            "finger_left": self.finger,
            "finger_right": self.finger,
            "housing": np.array(g.housing, dtype=float),
        }
        self._part_of = {}
        for part, f in self._frames.items():
            inst = GeometryInstance(RigidTransform(), Box(*self._part_size[part]), part)
            inst.set_proximity_properties(ProximityProperties())
            self._part_of[sg.RegisterGeometry(src, f, inst)] = part
        self._context = sg.CreateDefaultContext()
        self._inspector = None

    def part_poses(self, T_WG: np.ndarray, opening: float) -> dict:
        """X_W(part) of the finger and housing boxes' centres for a grasp opened to ``opening``."""
        g = self.gripper
        tip = g.tip_offset
        fx = 0.5 * opening + 0.5 * self.finger[0]
        fz = tip - 0.5 * g.finger_length
        hz = tip - g.finger_length - 0.5 * g.housing[2]
        local = {
            "finger_left": (-fx, 0.0, fz),
            "finger_right": (fx, 0.0, fz),
            "housing": (0.0, 0.0, hz),
        }
        return {k: T_WG @ make_transform(np.eye(3), np.array(v)) for k, v in local.items()}

    def penetrations(self, T_WG: np.ndarray, opening: float) -> dict:
        """{(hand part, thing): deepest penetration (m, > 0)} for the hand at ``T_WG``."""
        poses = FramePoseVector()
        for part, T in self.part_poses(T_WG, opening).items():
            poses.set_value(self._frames[part], _rigid(T))
        self._sg.get_source_pose_port(self._src).FixValue(self._context, poses)
        query = self._sg.get_query_output_port().Eval(self._context)
        out: dict = {}
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(0.0):
            a, b = pair.id_A, pair.id_B
            part = self._part_of.get(a) or self._part_of.get(b)
            thing = self._owner.get(b) if a in self._part_of else self._owner.get(a)
            if part is None or thing is None or pair.distance >= -self.tolerance:
                continue
            key = (part, thing)
            out[key] = max(out.get(key, 0.0), -pair.distance)
        return out

    def closes_across(self, T_WG: np.ndarray, opening: float, step: float = 5e-4) -> bool:
        """True when a closing line of the pads passes through the target: the segment between
        the pads at the pads' centre line (y_G = 0) and some depth along them (z_G within half
        a pad length of the origin, 1 mm steps)."""
        tip = self.gripper.tip_offset
        x = np.arange(-0.5 * opening, 0.5 * opening + 1e-12, step)
        z = np.arange(-tip, tip + 1e-12, 1e-3)
        X, Z = np.meshgrid(x, z)
        local = np.column_stack((X.ravel(), np.zeros(X.size), Z.ravel()))
        pts = local @ T_WG[:3, :3].T + T_WG[:3, 3]
        return bool(any(s.contains(pts).any() for s in self.scene.target))

    def judge(self, T_WG, opening: float) -> Verdict:
        """The verdict on a grasp at ``T_WG`` (4x4 or RigidTransform) opened to ``opening`` (m)."""
        T = np.asarray(T_WG.GetAsMatrix4() if hasattr(T_WG, "GetAsMatrix4") else T_WG, dtype=float)
        depths = self.penetrations(T, float(opening))
        support_hit = any(thing == "support" for _, thing in depths)
        misses = not self.closes_across(T, float(opening))
        if depths:
            (part, thing), d = max(depths.items(), key=lambda kv: kv[1])
            reason = f"{part} {1e3 * d:.1f} mm inside the {thing}"
        elif misses:
            reason = "the pads close beside the target"
        else:
            reason = ""
        return Verdict(not reason, reason, depths, support_hit, misses)

    # -- feasibility ------------------------------------------------------------------
    def _dense_target(self) -> np.ndarray:
        if not hasattr(self, "_dense"):
            from egrasp_drake.estimation.truth import sample_union

            self._dense = sample_union(
                self.scene.target, np.random.default_rng(0), density=400_000.0
            )
        return self._dense

    def witness(self, max_tilt_deg: float = 50.0):
        """An acceptable grasp on the truth, as (T_WG, opening), or None (see the module
        docstring)."""
        g = self.gripper
        n = self.scene.support.normal
        helper = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
        e1 = np.cross(n, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        approaches = [-n]
        for tilt in np.radians([25.0, max_tilt_deg]):
            for psi in np.radians(np.arange(0, 360, 45)):
                approaches.append(
                    -np.cos(tilt) * n + np.sin(tilt) * (np.cos(psi) * e1 + np.sin(psi) * e2)
                )
        dense = self._dense_target()
        centres = []
        for s in self.scene.target:
            c = s.X[:3, 3]
            centres.append(c)
            axis = s.X[:3, :3][:, int(np.argmax([s.extent_along(s.X[:3, k]) for k in range(3)]))]
            ext = s.extent_along(axis)
            centres += [c + 0.6 * ext * axis, c - 0.6 * ext * axis]
        tip, margin = g.tip_offset, g.width_margin
        for a in approaches:
            a = a / np.linalg.norm(a)
            ref = e1 - (e1 @ a) * a
            ref /= np.linalg.norm(ref)
            ref2 = np.cross(a, ref)
            for c in centres:
                for phi in np.radians(np.arange(0, 180, 15)):
                    x = np.cos(phi) * ref + np.sin(phi) * ref2
                    R = np.column_stack((x, np.cross(a, x), a))
                    rel = (dense - c) @ R
                    # deepest first: the hand's origin from 3 cm beyond c back to 10 cm before it
                    for s in np.arange(0.03, -0.10, -0.003):
                        band = (np.abs(rel[:, 1]) <= 0.5 * self.finger[1]) & (
                            np.abs(rel[:, 2] - s) <= tip
                        )
                        if not band.any():
                            continue
                        opening = 2 * np.abs(rel[band, 0]).max() + margin
                        if opening > g.max_opening:
                            continue
                        T = make_transform(R, c + s * a)
                        if self.judge(T, opening).ok:
                            return T, opening
        return None


@dataclass
class TruthRecord:
    """One scene's result: the scene's key and parameters, whether the truth has a grasp
    (``feasible``), whether the method's grasp is acceptable (``ok``), why not, and its time."""

    key: str
    kind: str
    view: str
    sigma: float
    setting: str
    seed: int
    feasible: bool
    ok: bool
    reason: str
    support_hit: bool
    time_ms: float
    grasp: object = None


def evaluate(
    method, scenes, gripper: GripperSpec, feasibility: bool = True, progress=None
) -> list[TruthRecord]:
    """Run ``method`` (anything with ``estimate(target, environment, X_WB)``) on each scene and
    judge its grasp on the truth.  A method that raises ``EgraspError`` returns no grasp (its
    message is the reason).  ``feasibility``: also search each scene for a witness."""
    import time

    from egrasp_drake.estimation.errors import EgraspError

    out = []
    for i, scene in enumerate(scenes):
        judge = GraspJudge(scene, gripper)
        feasible = judge.witness() is not None if feasibility else True
        t0 = time.perf_counter()
        try:
            # (a single view's camera: the ellipsoid estimator completes what it hides)
            view = {}
            if scene.camera is not None:
                view = view_argument(method, make_transform(np.eye(3), scene.camera))
            grasp = method.estimate(scene.target_cloud, scene.environment, scene.X_WB, **view)
            error = None
        except EgraspError as exc:
            grasp, error = None, str(exc)
        dt = 1e3 * (time.perf_counter() - t0)
        if grasp is None:
            verdict = Verdict(False, f"no grasp: {error}")
        else:
            verdict = judge.judge(grasp.T_WG, grasp.width)
        out.append(
            TruthRecord(
                scene.key,
                scene.kind,
                scene.view,
                scene.sigma,
                scene.setting,
                scene.seed,
                feasible,
                verdict.ok,
                verdict.reason,
                verdict.support_hit,
                dt,
                grasp,
            )
        )
        if progress is not None:
            progress(i + 1, out[-1])
    return out


def plot_verdict(
    scene: TruthScene,
    grasp,
    gripper: GripperSpec,
    path,
    title: str | None = None,
    verdict: Verdict | None = None,
):
    """A picture of one scene and one grasp: the exact solids (sampled, grey; neighbours
    brown), the target cloud the method saw (blue), the environment near it (light), and
    the hand's boxes at the returned opening (red where they penetrate, green where not),
    from two views.  Written to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from egrasp_drake.estimation.truth import sample_union

    judge = GraspJudge(scene, gripper)
    T = None if grasp is None else np.asarray(grasp.T_WG, dtype=float)
    if verdict is None and grasp is not None:
        verdict = judge.judge(T, grasp.width)
    rng = np.random.default_rng(0)
    solid = sample_union(scene.target, rng, density=60_000.0)
    nbrs = [sample_union(obj, rng, density=20_000.0) for obj in scene.neighbours]
    centre = solid.mean(axis=0)
    env = scene.environment[np.linalg.norm(scene.environment - centre, axis=1) < 0.15]
    fig = plt.figure(figsize=(11, 5.2))
    for i, (elev, azim) in enumerate(((25, -60), (75, 30))):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        ax.scatter(*env[::3].T, s=0.3, c="0.8")
        for p in nbrs:
            ax.scatter(*p[::2].T, s=0.5, c="tab:brown", alpha=0.4)
        ax.scatter(*solid.T, s=0.5, c="0.35", alpha=0.5)
        ax.scatter(*scene.target_cloud[::2].T, s=0.8, c="tab:blue", alpha=0.6)
        if T is not None:
            hit = {part for part, _ in verdict.depths} if verdict is not None else set()
            for part, X in judge.part_poses(T, grasp.width).items():
                size = judge._part_size[part]
                corners = (
                    np.array(
                        [
                            [sx, sy, sz]
                            for sx in (-0.5, 0.5)
                            for sy in (-0.5, 0.5)
                            for sz in (-0.5, 0.5)
                        ]
                    )
                    * size
                )
                Cw = corners @ X[:3, :3].T + X[:3, 3]
                colour = "tab:red" if part in hit else "tab:green"
                for a in range(8):
                    for b in range(a + 1, 8):
                        if bin(a ^ b).count("1") == 1:
                            ax.plot(*Cw[[a, b]].T, c=colour, lw=1.2)
            ax.quiver(*T[:3, 3], *(0.05 * T[:3, 2]), color="k")
        r = 0.12
        ax.set_xlim(centre[0] - r, centre[0] + r)
        ax.set_ylim(centre[1] - r, centre[1] + r)
        ax.set_zlim(centre[2] - r, centre[2] + r)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
    reason = "no grasp" if grasp is None else (verdict.reason or "acceptable")
    fig.suptitle(
        "\n".join(filter(None, [title or scene.key, scene.info.get("description", ""), reason])),
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
