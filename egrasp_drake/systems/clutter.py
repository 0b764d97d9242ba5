"""Cluttered tabletop frames with truth, rendered by the simulated station.

:func:`clutter_scenario` places 5-10 of the project's objects on the table,
some touching (a few millimetres apart, down to contact) and some apart, in
front of the arm, and a fixed D455 looking at them from 0.5-1.0 m (the arm
is often in view).  :func:`render_clutter_frame` renders one frame with the
station (:func:`~egrasp_drake.systems.station.make_sim_station`), applies the
RealSense-like depth noise and holes of
:class:`~egrasp_drake.estimation.noise.StereoDepthNoise`, and returns an
:class:`ClutterFrame`: the RGB-D frame, the station's label image (the truth
of every object's visible pixels), the camera pose and each object's name,
model and label.  ``benchmarks/bench_clutter.py`` measures segmentation and
grasps on these frames; ``scripts/make_example_frame.py`` bundles one.

Layer 2 (pydrake).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix

from egrasp_drake.estimation.noise import StereoDepthNoise
from egrasp_drake.systems import models
from egrasp_drake.systems.scenario import ObjectConfig, Scenario, load_scenario

__all__ = [
    "CLUTTER_MODELS",
    "ClutterFrame",
    "clutter_scenario",
    "render_clutter_frame",
    "REALSENSE_NOISE",
    "look_at",
]

#: Objects a clutter scene draws from (all the project's objects but the
#: thinnest, which a depth camera does not separate from the table: the phone,
#: 7.8 mm, and the scissors, 8 mm, stay in: they are the hard cases).
CLUTTER_MODELS = (
    "apple",
    "banana",
    "bottle",
    "can",
    "gamepad",
    "glasses_case",
    "mobile_phone",
    "box",
    "tape",
    "glue",
    "cup",
    "mouse",
    "scissors",
    "pen",
)

#: RealSense-like depth: the D455's axial noise (z^2 law), half the pixels at
#: depth edges lost (stereo matching fails at occlusion boundaries: RealSense
#: frames show bands of holes beside objects) and 2 % random dropout.
REALSENSE_NOISE = StereoDepthNoise(subpixel=0.08, dropout=0.02, edge_dropout=0.5, edge_jump=0.02)

_BASE_YAML = """
plant_config: {time_step: 0.005, discrete_contact_approximation: sap,
               contact_model: hydroelastic_with_fallback}
arm: {name: arm, model: ur10_class, base_pose: {translation: [0, 0, 0]},
      initial_positions: [-0.2873, -1.7599, 1.8843, -2.1156, -1.4507, 2.879]}
gripper: {name: gripper, model: robotiq_2f85}
cameras:
  - mode: fixed
    model: d455
    config:
      name: camera
      width: WIDTH
      height: HEIGHT
      focal: !FovDegrees {x: FOV_X, y: FOV_Y}
      z_near: 0.1
      z_far: 6.0
      clipping_near: 0.01
      clipping_far: 10.0
      rgb: true
      depth: true
      label: true
      renderer_name: vtk
      renderer_class: !RenderEngineVtkParams {}
supports:
  - {name: table, model: table, pose: {translation: [0.7, 0, 0]}}
"""


def look_at(eye, target) -> RigidTransform:
    """X_WC of a camera optical frame C (+z forward, +x right, +y down) at
    ``eye`` looking at ``target`` with the image's up towards +z of W."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack((x, y, z))), eye)


def _polygon(model: models.ObjectModel, xy, yaw: float) -> np.ndarray:
    """The object's footprint on the table: a 24-gon for round bodies, its box otherwise."""
    hx, hy = 0.5 * model.size[0], 0.5 * model.size[1]
    if (
        any(w in model.shape for w in ("cylinder", "ellipsoid", "roll"))
        and "lying" not in model.shape
    ):
        a = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
        local = np.column_stack((hx * np.cos(a), hy * np.sin(a)))
    else:
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.asarray(xy) + local @ np.array([[c, s], [-s, c]])


def _gap(a: np.ndarray, b: np.ndarray) -> float:
    """Separation of two convex polygons (m; negative when they overlap), by separating axes."""
    best = -np.inf
    for poly in (a, b):
        e = np.roll(poly, -1, axis=0) - poly
        n = np.column_stack((-e[:, 1], e[:, 0]))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        pa, pb = a @ n.T, b @ n.T
        sep = np.maximum(pb.min(axis=0) - pa.max(axis=0), pa.min(axis=0) - pb.max(axis=0))
        best = max(best, float(sep.max()))
    return best


@dataclass
class ClutterFrame:
    """One rendered clutter frame: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W)
    float32 metres (noisy, 0 = no return), ``depth_clean`` (the render before
    the noise), ``labels`` (H, W) int32 render labels, ``K`` (3, 3), ``X_WC``
    (4, 4), ``objects``: name -> {"model", "label", "touching"} (touching: the
    names of the objects it touches) and the ``seed``."""

    rgb: np.ndarray
    depth: np.ndarray
    depth_clean: np.ndarray
    labels: np.ndarray
    K: np.ndarray
    X_WC: np.ndarray
    objects: dict = field(default_factory=dict)
    seed: int = 0
    robot_labels: tuple = ()


