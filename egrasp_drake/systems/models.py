"""The project's Drake models: the ``egrasp_models`` package in ``models/``.

Every SDF and mesh the stack loads lives in the repository's ``models/``
folder (beside ``egrasp_drake/``), declared as the Drake package
``egrasp_models`` by ``models/package.xml``.  Nothing refers to Drake's remote
``drake_models`` package, so everything loads offline.

Use::

    parser = Parser(plant)
    add_egrasp_models_package(parser)
    (arm,) = parser.AddModelsFromUrl(model_url("elfin5"))
    (hand,) = parser.AddModelsFromUrl(model_url("ag95"))
    plant.WeldFrames(plant.GetFrameByName("base", arm), ...)
    plant.WeldFrames(plant.GetFrameByName("flange", arm),
                     plant.GetFrameByName("mount", hand))

The dimensions below are the single source of truth for the generated SDFs
(``models/generate_sdf.py`` builds them from these tables), so code that needs
a size can read it here instead of parsing a model.  Frames and their poses
are listed in ``models/README.md``.

This module imports pydrake lazily (only inside the functions that need it),
so reading the tables is cheap.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from egrasp_drake.estimation.gripper import AG95, ROBOTIQ_2F85, GripperSpec

PACKAGE_NAME = "egrasp_models"


def _find_models_dir() -> Path:
    env = os.environ.get("EGRASP_MODELS_DIR")
    if env:
        return Path(env).resolve()
    return Path(__file__).resolve().parents[2] / "models"


#: The folder holding ``package.xml`` of ``egrasp_models`` (override with the
#: environment variable ``EGRASP_MODELS_DIR``).
MODELS_DIR: Path = _find_models_dir()


# ---------------------------------------------------------------------------
# Arms


@dataclass(frozen=True)
class ArmModel:
    """A 6-DoF arm.  Frames: ``base`` (the base link's frame, z up, on the
    mounting surface) and ``flange`` (tool flange face, z out of the flange);
    joints ``joint1`` ... ``joint6`` of ``joint_types`` (revolute about their
    z axes unless ``joint_axes`` says otherwise; limits in rad or m)."""

    name: str
    path: str
    joint_lower: tuple[float, ...]
    joint_upper: tuple[float, ...]
    velocity_limit: tuple[float, ...]
    effort_limit: tuple[float, ...]
    link_masses: tuple[float, ...]
    reach: float  # base origin to flange, fully stretched (m)
    home: tuple[float, ...]  # a collision-free, elbow-up home pose (rad)
    base_frame: str = "base"
    flange_frame: str = "flange"
    joint_types: tuple[str, ...] = ("revolute",) * 6
    joint_axes: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 1.0),) * 6
    simulated_only: bool = False  # no hardware behind it (the free-floating hand)

    @property
    def url(self) -> str:
        return f"package://{PACKAGE_NAME}/{self.path}"

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(f"joint{i}" for i in range(1, 7))


ELFIN5 = ArmModel(
    name="elfin5",
    path="arms/elfin5.sdf",
    joint_lower=(-3.14, -2.35, -2.61, -3.14, -2.56, -3.14),
    joint_upper=(3.14, 2.35, 2.61, 3.14, 2.56, 3.14),
    velocity_limit=(1.57,) * 6,
    effort_limit=(100.0, 100.0, 60.0, 30.0, 30.0, 30.0),
    link_masses=(3.25, 2.6, 1.5, 1.1, 0.6, 0.28),
    reach=0.22 + 0.38 + 0.42 + 0.1565,
    home=(0.0, 0.3, 1.8, 0.0, 1.6416, 0.0),
)

#: A long-reach (about 1.3 m) 6-DoF arm with the public Denavit-Hartenberg
#: kinematics of the UR10 (d1 0.1273, a2 -0.612, a3 -0.5723, d4 0.163941,
#: d5 0.1157, d6 0.0922) and primitive links; for the paper's simulated
#: distance grid (targets 0.6-1.2 m from the base).
UR10_CLASS = ArmModel(
    name="ur10_class",
    path="arms/ur10_class.sdf",
    joint_lower=(-2 * math.pi,) * 6,
    joint_upper=(2 * math.pi,) * 6,
    velocity_limit=(2.09, 2.09, 3.14, 3.14, 3.14, 3.14),
    effort_limit=(330.0, 330.0, 150.0, 56.0, 56.0, 56.0),
    link_masses=(7.778, 12.93, 3.87, 1.96, 1.96, 0.202),
    reach=0.612 + 0.5723 + 0.1157,  # shoulder to flange in the stretched pose (see README)
    home=(0.0, -1.2, 1.6, -1.97, -1.5708, 0.0),
)

UR10_DH = dict(d1=0.1273, a2=-0.612, a3=-0.5723, d4=0.163941, d5=0.1157, d6=0.0922)

#: The free-floating hand of the clutter-removal benchmarks (VGN, GIGA: a gripper
#: body moved by a pose controller, no arm).  Here it is the gripper's mount carried
#: by six actuated joints and nothing else: joint1-3 prismatic along the base frame's
#: x, y, z, joint4-6 revolute about z, y, x (yaw, pitch, roll), each PD-controlled
#: like an arm's joint, so the station, the validator's IK and collision queries and
#: the pick's controller drive it as they drive an arm.  The links between the joints
#: have no geometry and a token mass, so only the gripper meets the scene.  At zero
#: the flange is at the base origin pointing down (flange z = -z of base); yaw-pitch-
#: roll is singular only at a pitch of 90 degrees, a horizontal approach.
FLOATING_HAND = ArmModel(
    name="floating_hand",
    path="arms/floating_hand.sdf",
    joint_lower=(-2.0, -2.0, -1.0, -2 * math.pi, -2 * math.pi, -2 * math.pi),
    joint_upper=(2.0, 2.0, 2.0, 2 * math.pi, 2 * math.pi, 2 * math.pi),
    velocity_limit=(1.0, 1.0, 1.0, 3.14, 3.14, 3.14),
    effort_limit=(400.0, 400.0, 400.0, 50.0, 50.0, 50.0),  # N (prismatic), N m
    link_masses=(0.05,) * 6,
    reach=2.0,  # the prismatic joints' half range
    # the flange 0.8 m above the base origin, pointing down: with the base on a table
    # top, above the view of a camera looking across the table from 0.5 m high
    home=(0.0, 0.0, 0.8, 0.0, 0.0, 0.0),
    joint_types=("prismatic",) * 3 + ("revolute",) * 3,
    joint_axes=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    + ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)),
    simulated_only=True,
)

ARMS: dict[str, ArmModel] = {a.name: a for a in (ELFIN5, UR10_CLASS, FLOATING_HAND)}


# ---------------------------------------------------------------------------
# Grippers


@dataclass(frozen=True)
class GripperModel:
    """A two-finger parallel gripper: the estimator's :class:`GripperSpec`
    (the geometry, one source of truth for both layers) plus what simulation
    needs (masses, force range, gains).

    Frames: ``mount`` (back face of the housing; weld it to an arm's
    ``flange``; z out of the gripper, x the closing axis) and ``grasp_frame``
    (the grasp frame G of docs/design.md: midway between the pad centres, z along
    the approach out of the gripper, x along the closing axis), offset
    ``grasp_depth`` along z from ``mount`` with no rotation.

    Bodies ``base`` (housing), ``left_finger`` (on -x) and ``right_finger``
    (on +x); prismatic joints ``left_finger_joint`` / ``right_finger_joint``,
    each 0 (closed, pads touching) to ``max_opening / 2`` (open), positive
    outwards, so the opening is the sum of the two joint positions.  The
    right joint mimics the left (``drake:mimic``, a coupler constraint in
    SAP): both real grippers drive their two fingers from one motor through a
    symmetric linkage, so a held object cannot slide along the closing axis
    with the fingers (two independent force-limited fingers let it float
    there, restrained by nothing but the joint limits).

    Each finger's drive is a velocity servo with a force limit, like the
    real grippers' motor with its speed and force settings: PD gains
    ``kp = 0`` and ``kd`` in the model, and an effort limit equal to
    ``default_force`` (change it within ``force_range`` with
    ``plant.get_joint_actuator(...).set_effort_limit(f)`` before Finalize).
    The position loop is the gripper's controller
    (:class:`egrasp_drake.systems.station.GripperOpeningCommand`): it asks for
    ``finger_speed`` towards the commanded opening, slower within
    ``finger_speed / position_gain`` of it.  A finger stalled on an object
    while closing is asked for the full speed, so it pushes with
    ``min(grip force, kd * finger_speed)``; ``kd`` is chosen so that this is
    the grip force over the whole force range, whatever the object's width.
    """

    spec: GripperSpec
    path: str
    mass: float
    finger_mass: float
    force_range: tuple[float, float]
    default_force: float
    finger_speed: float = (
        0.075  # closing speed of each finger (m/s): the opening changes at twice this
    )
    kp: float = 0.0  # N/m: the drives are velocity servos (the position loop is the controller's)
    # N s/m per finger: kd * finger_speed >= force_range[1] (a stalled finger pushes its limit)
    kd: float = 4000.0
    position_gain: float = (
        20.0  # 1/s: the controller's position loop (speed = gain * distance, up to finger_speed)
    )
    pad_modulus: float = 1.0e6
    mount_frame: str = "mount"
    grasp_frame: str = "grasp_frame"
    finger_joints: tuple[str, str] = ("left_finger_joint", "right_finger_joint")

    name = property(lambda self: self.spec.name)
    max_opening = property(lambda self: self.spec.max_opening)
    pad_length = property(lambda self: self.spec.pad_length, doc="along z_G")
    pad_width = property(lambda self: self.spec.pad_width, doc="along y_G")
    pad_thickness = property(
        lambda self: self.spec.finger_thickness, doc="along x_G (pads = the finger tips)"
    )
    finger_length = property(
        lambda self: self.spec.finger_length, doc="housing face to tip, along z"
    )
    housing = property(lambda self: self.spec.housing)

    def __post_init__(self):
        lo, hi = self.force_range
        if not (0 < lo <= self.default_force <= hi):
            raise ValueError(
                f"GripperModel {self.spec.name!r}: default force {self.default_force} N outside "
                f"{lo}..{hi} N"
            )
        if self.kd * self.finger_speed < hi:
            raise ValueError(
                f"GripperModel {self.spec.name!r}: kd * finger_speed = "
                f"{self.kd * self.finger_speed:g} N < the top of the force range {hi} N: a stalled "
                "finger could not push its limit"
            )

    @property
    def url(self) -> str:
        return f"package://{PACKAGE_NAME}/{self.path}"

    @property
    def grasp_depth(self) -> float:
        """z of the grasp frame in the mount frame."""
        return self.housing[2] + self.finger_length - 0.5 * self.pad_length

    @property
    def tip_depth(self) -> float:
        """z of the fingertips in the mount frame."""
        return self.housing[2] + self.finger_length


#: The simulated grippers by name: what simulation adds to the estimator's presets
#: (estimation.gripper.AG95 and ROBOTIQ_2F85, the one definition of each gripper's geometry).
GRIPPERS: dict[str, GripperModel] = {
    g.name: g
    for g in (
        # DH-Robotics AG-95: grip force 45-160 N, about 1 kg, opening or closing the
        # 95 mm stroke in 0.7 s (0.136 m/s of opening, 0.068 m/s a finger).  Sources in
        # docs/simulation.md.
        GripperModel(
            spec=AG95,
            path="grippers/ag95.sdf",
            mass=1.0,
            finger_mass=0.05,
            force_range=(45.0, 160.0),
            default_force=60.0,
            finger_speed=0.068,
        ),
        # Robotiq 2F-85: grip force 20-235 N, 0.925 kg, closing speed 20-150 mm/s (read as
        # the rate of the opening, the slower reading: 0.075 m/s a finger).  Sources in
        # docs/simulation.md.
        GripperModel(
            spec=ROBOTIQ_2F85,
            path="grippers/robotiq_2f85.sdf",
            mass=0.925,
            finger_mass=0.04,
            force_range=(20.0, 235.0),
            default_force=60.0,
            finger_speed=0.075,
        ),
    )
}


# ---------------------------------------------------------------------------
# Camera


@dataclass(frozen=True)
class CameraModel:
    """An RGB-D camera body.  Frames: the body frame ``d455`` at the centre of
    the box (x along the 124 mm length, to the right seen from behind; y down;
    z forward out of the lenses), ``mount`` at the centre of the back face
    (same axes), and ``depth_optical`` (Drake's camera convention: +z forward,
    +x right, +y down) at ``X_BodyDepth``: the left imager, ``-baseline/2``
    along x, just behind the front glass.  Intrinsics are given to Drake's
    CameraConfig (``width``, ``height``, ``fov_x``/``fov_y`` in degrees)."""

    name: str
    path: str
    size: tuple[float, float, float]
    mass: float
    depth_origin: tuple[float, float, float]
    width: int
    height: int
    fov_x_deg: float
    fov_y_deg: float
    depth_range: tuple[float, float]
    body_frame: str = "d455"
    mount_frame: str = "mount"
    depth_frame: str = "depth_optical"

    @property
    def url(self) -> str:
        return f"package://{PACKAGE_NAME}/{self.path}"

    @property
    def focal_lengths(self) -> tuple[float, float]:
        fx = 0.5 * self.width / math.tan(math.radians(0.5 * self.fov_x_deg))
        fy = 0.5 * self.height / math.tan(math.radians(0.5 * self.fov_y_deg))
        return fx, fy


D455 = CameraModel(
    name="d455",
    path="sensors/d455.sdf",
    size=(0.124, 0.026, 0.029),
    mass=0.39,
    depth_origin=(-0.0475, 0.0, 0.0145 - 0.0046),
    width=848,
    height=480,
    fov_x_deg=87.0,
    fov_y_deg=58.0,
    depth_range=(0.4, 6.0),
)

CAMERAS: dict[str, CameraModel] = {D455.name: D455}


# ---------------------------------------------------------------------------
# Environment


@dataclass(frozen=True)
class EnvironmentModel:
    """A static support.  Its model frame is on the floor/support it stands
    on; ``surface_frame`` is on the top surface where objects rest (z = the
    surface normal)."""

    name: str
    path: str
    size: tuple[float, float, float]
    surface_frame: str
    description: str

    @property
    def url(self) -> str:
        return f"package://{PACKAGE_NAME}/{self.path}"


TABLE = EnvironmentModel(
    "table",
    "env/table.sdf",
    (1.6, 1.2, 0.75),
    "table_top",
    "1.6 x 1.2 m table, top surface at z = 0 of its model frame (legs below, 0.75 m high); "
    "stiff compliant-hydroelastic top (E = 1e8 Pa).",
)
INCLINED_BOARD = EnvironmentModel(
    "inclined_board",
    "env/inclined_board.sdf",
    (0.4, 0.4, 0.2),
    "surface",
    "0.4 x 0.4 m board inclined 30 degrees (rising along +x) with a 2 cm lip at its lower edge, "
    "standing on z = 0; frame 'surface' on the inclined top face, z its normal, x uphill.",
)
BIN = EnvironmentModel(
    "bin",
    "env/bin.sdf",
    (0.40, 0.30, 0.12),
    "floor",
    "open bin 0.40 x 0.30 x 0.12 m, 1 cm walls, standing on z = 0; frame 'floor' on the inner "
    "floor centre.",
)

ENVIRONMENT: dict[str, EnvironmentModel] = {e.name: e for e in (TABLE, INCLINED_BOARD, BIN)}

#: Incline of the inclined board, radians.
INCLINE_ANGLE = math.radians(30.0)


# ---------------------------------------------------------------------------
# Objects


@dataclass(frozen=True)
class ObjectModel:
    """A graspable object.  The model and its single body are both called
    ``name``; the body frame is at the centre of the axis-aligned bounding
    box, and the identity orientation is the natural resting pose (largest
    face down), so on a support the body's pose is ``z = size[2] / 2``.

    ``size``: bounding-box dimensions (x, y, z) in metres; ``mass`` in kg;
    ``shape``: how it is modelled; ``ycb``: the YCB Object and Model Set's id of a scanned
    object (its mesh ``models/meshes/ycb/<ycb>.gltf``, CC BY 4.0, levelled and centred by
    ``models/generate_sdf.py``; its convex hull is the collision geometry), empty for the
    project's own models."""

    name: str
    size: tuple[float, float, float]
    mass: float
    shape: str
    mu: float = 0.8
    modulus: float = 1.0e7
    resolution_hint: float = 0.01
    real_test_only: bool = False
    ycb: str = ""

    @property
    def path(self) -> str:
        return f"objects/{self.name}.sdf"

    @property
    def url(self) -> str:
        return f"package://{PACKAGE_NAME}/{self.path}"

    @property
    def rest_height(self) -> float:
        """Height of the body origin above a flat support at rest."""
        return 0.5 * self.size[2]


