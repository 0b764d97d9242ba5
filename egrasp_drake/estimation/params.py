"""The estimator's parameters: :class:`GraspEstimatorParams` (and the paper's pitch Gaussian)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from egrasp_drake.estimation.ellipsoid import FIT_METHODS
from egrasp_drake.estimation.errors import GraspEstimationError
from egrasp_drake.estimation.grasp_types import ApproachCone
from egrasp_drake.estimation.gripper import AG95, GripperSpec

#: the estimator's two modes: the paper's method as printed, and the project's
MODES = ("adaptive", "paper")


@dataclass
class GraspEstimatorParams:
    """Parameters of :class:`GraspEstimator` (SI units, radians).

    Pitch Gaussian (paper eq. in 2.3.2):
    ``theta(h, d) = theta0 * exp(-(d-d0)^2/(2 sigma_d^2) - (h-h0)^2/(2 sigma_h^2))``
    with d the target's horizontal distance from the arm base and h its height
    above it.  The paper gives no values; the defaults suit a 1.3 m-reach arm
    on a table at base height: theta is 70 deg at 0.5 m, 55 deg at 0.8 m and
    26 deg at 1.2 m (steep near the base, flatter far out so the arm can
    reach).  For a short arm such as the Elfin5 (0.8 m reach) use d0 = 0.3,
    sigma_d = 0.35.
    """

    gripper: GripperSpec = AG95
    mode: str = "adaptive"
    fit_method: str = "auto"
    theta0: float = np.radians(70.0)
    d0: float = 0.5
    h0: float = 0.0
    sigma_d: float = 0.5
    sigma_h: float = 0.4
    neighbourhood_radius: float = 0.05
    yaw_samples: int = 36
    closing_step: float = np.radians(22.5)
    approach_cone: ApproachCone | None = None
    num_candidates: int = 5
    # single views: extrude the target down to a support plane it rests on
    complete_to_support: bool = True
    # single views seen from a known camera (estimate(..., X_WC=)): mirror a round object's
    # front arcs behind their centres (estimation.completion.mirror_hidden_back)
    complete_hidden_back: bool = True
    # the target's lowest visible point may lie this far below the plane (noise)
    support_gap: float = -0.02
    max_support_gap: float = 0.30
    # a support plane noisier than this is not used to complete a single view
    max_support_noise: float = 0.012
    # adaptive cost weights: J in units of neighbourhood_radius^2, |pitch error|
    # in units of pitch_tolerance, approach towards the base (0-1), width / opening.
    weight_variance: float = 1.0
    weight_pitch: float = 0.1
    pitch_tolerance: float = np.radians(45.0)
    weight_base: float = 0.5
    weight_width: float = 0.1
    # the hand test (hand.HandModel): clearance around the hand's boxes and above the support
    collision_clearance: float = 0.0015
    # a support's normal lies within this of the base's up axis
    max_support_tilt: float = np.radians(60.0)
    min_pad_overlap: float = 0.5
    # adaptive: move the hand along y_G (up to a pad width) to the middle of the
    # target in the pads' depth band before the collision test
    recentre_pads: bool = True
    # a whole object's hand more than a pad length above (or below) the object's centre is
    # placed again over the centre (AdaptivePlanner._over_centre): a standing bottle's hand,
    # 10 cm above it, tilted 9 deg and moved onto the seen front of its neck, sat 1-2 cm off
    # its axis
    hold_over_centre: bool = True
    # adaptive: a grasp of a part, or of an object lower than a pad is long, comes within
    # this of the support's normal
    part_max_tilt: float = np.radians(30.0)
    # near the support, the pads reach at least this far up the object above the fingertips
    min_contact_height: float = 0.003
    # adaptive: an object standing lower than this many pad lengths above its support is held
    # with a level closing direction (and an approach within part_max_tilt of the support's
    # normal): a closing tilted across a low object puts one pad above it
    low_object_pads: float = 1.25
    # adaptive: where no level closing of a low object's whole fits (a gamepad's 68 mm body
    # between its 96 mm of grips, at the 2F-85's 85 mm), its closings within 10 deg of level
    # are tried, then its parts, and its tilted closings (which put one pad above it) only
    # where no part has a grasp (a glasses case at high noise).  False: every closing of the
    # whole first, tilted or not
    low_tilted_last: bool = True
    # adaptive, the whole object: its points scatter about its surface by the sensor's noise
    # (Surroundings.height_noise), so the outermost lie beyond it; the fingers' sweep may take
    # in this many noise widths of them (at least the points' spread about the ellipsoid)
    target_noise_sweep: float = 2.0
    # adaptive: measure the sensor's noise on the target (Surroundings.height_noise) and allow
    # for it (in the sweep above, the low-object test and how deep a low object is held);
    # False: take the points as they are
    noise_aware: bool = True
    # adaptive, the whole object: open the pre-grasp this much (at most 0.3 times the object's
    # width) wider than the width and margin ask, within the stroke, for a centre a single view
    # puts off the object's axis
    extra_opening: float = 0.02
    # adaptive, parts of the footprint (no grasp of the whole): the cost of a part lower than
    # 1 cm grows by this times the fraction of the centimetre it lacks
    weight_low_part: float = 1.0
    # adaptive: an object lower than this above its support (a flat one: scissors, a phone) is
    # held by a part first (the footprint's parts, the tallest ranked first by weight_low_part:
    # a ring, the pivot), the whole only when no part has a grasp: across its middle the pads,
    # which stop a few mm above the support, touch a mm or two of it; 0: the whole first
    flat_object_height: float = 0.010
    # adaptive: a flat object with a distinctly wide end (the scissors' rings) is held across
    # that end first, the pads on its two sides (adaptive._wide_end); False: its parts only
    flat_wide_end: bool = True
    # adaptive: the execution's pregrasp stands this far back along the approach from the grasp
    # (GraspValidatorParams.pregrasp_distance; the pick passes its own), and the hand must not
    # touch the target there: the fingertips go no deeper than this less pregrasp_clearance
    # beyond the near side of what lies between the pads.  A protocol that fails a contact at
    # the pregrasp (VGN's 5 cm) needs it; at the pick's 10 cm the fingers' length decides first.
    # 0: no limit
    pregrasp_distance: float = 0.10
    pregrasp_clearance: float = 0.01
    # paper mode: where the paper's steps end with the fingers closing steeper than 45 deg on
    # the support, take them from the frame closing across the middle axis (paper.paper_grasp);
    # False: the paper's frame always
    paper_level_closing: bool = True

    def validate(self) -> None:
        """Raise :class:`GraspEstimationError` naming the first parameter out of range."""
        if self.mode not in MODES:
            raise GraspEstimationError(f"unknown mode {self.mode!r}; choose one of {MODES}")
        if not isinstance(self.gripper, GripperSpec):
            raise GraspEstimationError(
                f"gripper must be a GripperSpec, got {type(self.gripper).__name__}"
            )
        if self.approach_cone is not None and not isinstance(self.approach_cone, ApproachCone):
            raise GraspEstimationError(
                f"approach_cone must be an ApproachCone or None, got {self.approach_cone!r}"
            )
        # (name, low, high, low included): every real parameter is finite and in its range
        ranges = {
            "theta0": (-np.pi / 2, np.pi / 2, True),
            "d0": (-10.0, 10.0, True),
            "h0": (-10.0, 10.0, True),
            "sigma_d": (0.0, 10.0, False),
            "sigma_h": (0.0, 10.0, False),
            "neighbourhood_radius": (0.0, 1.0, True),
            "closing_step": (np.radians(1.0), np.pi / 2, True),
            "support_gap": (-0.5, 0.5, True),
            "max_support_gap": (0.0, 2.0, True),
            "max_support_noise": (0.0, 0.1, True),
            "weight_variance": (0.0, 1e3, True),
            "weight_pitch": (0.0, 1e3, True),
            "pitch_tolerance": (0.0, np.pi, False),
            "weight_base": (0.0, 1e3, True),
            "weight_width": (0.0, 1e3, True),
            "collision_clearance": (0.0, 0.05, True),
            "max_support_tilt": (0.0, np.pi / 2, False),
            "min_pad_overlap": (0.0, 1.0, True),
            "part_max_tilt": (0.0, np.pi, True),
            "min_contact_height": (0.0, 0.05, True),
            "low_object_pads": (0.0, 10.0, True),
            "target_noise_sweep": (0.0, 5.0, True),
            "extra_opening": (0.0, 0.2, True),
            "weight_low_part": (0.0, 1e3, True),
            "flat_object_height": (0.0, 0.05, True),
            "pregrasp_distance": (0.0, 1.0, True),
            "pregrasp_clearance": (0.0, 0.05, True),
        }
        for key, (lo, hi, closed) in ranges.items():
            v = getattr(self, key)
            ok = (
                isinstance(v, (int, float, np.floating, np.integer))
                and not isinstance(v, bool)
                and np.isfinite(v)
            )
            if not ok or not ((lo <= v if closed else lo < v) and v <= hi):
                raise GraspEstimationError(
                    f"{key} = {v!r} is out of range: expected a finite number in "
                    f"{'[' if closed else '('}{lo:.4g}, {hi:.4g}]"
                )
        if 0.0 < self.pregrasp_distance <= self.pregrasp_clearance:
            raise GraspEstimationError(
                f"pregrasp_distance = {self.pregrasp_distance!r} must exceed pregrasp_clearance "
                f"= {self.pregrasp_clearance!r} (or be 0: no limit): the fingertips could not "
                "pass the target's near side"
            )
        for key in (
            "complete_to_support",
            "complete_hidden_back",
            "recentre_pads",
            "hold_over_centre",
            "paper_level_closing",
            "noise_aware",
            "flat_wide_end",
            "low_tilted_last",
        ):
            v = getattr(self, key)
            if not isinstance(v, (bool, np.bool_)):
                raise GraspEstimationError(f"{key} = {v!r} must be True or False")
        for key, lo, hi in (("yaw_samples", 4, 720), ("num_candidates", 1, 100)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                raise GraspEstimationError(f"{key} = {v!r} must be an integer in [{lo}, {hi}]")
        if self.fit_method not in FIT_METHODS:
            raise GraspEstimationError(
                f"unknown fit_method {self.fit_method!r}; choose one of {FIT_METHODS}"
            )

    def pitch_angle(self, d: float, h: float) -> float:
        """theta(h, d) of the paper's 2-D Gaussian, radians."""
        return float(
            self.theta0
            * np.exp(
                -((d - self.d0) ** 2) / (2 * self.sigma_d**2)
                - ((h - self.h0) ** 2) / (2 * self.sigma_h**2)
            )
        )
