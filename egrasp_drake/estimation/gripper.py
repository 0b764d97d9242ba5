"""Parallel-jaw gripper geometry, in the grasp frame G.

G (see ``docs/algorithm.md``): origin midway between the centres of the two
finger pads, +z_G the approach direction (from the gripper into the object),
+x_G the closing direction, +y_G = z_G x x_G.  The fingertips reach half a pad
length beyond the origin along +z_G.

The hand is modelled as boxes (:meth:`GripperSpec.hand_boxes`, and
:meth:`GripperSpec.collision_boxes` for the same boxes one by one):

* two fingers, each ``finger_thickness`` along x, ``pad_width`` along y and
  ``finger_length`` along z, ending at the fingertip;
* the housing ("palm") box behind the fingers;
* the closing region between the pads, which must hold nothing but the target.

Every method tests these same boxes through :class:`~egrasp_drake.estimation.hand.HandModel`:
the ellipsoid estimator (both modes), the antipodal baseline and the Drake
validator.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in G: ``center`` (3,) and ``half_extents`` (3,), metres."""

    name: str
    center: np.ndarray
    half_extents: np.ndarray

    def contains(self, points_G: np.ndarray, inflate: float = 0.0) -> np.ndarray:
        """Boolean mask of the (N, 3) points in G that lie inside the (inflated) box."""
        return np.all(np.abs(points_G - self.center) <= self.half_extents + inflate, axis=1)


@dataclass(frozen=True)
class GripperSpec:
    """Dimensions of a two-finger parallel gripper (metres, newtons).

    Attributes:
        name: preset name, e.g. ``"robotiq_2f85"``.
        max_opening: largest distance between the pads.
        pad_length: pad extent along the approach (z_G).
        pad_width: pad extent along y_G.
        finger_thickness: finger extent along the closing axis (x_G), per finger.
        finger_length: finger extent along z_G from the housing to the tip
            (at least ``pad_length``).
        housing: (x, y, z) size of the housing box behind the fingers.
        max_force: grip force limit.
        width_margin: clearance added to the object's width when choosing the
            pre-grasp opening (total, both sides together).
    """

    name: str
    max_opening: float
    pad_length: float
    pad_width: float
    finger_thickness: float
    finger_length: float
    housing: tuple[float, float, float]
    max_force: float
    width_margin: float = 0.01
    min_opening: float = 0.0

    def __post_init__(self):
        for key in (
            "max_opening",
            "pad_length",
            "pad_width",
            "finger_thickness",
            "finger_length",
            "max_force",
        ):
            value = getattr(self, key)
            if not (
                isinstance(value, (int, float, np.floating, np.integer))
                and np.isfinite(value)
                and value > 0
            ):
                raise ValueError(
                    f"GripperSpec {self.name!r}: {key} must be > 0 and finite, got {value!r}"
                )
        if self.finger_length < self.pad_length:
            raise ValueError(
                f"GripperSpec {self.name!r}: finger_length {self.finger_length} < pad_length "
                f"{self.pad_length}"
            )
        try:
            housing = tuple(float(h) for h in self.housing)
        except (TypeError, ValueError):
            raise ValueError(
                f"GripperSpec {self.name!r}: housing must be three sizes (x, y, z) in m, "
                f"got {self.housing!r}"
            ) from None
        # NaN compares False with everything: test for what is valid, not for what is not
        if len(housing) != 3 or not all(np.isfinite(h) and h > 0 for h in housing):
            raise ValueError(
                f"GripperSpec {self.name!r}: housing must be three finite sizes > 0, got "
                f"{self.housing!r}"
            )
        object.__setattr__(self, "housing", housing)
        if not (np.isfinite(self.width_margin) and 0 <= self.width_margin < self.max_opening):
            raise ValueError(
                f"GripperSpec {self.name!r}: width_margin {self.width_margin!r} out of [0, "
                "max_opening)"
            )
        if not (np.isfinite(self.min_opening) and 0 <= self.min_opening < self.max_opening):
            raise ValueError(
                f"GripperSpec {self.name!r}: min_opening {self.min_opening!r} must be in "
                f"[0, max_opening = {self.max_opening}) m"
            )

    @classmethod
    def custom(
        cls,
        name: str,
        max_opening: float,
        pad_length: float,
        pad_width: float,
        finger_thickness: float = 0.008,
        finger_length: float | None = None,
        housing: tuple[float, float, float] | None = None,
        max_force: float = 100.0,
        width_margin: float = 0.01,
    ) -> GripperSpec:
        """A gripper from its dimensions, with plausible defaults for the rest:
        fingers 1.5 pad lengths long and a housing a little wider than the
        fully open fingers."""
        if finger_length is None:
            finger_length = 1.5 * pad_length
        if housing is None:
            housing = (max_opening + 2 * finger_thickness + 0.01, max(pad_width, 0.06), 0.10)
        return cls(
            name,
            max_opening,
            pad_length,
            pad_width,
            finger_thickness,
            finger_length,
            tuple(float(h) for h in housing),
            max_force,
            width_margin,
        )

    @property
    def tip_offset(self) -> float:
        """Distance along +z_G from the origin of G to the fingertips."""
        return 0.5 * self.pad_length

    @property
    def length(self) -> float:
        """From the back of the housing to the fingertips."""
        return self.finger_length + self.housing[2]

    @property
    def bounding_radius(self) -> float:
        """Radius about the origin of G of a sphere that holds the open hand."""
        half_x = 0.5 * max(self.housing[0], self.max_opening + 2 * self.finger_thickness)
        half_y = 0.5 * max(self.housing[1], self.pad_width)
        back = self.length - self.tip_offset
        return float(np.sqrt(half_x**2 + half_y**2 + max(back, self.tip_offset) ** 2))

    def pregrasp_opening(self, width: float) -> float:
        """Opening used on approach for an object ``width`` wide (clamped to the stroke)."""
        return float(min(self.max_opening, width + self.width_margin))

    def hand_boxes(self, openings, shift: float = 0.0):
        """The finger and housing boxes in G, vectorised over openings.

        ``openings`` (n,) pad openings (m); ``shift`` moves the hand along z_G
        (negative: backed off from the object).  Returns ``(centres, half)``,
        each (n, 3, 3): rows of axis 1 are the left finger, the right finger and
        the housing; columns x, y, z.  The single source of the hand's shape.
        """
        o = np.atleast_1d(np.asarray(openings, dtype=float))
        n = o.shape[0]
        t = self.finger_thickness
        tip = shift + self.tip_offset
        hx, hy, hz = self.housing
        centres = np.zeros((n, 3, 3))
        centres[:, 0, 0] = -(0.5 * o + 0.5 * t)
        centres[:, 1, 0] = 0.5 * o + 0.5 * t
        centres[:, :2, 2] = tip - 0.5 * self.finger_length
        centres[:, 2, 2] = tip - self.finger_length - 0.5 * hz
        half = np.empty((n, 3, 3))
        half[:, :2] = (0.5 * t, 0.5 * self.pad_width, 0.5 * self.finger_length)
        half[:, 2] = (0.5 * hx, 0.5 * hy, 0.5 * hz)
        return centres, half

    def collision_boxes(self, opening: float, shift: float = 0.0) -> list[Box]:
        """The hand's boxes in G with the pads ``opening`` apart (:meth:`hand_boxes`), one by one.

        ``shift`` moves the hand along z_G (negative: backed off from the object).
        Order: left finger, right finger, housing, closing region.
        """
        centres, half = self.hand_boxes([opening], shift)
        names = ("finger_left", "finger_right", "housing")
        boxes = [Box(name, centres[0, k], half[0, k]) for k, name in enumerate(names)]
        boxes.append(
            Box(
                "closing_region",
                np.array([0.0, 0.0, shift]),
                np.array([0.5 * opening, 0.5 * self.pad_width, 0.5 * self.pad_length]),
            )
        )
        return boxes

    def with_(self, **changes) -> GripperSpec:
        """A copy with some fields changed (e.g. ``AG95.with_(max_force=80)``)."""
        return replace(self, **changes)