_OBJECT_LIST = (
    # the paper's simulated objects
    ObjectModel(
        "pen",
        (0.145, 0.011, 0.011),
        0.020,
        "cylinder d 11 mm, lying along x (fine hint: rolls < 1 mm)",
        resolution_hint=0.002,
    ),
    ObjectModel(
        "banana",
        (0.193688, 0.056754, 0.036),
        0.120,
        "mesh (swept capsule) visual; chain of 6 capsules collision",
    ),
    ObjectModel("apple", (0.075, 0.075, 0.069), 0.180, "ellipsoid 75 x 75 x 69 mm"),
    ObjectModel(
        "bottle",
        (0.065, 0.065, 0.215),
        0.500,
        "500 ml bottle: body cylinder + neck cylinder, standing",
    ),
    ObjectModel("can", (0.066, 0.066, 0.122), 0.350, "330 ml can: cylinder, standing"),
    ObjectModel(
        "gamepad",
        (0.156734, 0.095716, 0.038912),
        0.250,
        "mesh visual; 3 convex pieces (body, two grips) collision",
    ),
    ObjectModel(
        "scissors",
        (0.195, 0.08, 0.008),
        0.060,
        "mesh visual; boxes (blades, arms) + cylinders (rings) collision",
        resolution_hint=0.005,
    ),
    ObjectModel("glasses_case", (0.158, 0.062, 0.038), 0.090, "box"),
    ObjectModel("mobile_phone", (0.147, 0.0715, 0.0078), 0.170, "box", mu=0.6),
    # the real tests' extra objects
    ObjectModel("box", (0.120, 0.080, 0.050), 0.150, "box", real_test_only=True),
    ObjectModel(
        "tape",
        (0.100, 0.100, 0.025),
        0.100,
        "roll: ring of 16 boxes, outer d 100, inner d 76 mm",
        real_test_only=True,
        resolution_hint=0.005,
    ),
    ObjectModel(
        "glue", (0.028, 0.028, 0.110), 0.045, "glue stick: cylinder, standing", real_test_only=True
    ),
    ObjectModel(
        "cup",
        (0.108, 0.082, 0.095),
        0.300,
        "mug: floor cylinder, ring of 16 wall boxes, 3-box handle on +x",
        real_test_only=True,
    ),
    ObjectModel(
        "mouse", (0.115, 0.062, 0.038), 0.090, "ellipsoid 115 x 62 x 38 mm", real_test_only=True
    ),
    # YCB scans (models/meshes/ycb/README.md), standing as scanned; masses from the YCB set
    *(
        ObjectModel(
            name,
            size,
            mass,
            f"YCB {ycb_id} scan{round_}, standing: mesh visual, its convex hull collision",
            ycb=ycb_id,
        )
        for name, ycb_id, size, mass, round_ in (
            ("ycb_cracker_box", "003_cracker_box", (0.1638, 0.072, 0.2135), 0.411, ""),
            ("ycb_sugar_box", "004_sugar_box", (0.0939, 0.0479, 0.1761), 0.514, ""),
            ("ycb_soup_can", "005_tomato_soup_can", (0.0676, 0.0674, 0.1018), 0.349, " (cylinder)"),
            ("ycb_mustard_bottle", "006_mustard_bottle", (0.0959, 0.058, 0.1913), 0.603, ""),
            ("ycb_gelatin_box", "009_gelatin_box", (0.0892, 0.0731, 0.0301), 0.097, ""),
            ("ycb_potted_meat_can", "010_potted_meat_can", (0.1016, 0.0573, 0.0835), 0.370, ""),
        )
    ),
)

