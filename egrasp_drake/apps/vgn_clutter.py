"""Clutter removal by the VGN / GIGA protocol (ethz-asl/vgn,
``src/vgn/experiments/clutter_removal.py``; GIGA's ``scripts/sim_grasp_multiple.py``),
on this project's arm, gripper, objects and grasp methods.

One *round* (:func:`run_round`):

- a 30 cm workspace cube stands on the table (``VgnSettings.workspace_origin``, its
  corner); up to ``objects_per_round`` objects are drawn from the scenario's pool
  (without replacement; the others are parked far below the table);
- **packed** (:func:`place_packed`): each try draws an object, upright, yaw uniform,
  x, y uniform in ``packed_xy`` of the workspace; a placement whose footprint (the
  object's bounding box) touches a placed one is rejected and the object goes back in
  the pool; at most ``packed_tries`` tries in all (VGN's 12 for the scene), so a round
  may hold fewer objects: the count is logged (``placed``, ``tries``);
- **pile** (:func:`drop_pile`): each object dropped, with a uniformly random rotation,
  from ``drop_height`` above the table at x, y uniform in ``pile_xy`` of the workspace,
  into a box (walls around the workspace) and simulated ``drop_time`` until the next;
  then the box is removed (its collisions filtered out) and the pile settles for
  ``settle_time``;
- objects outside the workspace (origin outside the cube's footprint or fallen off the
  table) are then removed: ``placed`` is what remains (VGN's object count);
- each attempt observes with the scenario's fixed camera, once (no second look); the
  depth image gets the protocol's noise (:mod:`egrasp_drake.systems.depth_noise`);
- **the planner**: our methods grasp a named target, so the target is chosen from the
  label image of that view (the simulated segmenter): the remaining objects with at
  least ``min_visible_pixels`` visible pixels, most visible first; the first whose
  grasp the method finds and the validator accepts is executed.  If none (every one
  fails at ``perception``, ``estimation`` or ``no_valid_candidate``) the planner has
  returned no grasp and the round ends (``no_grasp``); with no object visible the cloud
  is empty and the round ends (``empty_cloud``);
- execution: the pick with the pregrasp ``pregrasp_distance`` back along the approach
  (a robot contact there fails the attempt: ``pregrasp_contact``), the move in, the
  close, the retreat of ``retreat_distance`` (vertical when the approach is more than
  60 degrees from straight down, else back along the approach:
  ``GraspValidatorParams.retreat = "vgn"``); success when the target came up at least
  the grid's ``success_height`` and is still between the fingers (judged on the plant);
- the grasped object is removed (parked), the next attempt's settling lets the rest come
  to rest; objects that leave the workspace are removed and count as not cleared;
- the round ends when no object is left (``cleared``), after ``max_failures``
  consecutive failed attempts (``failures``), or as above (``no_grasp``,
  ``empty_cloud``).

GSR = successes / attempts and DR = successes / objects placed, pooled over rounds
(:func:`vgn_rates`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from egrasp_drake.apps.bench.grid import VGN_HANDS, VgnSettings, derive_seed
from egrasp_drake.apps.clearing import (
    Attempt,
    make_attempt,
    moved_objects,
    park_pose,
    pick_on_table,
)
from egrasp_drake.apps.pick import PickOptions, TrialSetup, cached_pick
from egrasp_drake.systems import models
from egrasp_drake.systems.scenario import (
    ArmConfig,
    ObjectConfig,
    Scenario,
    footprint,
    footprints_overlap,
    support_surface_pose,
)

__all__ = [
    "NO_GRASP_STAGES",
    "RoundResult",
    "drop_pile",
    "end_reason",
    "hand_scenario",
    "pool_scenario",
    "in_workspace",
    "place_packed",
    "run_round",
    "vgn_rates",
]

#: Failed stages at which the planner returned no grasp for a target (nothing executed).
NO_GRASP_STAGES = ("perception", "estimation", "no_valid_candidate")


@dataclass
class RoundResult:
    """A round: the objects placed, the attempts, which were cleared and which left the
    workspace, and why it ended (``cleared``, ``failures``, ``no_grasp``, ``empty_cloud``)."""

    mode: str
    placed: list[str]
    models: dict
    tries: int  # placement tries (packed; pile: objects dropped)
    attempts: list[Attempt]
    cleared: list[str]
    left_workspace: list[str]
    end: str
    planner_skips: int  # targets the planner found no grasp for (nothing executed)
    t_cpu: float
    t_wall: float
    t_placement: float = 0.0

    @property
    def successes(self) -> int:
        return len(self.cleared)

    def to_dict(self) -> dict:
        return {
            "mode": self.mode,
            "placed": list(self.placed),
            "models": dict(self.models),
            "tries": self.tries,
            "n_placed": len(self.placed),
            "n_attempts": len(self.attempts),
            "n_cleared": self.successes,
            "cleared": list(self.cleared),
            "left_workspace": list(self.left_workspace),
            "end": self.end,
            "planner_skips": self.planner_skips,
            "stages": dict(
                sorted(
                    {
                        s: sum(a.outcome == s for a in self.attempts)
                        for s in {a.outcome for a in self.attempts}
                    }.items()
                )
            ),
            "t_cpu": self.t_cpu,
            "t_wall": self.t_wall,
            "t_placement": self.t_placement,
            "attempts": [dataclasses.asdict(a) for a in self.attempts],
        }


def vgn_rates(rounds: list[dict]) -> dict:
    """GSR and DR pooled over ``rounds`` (:meth:`RoundResult.to_dict` dicts): successes,
    attempts, placed, and the two rates (NaN without attempts / objects)."""
    k = sum(r["n_cleared"] for r in rounds)
    n = sum(r["n_attempts"] for r in rounds)
    placed = sum(r["n_placed"] for r in rounds)
    return dict(
        rounds=len(rounds),
        successes=k,
        attempts=n,
        placed=placed,
        gsr=k / n if n else float("nan"),
        dr=k / placed if placed else float("nan"),
    )


def end_reason(
    left: int, consecutive_failures: int, max_failures: int, visible: int, grasp_found: bool
) -> str:
    """Why the round ends now, or "" (it goes on): no object ``left`` (``cleared``),
    ``max_failures`` consecutive failures (``failures``), no object ``visible`` (the cloud is
    empty: ``empty_cloud``), the planner found no grasp (``no_grasp``).  The checks in that
    order; ``visible`` and ``grasp_found`` are those of the coming observation."""
    if left == 0:
        return "cleared"
    if consecutive_failures >= max_failures:
        return "failures"
    if visible == 0:
        return "empty_cloud"
    if not grasp_found:
        return "no_grasp"
    return ""


# ---------------------------------------------------------------------------
# placement


def _workspace_xy(ws: VgnSettings, u: np.ndarray) -> np.ndarray:
    return np.asarray(ws.workspace_origin[:2], float) + np.asarray(u, float)


def in_workspace(ws: VgnSettings, X_WO: RigidTransform, top: float = 0.0) -> bool:
    """Whether the object's origin is over the workspace's footprint and not fallen below
    the table top ``top`` (5 cm under it)."""
    p = X_WO.translation()
    o = np.asarray(ws.workspace_origin, float)
    s = ws.workspace_size
    return bool(o[0] <= p[0] <= o[0] + s and o[1] <= p[1] <= o[1] + s and p[2] > top - 0.05)


def footprints_touch(specs: dict):
    """A ``touches`` test for :func:`place_packed` on the objects' bounding-box footprints
    (``specs``: name -> ``models.ObjectModel``): stricter than their shapes."""

    def touches(name, X, placed: dict) -> bool:
        def foot(n, X_):
            R = X_.rotation().matrix()
            return footprint(specs[n], X_.translation()[:2], math.atan2(R[1, 0], R[0, 0]))

        return any(footprints_overlap(foot(name, X), foot(n, Y), 0.0) for n, Y in placed.items())

    return touches


def place_packed(
    pool: list[str],
    specs: dict,
    ws: VgnSettings,
    rng: np.random.Generator,
    touches,
    top: float = 0.0,
) -> tuple[dict, int, int]:
    """The packed scene (module docstring): poses of the objects placed (name ->
    RigidTransform, upright 2 mm above the table top ``top``), the tries made and the
    placements rejected because ``touches(name, X_WO, placed poses)`` (the collision
    shapes: :meth:`_DropScene.touches`; :func:`footprints_touch`).  ``specs``: name ->
    ``models.ObjectModel``."""
    lo, hi = ws.packed_xy
    free = list(pool)
    poses: dict = {}
    tries = rejected = 0
    while len(poses) < ws.objects_per_round and tries < ws.packed_tries and free:
        tries += 1
        name = free[int(rng.integers(len(free)))]
        xy = _workspace_xy(ws, rng.uniform(lo, hi, 2))
        yaw = float(rng.uniform(0.0, 2.0 * math.pi))
        X = RigidTransform(
            RotationMatrix.MakeZRotation(yaw),
            [xy[0], xy[1], top + specs[name].rest_height + 0.002],
        )
        if touches(name, X, poses):
            rejected += 1
            continue
        free.remove(name)
        poses[name] = X
    return poses, tries, rejected


def random_rotation(rng: np.random.Generator) -> RotationMatrix:
    """A rotation uniform over SO(3) (a normalised 4-d Gaussian quaternion)."""
    from pydrake.common.eigen_geometry import Quaternion

    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return RotationMatrix(Quaternion(q))


def pile_drops(
    pool: list[str], ws: VgnSettings, rng: np.random.Generator, top: float = 0.0
) -> dict:
    """The pile's drop poses, in drop order: ``objects_per_round`` objects of ``pool``
    (without replacement), each turned by :func:`random_rotation`, ``drop_height`` above
    the table top at x, y uniform in ``pile_xy`` of the workspace."""
    lo, hi = ws.pile_xy
    n = min(ws.objects_per_round, len(pool))
    names = [pool[i] for i in rng.choice(len(pool), size=n, replace=False)]
    out = {}
    for name in names:
        R = random_rotation(rng)
        xy = _workspace_xy(ws, rng.uniform(lo, hi, 2))
        out[name] = RigidTransform(R, [xy[0], xy[1], top + ws.drop_height])
    return out


class _DropScene:
    """A plant of the table, the pile's box (walls around the workspace) and the pool's
    objects, for :func:`drop_pile` (built once per scenario and settings)."""

    def __init__(self, scenario: Scenario, ws: VgnSettings):
        from pydrake.geometry import AddContactMaterial, Box, GeometrySet, ProximityProperties
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction
        from pydrake.systems.framework import DiagramBuilder

        builder = DiagramBuilder()
        plant, sg = AddMultibodyPlant(scenario.plant_config, builder)
        parser = Parser(plant)
        for s in scenario.supports:
            inst = models.add_model(parser, s.model, model_name=s.name)
            plant.WeldFrames(
                plant.world_frame(),
                plant.GetBodyByName(s.model, inst).body_frame(),
                s.pose.GetDeterministicValue(),
            )
        top = support_surface_pose(scenario).translation()[2]
        o = np.asarray(ws.workspace_origin, float)
        s, t, h = ws.workspace_size, 0.01, ws.box_height
        props = ProximityProperties()
        AddContactMaterial(friction=CoulombFriction(0.5, 0.5), properties=props)
        world = plant.world_body()
        walls = []
        c = o[:2] + 0.5 * s
        for k, (dx, dy, sx, sy) in enumerate(
            (
                (-0.5 * s - t, 0, 2 * t, s + 4 * t),
                (0.5 * s + t, 0, 2 * t, s + 4 * t),
                (0, -0.5 * s - t, s + 4 * t, 2 * t),
                (0, 0.5 * s + t, s + 4 * t, 2 * t),
            )
        ):
            walls.append(
                plant.RegisterCollisionGeometry(
                    world,
                    RigidTransform([c[0] + dx, c[1] + dy, top + 0.5 * h]),
                    Box(sx, sy, h),
                    f"pile_box_wall_{k}",
                    props,
                )
            )
        self.names = [x.name for x in scenario.objects]
        self.bodies = {}
        for x in scenario.objects:
            inst = models.add_model(parser, x.model, model_name=x.name)
            self.bodies[x.name] = plant.GetBodyByName(x.model, inst)
        plant.Finalize()
        self.diagram = builder.Build()
        self.plant, self.scene_graph = plant, sg
        self.wall_ids = walls
        self.walls = GeometrySet(walls)
        self.top = top

    def remove_box(self, context) -> None:
        from pydrake.geometry import CollisionFilterDeclaration, GeometrySet

        inspector = self.scene_graph.model_inspector()
        others = GeometrySet([g for g in inspector.GetAllGeometryIds() if g not in self.wall_ids])
        sg_context = self.scene_graph.GetMyMutableContextFromRoot(context)
        self.scene_graph.collision_filter_manager(sg_context).Apply(
            CollisionFilterDeclaration().ExcludeBetween(self.walls, others)
        )

    def touches(self, name: str, X, placed: dict) -> bool:
        """Whether the object ``name`` at ``X`` penetrates one of the ``placed`` ones
        (name -> pose; the others parked) by its collision shapes (point-contact queries:
        a mesh's convex hull)."""
        plant = self.plant
        ctx = self.diagram.CreateDefaultContext()
        pc = plant.GetMyMutableContextFromRoot(ctx)
        for i, n in enumerate(self.names):
            plant.SetFreeBodyPose(pc, self.bodies[n], RigidTransform([-5.0 - i, 5.0, -5.0]))
        for n, Y in {**placed, name: X}.items():
            plant.SetFreeBodyPose(pc, self.bodies[n], Y)
        q = plant.get_geometry_query_input_port().Eval(pc)
        inspector = q.inspector()
        bodies = {self.bodies[n].index(): n for n in (*placed, name)}

        def owner(g):
            return bodies.get(plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index())

        for pair in q.ComputePointPairPenetration():
            a, b = owner(pair.id_A), owner(pair.id_B)
            if name in (a, b) and a is not None and b is not None and a != b:
                return True
        return False


_DROP_SCENES: dict = {}


def drop_scene(scenario: Scenario, ws: VgnSettings) -> _DropScene:
    """The :class:`_DropScene` of ``scenario`` and ``ws`` (built once a process)."""
    key = (scenario.source, tuple((x.name, x.model) for x in scenario.objects), repr(ws))
    scene = _DROP_SCENES.get(key)
    if scene is None:
        scene = _DROP_SCENES[key] = _DropScene(scenario, ws)
    return scene


def drop_pile(scenario: Scenario, ws: VgnSettings, drops: dict) -> dict:
    """Simulates the pile (module docstring): the objects of ``drops`` (name -> drop pose,
    in order) dropped one by one into the box, the box removed, the pile settled; returns
    their poses at the end (name -> RigidTransform)."""
    from pydrake.systems.analysis import Simulator

    scene = drop_scene(scenario, ws)
    plant = scene.plant
    sim = Simulator(scene.diagram)
    context = sim.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(context)
    for i, n in enumerate(scene.names):
        plant.SetFreeBodyPose(pc, scene.bodies[n], park_pose(scenario, i))
    sim.Initialize()
    order = list(drops)
    for n in order:
        for i, m in enumerate(scene.names):  # (the parked ones back to their places)
            if m not in drops or order.index(m) > order.index(n):
                plant.SetFreeBodyPose(pc, scene.bodies[m], park_pose(scenario, i))
        plant.SetFreeBodyPose(pc, scene.bodies[n], drops[n])
        plant.SetFreeBodySpatialVelocity(pc, scene.bodies[n], _zero_velocity())
        sim.AdvanceTo(context.get_time() + ws.drop_time)
    scene.remove_box(context)
    sim.AdvanceTo(context.get_time() + ws.settle_time)
    return {n: scene.bodies[n].EvalPoseInWorld(pc) for n in order}


def _zero_velocity():
    from pydrake.multibody.math import SpatialVelocity

    return SpatialVelocity(np.zeros(3), np.zeros(3))


# ---------------------------------------------------------------------------
# the round


def _visible_pixels(pick, poses: dict, names: list[str], cache: dict) -> dict:
    """Pixels of each object in the label image of the pick's camera with the objects at
    ``poses`` and the arm at its start (one render)."""
    from egrasp_drake.systems.drake_values import label_array
    from egrasp_drake.systems.station import set_object_poses

    ctx = cache.get(id(pick))
    if ctx is None:
        ctx = cache[id(pick)] = pick.diagram.CreateDefaultContext()
    set_object_poses(pick.station, ctx, poses)
    port = pick.station.GetOutputPort(f"{pick.camera}.label_image")
    labels = label_array(port.Eval(pick.station.GetMyContextFromRoot(ctx)))
    values, counts = np.unique(labels, return_counts=True)
    by_label = dict(zip(values.tolist(), counts.tolist(), strict=True))
    return {n: int(by_label.get(int(pick.body(n).index()), 0)) for n in names}


_CONTEXTS: dict = {}


def pool_scenario(scenario: Scenario, settings: VgnSettings) -> Scenario:
    """``scenario`` with ``settings.pool`` as its objects (one instance of each model, named
    as the model, parked out of view until a round places it), or as it is when the pool is
    empty (the scenario's objects are the pool)."""
    if not settings.pool:
        return scenario
    from pydrake.common.schema import Transform

    unknown = [m for m in settings.pool if m not in models.OBJECTS]
    if unknown:
        raise ValueError(f"vgn.pool: unknown models {unknown}; known: {sorted(models.OBJECTS)}")
    objects = [
        ObjectConfig(name=m, model=m, pose=Transform(park_pose(scenario, i)))
        for i, m in enumerate(settings.pool)
    ]
    return dataclasses.replace(scenario, objects=objects)


def hand_scenario(scenario: Scenario, settings: VgnSettings) -> Scenario:
    """The round's scenario for ``settings.hand``: ``arm``, ``scenario`` as it is (its arm
    carries the gripper); ``floating``, the papers' free-floating hand: the arm replaced by
    ``models.FLOATING_HAND`` (the gripper's mount on six PD-controlled joints, no links that
    touch anything) with its base on the support's top under the workspace's centre, so its
    start pose holds the hand 0.8 m above the workspace, out of the fixed camera's view."""
    if settings.hand not in VGN_HANDS:
        raise ValueError(f"vgn.hand must be one of {VGN_HANDS}, got {settings.hand!r}")
    if settings.hand == "arm":
        return scenario
    from pydrake.common.schema import Transform

    top = support_surface_pose(scenario).translation()[2]
    x, y = np.asarray(settings.workspace_origin[:2], dtype=float) + 0.5 * settings.workspace_size
    arm = ArmConfig(
        name=scenario.arm.name,
        model=models.FLOATING_HAND.name,
        base_pose=Transform(RigidTransform([float(x), float(y), float(top)])),
    )
    return dataclasses.replace(scenario, arm=arm)


def run_round(
    scenario: Scenario,
    settings: VgnSettings,
    setup: TrialSetup,
    options: PickOptions,
    *,
    cache: dict | None = None,
    on_attempt=None,
) -> RoundResult:
    """One round of clutter removal (module docstring) in ``scenario`` (its objects are
    the pool, its first camera the fixed view), placed by ``setup.placement``; attempt
    ``n``'s noise (the depth noise of ``options.depth_noise``, the Gaussian of
    ``setup.noise``) from a seed derived from ``setup.seed`` and ``n``.  ``cache``: as
    :func:`~egrasp_drake.apps.pick.run_pick`'s; ``on_attempt(attempt, result)`` as
    :func:`~egrasp_drake.apps.clearing.run_clearing`'s."""
    w0, c0 = time.perf_counter(), time.process_time()
    if settings.mode not in ("packed", "pile"):
        raise ValueError(f"mode must be 'packed' or 'pile', got {settings.mode!r}")
    scenario = hand_scenario(pool_scenario(scenario, settings), settings)
    if not scenario.cameras or scenario.cameras[0].mode != "fixed":
        raise ValueError(f"{scenario.source}: the protocol needs a fixed camera first")
    o = options.resolved()
    pick = cached_pick(scenario, o, cache)
    pool = [x.name for x in scenario.objects]
    specs = {x.name: x.spec for x in scenario.objects}
    top = support_surface_pose(scenario).translation()[2]
    rng = np.random.default_rng(setup.placement)
    tp = time.perf_counter()
    if settings.mode == "packed":
        touches = drop_scene(scenario, settings).touches
        placed_poses, tries, _ = place_packed(pool, specs, settings, rng, touches, top)
    else:
        drops = pile_drops(pool, settings, rng, top)
        placed_poses, tries = drop_pile(scenario, settings, drops), len(drops)
    t_placement = time.perf_counter() - tp
    poses = {n: park_pose(scenario, i) for i, n in enumerate(pool)}
    poses.update(placed_poses)
    placed = [n for n in placed_poses if in_workspace(settings, placed_poses[n], top)]
    parked = set(pool) - set(placed)
    for n in set(placed_poses) - set(placed):
        poses[n] = park_pose(scenario, pool.index(n))
    cleared: list[str] = []
    left: list[str] = []
    done: list[Attempt] = []
    tries_of = dict.fromkeys(pool, 0)
    skips = 0
    failures = 0
    end = ""
    observation = 0
    observe = on_attempt is not None
    while True:
        remaining = [n for n in placed if n not in parked]
        visible = _visible_pixels(pick, poses, remaining, _CONTEXTS) if remaining else {}
        candidates = sorted(
            (n for n in remaining if visible[n] >= settings.min_visible_pixels),
            key=lambda n: (-visible[n], pool.index(n)),
        )
        end = end_reason(len(remaining), failures, settings.max_failures, len(candidates), True)
        if end:
            break
        observation += 1
        executed = None
        for k, target in enumerate(candidates):
            seed = derive_seed(setup.seed, "attempt", observation, k)
            w1, c1 = time.perf_counter(), time.process_time()
            before = poses
            r, poses = pick_on_table(
                pick, scenario, setup.noise, seed, o, poses, target, parked, observe=observe
            )
            if r.outcome in NO_GRASP_STAGES:
                skips += 1
                continue
            executed = (target, r, seed, c1, w1)
            break
        if executed is None:
            end = end_reason(len(remaining), failures, settings.max_failures, 1, False)
            break
        target, r, seed, c1, w1 = executed
        tries_of[target] += 1
        if r.success:
            cleared.append(target)
            parked.add(target)
            poses[target] = park_pose(scenario, pool.index(target))
        moved = moved_objects(remaining, before, poses, skip={target})
        out_now = [
            n for n in remaining if n not in parked and not in_workspace(settings, poses[n], top)
        ]
        for n in out_now:
            left.append(n)
            parked.add(n)
            poses[n] = park_pose(scenario, pool.index(n))
        failures = 0 if r.success else failures + 1
        a = make_attempt(
            len(done) + 1,
            target,
            specs[target].name,
            tries_of[target],
            r,
            seed,
            c1,
            w1,
            moved,
            out_now,
        )
        done.append(a)
        if on_attempt is not None:
            on_attempt(a, r)
    return RoundResult(
        mode=settings.mode,
        placed=placed,
        models={n: specs[n].name for n in placed},
        tries=tries,
        attempts=done,
        cleared=cleared,
        left_workspace=left,
        end=end,
        planner_skips=skips,
        t_cpu=time.process_time() - c0,
        t_wall=time.perf_counter() - w0,
        t_placement=t_placement,
    )