def clutter_scenario(
    seed: int,
    n_objects: tuple[int, int] = (5, 10),
    touch_fraction: float = 0.5,
    distance: tuple[float, float] = (0.5, 1.0),
    size: tuple[int, int] = (848, 480),
    fov_deg: tuple[float, float] = (87.0, 58.0),
) -> tuple[Scenario, dict]:
    """A :class:`Scenario` of one clutter scene and, per object, who it touches.

    ``n_objects`` (inclusive range) objects of :data:`CLUTTER_MODELS` rest on
    the table around a point 0.55-0.85 m in front of the arm base; each after
    the first touches an earlier one (0-2 mm apart along a random direction)
    with probability ``touch_fraction``, else stands at least 3 cm from all.
    The camera (``size`` pixels, ``fov_deg``) looks at the scene's centre from
    ``distance`` metres, 35-65 degrees above the table, from the arm's side
    within 70 degrees of the arm's x axis.
    """
    rng = np.random.default_rng(seed)
    text = (
        _BASE_YAML.replace("WIDTH", str(int(size[0])))
        .replace("HEIGHT", str(int(size[1])))
        .replace("FOV_X", repr(float(fov_deg[0])))
        .replace("FOV_Y", repr(float(fov_deg[1])))
    )
    scenario = load_scenario(text, source=f"clutter scene {seed}")
    n = int(rng.integers(n_objects[0], n_objects[1] + 1))
    centre = np.array([rng.uniform(0.55, 0.85), rng.uniform(-0.15, 0.15)])
    feet: list[np.ndarray] = []
    placed: list[tuple[str, str, RigidTransform]] = []
    touching: dict[str, set] = {}
    tries = 0
    while len(placed) < n and tries < 400:
        tries += 1
        name_model = str(rng.choice(CLUTTER_MODELS))
        model = models.OBJECTS[name_model]
        yaw = float(rng.uniform(-np.pi, np.pi))
        anchor = None
        if placed and rng.random() < touch_fraction:
            anchor = int(rng.integers(len(placed)))
            theta = float(rng.uniform(-np.pi, np.pi))
            direction = np.array([math.cos(theta), math.sin(theta)])
            start = feet[anchor].mean(axis=0)
            want = float(rng.uniform(0.0, 0.002))
            lo, hi = 0.0, 0.4
            for _ in range(30):  # the distance along the direction at which the gap is `want`
                mid = 0.5 * (lo + hi)
                if _gap(_polygon(model, start + mid * direction, yaw), feet[anchor]) < want:
                    lo = mid
                else:
                    hi = mid
            xy = start + hi * direction
        else:
            xy = centre + rng.uniform(-0.22, 0.22, size=2)
        foot = _polygon(model, xy, yaw)
        gaps = [_gap(foot, f) for f in feet]
        others = [g for i, g in enumerate(gaps) if i != anchor]
        if (others and min(others) < 0.03) or (anchor is None and gaps and min(gaps) < 0.03):
            continue
        if (
            np.any(np.abs(foot[:, 1]) > 0.55)
            or np.any(foot[:, 0] < 0.2)
            or np.any(foot[:, 0] > 1.45)
        ):
            continue
        name = f"{name_model}_{len(placed)}"
        X = RigidTransform(RotationMatrix.MakeZRotation(yaw), [xy[0], xy[1], model.rest_height])
        placed.append((name, name_model, X))
        feet.append(foot)
        touching[name] = set()
        if anchor is not None:
            touching[name].add(placed[anchor][0])
            touching[placed[anchor][0]].add(name)
    scenario.objects = [
        ObjectConfig(name=nm, model=mdl, pose=Transform(X)) for nm, mdl, X in placed
    ]
    # the camera: from the arm's side, looking at the objects' centre
    mid = np.mean([X.translation() for _, _, X in placed], axis=0)
    d = float(rng.uniform(*distance))
    elev = math.radians(rng.uniform(35.0, 65.0))
    azim = math.pi + math.radians(rng.uniform(-70.0, 70.0))
    eye = mid + d * np.array(
        [math.cos(elev) * math.cos(azim), math.cos(elev) * math.sin(azim), math.sin(elev)]
    )
    X_WC = look_at(eye, mid)
    X_CM = RigidTransform(
        [0.0475, 0.0, -0.0244]
    )  # the D455 body's mount frame in its depth optical frame
    scenario.cameras[0].pose = Transform(X_WC @ X_CM)
    return scenario, {k: sorted(v) for k, v in touching.items()}


def render_clutter_frame(
    seed: int, noise: StereoDepthNoise | None = REALSENSE_NOISE, **kwargs
) -> ClutterFrame:
    """Render clutter scene ``seed`` (:func:`clutter_scenario` with ``kwargs``)
    with the simulated station, and add ``noise`` (None: the clean render)."""
    from egrasp_drake.systems.drake_values import depth_array, label_array, rgb_array
    from egrasp_drake.systems.station import camera_intrinsics, make_sim_station, robot_labels

    scenario, touching = clutter_scenario(seed, **kwargs)
    station = make_sim_station(scenario)
    context = station.CreateDefaultContext()
    rgb = rgb_array(station.GetOutputPort("camera.rgb_image").Eval(context))[:, :, :3].copy()
    depth = depth_array(station.GetOutputPort("camera.depth_image").Eval(context)).astype(
        np.float32
    )
    depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    labels = label_array(station.GetOutputPort("camera.label_image").Eval(context)).astype(np.int32)
    X_WC = station.GetOutputPort("camera.X_WC").Eval(context).GetAsMatrix4()
    K = camera_intrinsics(scenario, "camera")
    plant = station.GetSubsystemByName("plant")
    objects = {}
    for o in scenario.objects:
        (body,) = plant.GetBodyIndices(plant.GetModelInstanceByName(o.name))
        objects[o.name] = {"model": o.model, "label": int(body), "touching": touching[o.name]}
    noisy = (
        depth if noise is None else noise.apply(depth, K.fx, seed=np.random.default_rng([seed, 11]))
    )
    return ClutterFrame(
        rgb, noisy, depth, labels, K.K, X_WC, objects, seed, robot_labels(plant, scenario)
    )