#: name -> ObjectModel (url, size, mass, ...).
OBJECTS: dict[str, ObjectModel] = {o.name: o for o in _OBJECT_LIST}

#: The objects of the paper's simulation (Table 1 and the text).
PAPER_SIM_OBJECTS = tuple(o.name for o in _OBJECT_LIST if not (o.real_test_only or o.ycb))

#: The YCB scans (for the clutter grids: Table 3 and the clutter-removal protocol).
YCB_OBJECTS = tuple(o.name for o in _OBJECT_LIST if o.ycb)


# ---------------------------------------------------------------------------
# Contact settings

#: Contact parameters used by every model (see models/README.md).
CONTACT = dict(
    object_modulus=1.0e7,  # Pa, compliant hydroelastic objects
    pad_modulus=1.0e6,  # Pa, compliant hydroelastic finger pads
    hunt_crossley_dissipation=5.0,  # s/m
    support_modulus=1.0e8,  # Pa, table / board / bin tops (effectively rigid, see README)
    pad_mu=1.0,
    table_mu=0.6,
    time_step=0.005,
    discrete_contact_approximation="sap",
    contact_model="hydroelastic_with_fallback",
    # SAP softens a contact it deems near-rigid for the step and the bodies' masses (Drake's
    # default threshold 1.0): a 20 g pen squeezed at 60 N then sank 2 mm into each pad at 5 ms and
    # 3 mm (slipping through) at 10 ms.  At 0.1 the compliance is the hydroelastic models' (0.5 mm),
    # the same for 20 g and 200 g, 5 and 10 ms (tests/models/test_grip_physics.py).
    sap_near_rigid_threshold=0.1,
)


