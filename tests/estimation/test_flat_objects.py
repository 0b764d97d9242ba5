"""A flat object (lower than ``flat_object_height`` above its support) is held by its tallest
part: the pads, which stop a few mm above the support, touch a mm or two of a scissors' blades
and most of its 8 mm rings (Table 2's scissors: 1 of 20 lifted by its middle)."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake import AG95, GraspEstimationError, GraspEstimator, GraspEstimatorParams
from egrasp_drake.estimation.frames import make_transform, transform_points
from egrasp_drake.estimation.synthetic import plane_patch
from tests.estimation.scenes import hand_clearance_above, hand_hits

#: the rings' centres in the scissors' frame (m; the pivot near x = -0.02, the blades to +x)
RINGS = ((-0.0785, 0.021), (-0.0785, -0.021))


def scissors_top(rng, density: float = 0.6e6) -> np.ndarray:
    """The top faces of a flat pair of scissors as a camera above sees them (its frame, the
    table at z = 0; ``density`` points per m^2): two rings 8 mm high (outer radius 19 mm,
    inner 11 mm), the arms and the blades about the pivot 5 mm (two layers), the blades
    beyond 2.5 mm (one)."""

    def rect(x0, x1, y0, y1, z):
        n = int(density * (x1 - x0) * (y1 - y0))
        return np.c_[rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), np.full(n, z)]

    parts = []
    for cx, cy in RINGS:
        p = rect(cx - 0.019, cx + 0.019, cy - 0.019, cy + 0.019, 0.008)
        r = np.hypot(p[:, 0] - cx, p[:, 1] - cy)
        parts.append(p[(r <= 0.019) & (r >= 0.011)])
    parts.append(rect(-0.060, -0.033, -0.007, 0.007, 0.005))
    parts.append(rect(-0.033, 0.020, -0.008, 0.008, 0.005))
    parts.append(rect(0.020, 0.097, -0.008, 0.008, 0.0025))
    return np.concatenate(parts)


def scissors_scene(seed: int, sigma: float = 0.005):
    """The scissors at a random yaw 0.5 m in front of the base with ``sigma`` of Gaussian noise
    on its points, and the table around it (not under it): (target, environment, X_WO)."""
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(0.0, 2.0 * np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    X_WO = make_transform(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), [0.5, 0.0, 0.0])
    obj = scissors_top(rng)
    target = transform_points(X_WO, obj) + rng.normal(0.0, sigma, obj.shape)
    table = plane_patch((0.5, 0.0, 0.0), (0, 0, 1), 0.6, 15000, rng)
    local = transform_points(np.linalg.inv(X_WO), table)
    under = (local[:, 0] > -0.1) & (local[:, 0] < 0.1) & (np.abs(local[:, 1]) < 0.042)
    return target, table[~under], X_WO


@pytest.mark.parametrize("seed", range(4))
def test_flat_scissors_are_held_by_their_rings(seed):
    target, env, X_WO = scissors_scene(seed)
    g = GraspEstimator(GraspEstimatorParams(gripper=AG95)).estimate(target, env, X_WB=np.eye(4))
    centre_O = transform_points(np.linalg.inv(X_WO), g.position[None])[0]
    # the closing line's middle over the rings (x from -97.5 to -59.5 mm), not the pivot or
    # the blades (x > -33 mm), and level: the pads across the rings' 8 mm
    assert -0.0975 <= centre_O[0] <= -0.055, centre_O
    assert abs(g.closing[2]) < np.sin(np.radians(3.0)), g.closing
    # wide enough for a ring across (38 mm), within the stroke
    assert 0.038 <= g.width <= AG95.max_opening + 1e-12
    # and the hand clear of the table and of every table point
    assert hand_clearance_above(g, [0.0, 0.0, 1.0]) > 0.0
    assert sum(hand_hits(g, env).values()) == 0


def test_flat_object_height_zero_takes_the_whole_first_and_is_checked():
    # the whole object first: the middle of the scissors, about the pivot, on most seeds
    centres = []
    for seed in range(4):
        target, env, X_WO = scissors_scene(seed)
        params = GraspEstimatorParams(gripper=AG95, flat_object_height=0.0)
        g = GraspEstimator(params).estimate(target, env, X_WB=np.eye(4))
        centres.append(transform_points(np.linalg.inv(X_WO), g.position[None])[0][0])
    assert sum(c > -0.04 for c in centres) >= 3, centres
    with pytest.raises(GraspEstimationError, match="flat_object_height"):
        GraspEstimatorParams(gripper=AG95, flat_object_height=-0.01).validate()


@pytest.mark.parametrize("seed", range(6))
def test_flat_scissors_are_held_across_both_rings(seed):
    # across the wide end, along the line of the rings' centres, the pads meet both rings'
    # full 8 mm; the diagonal closings of the footprint's parts run from a ring onto the 5 mm
    # arm beside the other, and did not lift the simulated scissors
    # (docs/results/table2.md: 36 of 36 reachable placements lifted across the rings; the
    # line 14.5 mm nearer the pivot than the rings' centres lifted 8 of 20)
    target, env, X_WO = scissors_scene(seed)
    g = GraspEstimator(GraspEstimatorParams(gripper=AG95)).estimate(target, env, X_WB=np.eye(4))
    R_OW = np.linalg.inv(X_WO)[:3, :3]
    centre_O = transform_points(np.linalg.inv(X_WO), g.position[None])[0]
    closing_O = R_OW @ g.closing
    assert abs(closing_O[1]) > np.cos(np.radians(10.0)), closing_O  # across the long axis
    assert -0.0975 <= centre_O[0] <= -0.068, centre_O  # the rings' centres at -78.5 mm
    assert abs(centre_O[1]) < 0.008, centre_O  # between the rings, each pad on one
    # the pads open past both rings (80 mm across), within the stroke
    assert 0.080 <= g.width <= AG95.max_opening + 1e-12
    assert hand_clearance_above(g, [0.0, 0.0, 1.0]) > 0.0
    assert sum(hand_hits(g, env).values()) == 0
    # the parts' grasps follow, for a validator that reaches none across the rings
    assert len(g.candidates) == GraspEstimatorParams().num_candidates


def test_a_flat_object_of_one_width_has_no_wide_end():
    from egrasp_drake.estimation.adaptive import _wide_end
    from egrasp_drake.estimation.hand import Surroundings

    rng = np.random.default_rng(0)
    # a ruler: 160 x 30 x 4 mm, the same width all along
    ruler = np.c_[
        rng.uniform(-0.08, 0.08, 3000), rng.uniform(-0.015, 0.015, 3000), np.full(3000, 0.004)
    ]
    table = plane_patch((0.0, 0.0, 0.0), (0, 0, 1), 0.5, 8000, rng)
    support = Surroundings.from_cloud(table, target=ruler)
    assert _wide_end(ruler, support, AG95, 0.0015, 0.0) is None
    # the scissors' rings are its wide end: across them, at their centres
    target, env, X_WO = scissors_scene(0, sigma=0.0)
    local = transform_points(np.linalg.inv(X_WO), target)
    support = Surroundings.from_cloud(transform_points(np.linalg.inv(X_WO), env), target=local)
    centre, closing, width = _wide_end(local, support, AG95, 0.0015, 0.0)
    assert abs(closing[1]) > np.cos(np.radians(3.0))
    assert abs(centre[0] + 0.0785) < 0.012 and abs(centre[1]) < 0.004, centre
    assert width == pytest.approx(0.080, abs=0.004)


def test_the_wide_end_is_held_at_the_middle_of_its_widest_stretch():
    # two rings side by side are about as wide over most of their diameter, and slabs a pad
    # wide blur that further: which slab is widest is the noise's choice.  Table 2's slips
    # (seeds 2 and 10, replayed) closed 6-14 mm off the rings' centres towards their outer
    # ends; the lifted ones within 3.4 mm.  The middle of the slabs within the noise of the
    # widest stays within 5 mm of the centres (40 seeds at 5 mm: -2.7 to +4.3 mm), where the
    # widest slab alone landed up to 12 mm off.
    from egrasp_drake.estimation.adaptive import _wide_end
    from egrasp_drake.estimation.hand import Surroundings

    offsets = []
    for seed in range(12):
        target, env, X_WO = scissors_scene(seed, sigma=0.005)
        local = transform_points(np.linalg.inv(X_WO), target)
        support = Surroundings.from_cloud(transform_points(np.linalg.inv(X_WO), env), target=local)
        centre, closing, _ = _wide_end(local, support, AG95, 0.0015, 0.005)
        assert abs(closing[1]) > np.cos(np.radians(5.0)), closing
        offsets.append(centre[0] + 0.0785)
    assert np.abs(offsets).max() < 0.005, np.round(1e3 * np.array(offsets), 1)