# DH-Robotics AG-95: 0-95 mm stroke, 29 mm wide pads, housing 93 x 67 x 135 mm,
# grip force 45-160 N.
AG95 = GripperSpec(
    name="ag95",
    max_opening=0.095,
    pad_length=0.040,
    pad_width=0.029,
    finger_thickness=0.010,
    finger_length=0.060,
    housing=(0.093, 0.067, 0.135),
    max_force=160.0,
)

# Robotiq 2F-85: 0-85 mm stroke, pads 22 x 6.35 x 37.5 mm (width x thickness x
# length), grip force 20-235 N; the housing box approximates the 2F-85 body.
ROBOTIQ_2F85 = GripperSpec(
    name="robotiq_2f85",
    max_opening=0.085,
    pad_length=0.0375,
    pad_width=0.022,
    finger_thickness=0.00635,
    finger_length=0.060,
    housing=(0.085, 0.075, 0.100),
    max_force=235.0,
)

# Robotiq 2F-140: 0-140 mm stroke, grip force 10-125 N (Robotiq, "2F-85 & 2F-140
# Instruction Manual", section 6, Specifications).  Pads 27 x 65 x 7.5 mm (width x
# length x thickness: the `inner_finger_pad` box of Robotiq's own description,
# ros-industrial/robotiq, robotiq_2f_140_gripper_visualization/urdf/
# robotiq_arg2f_140_model_macro.xacro).  By that description's kinematics the
# open fingertips are 0.21 m from the base of the body; the housing box
# approximates the 2F-85/2F-140 body (the same part) widened to cover the open
# linkage, and the fingers the 0.11 m in front of it.  No Drake model yet: the
# simulated stations use ag95 or robotiq_2f85.
ROBOTIQ_2F140 = GripperSpec(
    name="robotiq_2f140",
    max_opening=0.140,
    pad_length=0.065,
    pad_width=0.027,
    finger_thickness=0.0075,
    finger_length=0.110,
    housing=(0.160, 0.075, 0.100),
    max_force=125.0,
)

GRIPPERS: dict[str, GripperSpec] = {g.name: g for g in (AG95, ROBOTIQ_2F85, ROBOTIQ_2F140)}


def gripper_by_name(name: str) -> GripperSpec:
    """The preset called ``name`` (``"ag95"`` or ``"robotiq_2f85"``)."""
    key = name.lower().replace("-", "_")
    if key not in GRIPPERS:
        raise ValueError(f"unknown gripper {name!r}; presets: {sorted(GRIPPERS)}")
    return GRIPPERS[key]