def plant_config(time_step: float = CONTACT["time_step"], **overrides):
    """The MultibodyPlantConfig the models were checked with: discrete SAP,
    hydroelastic contact with point-contact fallback (for the arm links,
    which carry no hydroelastic properties), SAP's near-rigid threshold 0.1.  Set explicitly because
    Drake 1.51 defaults to the lagged approximation."""
    from pydrake.multibody.plant import MultibodyPlantConfig

    cfg = MultibodyPlantConfig(
        time_step=time_step,
        discrete_contact_approximation=CONTACT["discrete_contact_approximation"],
        contact_model=CONTACT["contact_model"],
        sap_near_rigid_threshold=CONTACT["sap_near_rigid_threshold"],
    )
    for key, value in overrides.items():
        setattr(cfg, key, value)
    return cfg


# ---------------------------------------------------------------------------
# Package helpers

#: Every model: name -> path inside the package.
MODEL_PATHS: dict[str, str] = {
    **{a.name: a.path for a in ARMS.values()},
    **{g.name: g.path for g in GRIPPERS.values()},
    **{c.name: c.path for c in CAMERAS.values()},
    **{e.name: e.path for e in ENVIRONMENT.values()},
    **{o.name: o.path for o in OBJECTS.values()},
}


def model_url(name: str) -> str:
    """``package://egrasp_models/...`` URL of the model called ``name``
    (e.g. ``"can"`` -> ``package://egrasp_models/objects/can.sdf``), or of a
    path inside the package (``"objects/can.sdf"``)."""
    if name in MODEL_PATHS:
        return f"package://{PACKAGE_NAME}/{MODEL_PATHS[name]}"
    if "/" in name and (MODELS_DIR / name).is_file():
        return f"package://{PACKAGE_NAME}/{name}"
    raise KeyError(f"unknown model {name!r}; known models: {sorted(MODEL_PATHS)}")


def model_path(name: str) -> Path:
    """Filesystem path of the model called ``name``."""
    return MODELS_DIR / model_url(name).split("/", 3)[3]


def add_egrasp_models_package(package_map_or_parser):
    """Adds ``egrasp_models`` (from ``MODELS_DIR/package.xml``) to a Drake
    ``PackageMap`` or to a ``Parser``'s package map; returns the PackageMap.
    Adding it twice is harmless."""
    package_map = package_map_or_parser
    if hasattr(package_map_or_parser, "package_map"):
        package_map = package_map_or_parser.package_map()
    xml = MODELS_DIR / "package.xml"
    if not xml.is_file():
        raise FileNotFoundError(
            f"{xml} not found: MODELS_DIR must be the repository's models/ folder "
            f"(set EGRASP_MODELS_DIR to override)"
        )
    if package_map.Contains(PACKAGE_NAME):
        if Path(package_map.GetPath(PACKAGE_NAME)).resolve() != MODELS_DIR.resolve():
            raise ValueError(
                f"package {PACKAGE_NAME!r} already maps to {package_map.GetPath(PACKAGE_NAME)}, "
                f"not {MODELS_DIR}"
            )
        return package_map
    package_map.AddPackageXml(str(xml))
    return package_map


def add_model(parser, name: str, model_name: str | None = None):
    """Parses the model called ``name`` into ``parser``'s plant (adding the
    package if needed) and returns its ModelInstanceIndex.  ``model_name``
    renames the instance (e.g. two cans: ``"can_1"``, ``"can_2"``)."""
    add_egrasp_models_package(parser)
    url = model_url(name)
    if model_name is None:
        (instance,) = parser.AddModelsFromUrl(url)
        return instance
    text = model_path(name).read_text()
    kind = "urdf" if url.endswith(".urdf") else "sdf"
    original = name if name in MODEL_PATHS else Path(name).stem
    text = text.replace(f'<model name="{original}">', f'<model name="{model_name}">', 1)
    (instance,) = parser.AddModelsFromString(text, kind)
    return instance
