"""The hand model's contract (estimation/hand.py), checked by brute force on the exact boxes."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake import AG95, ROBOTIQ_2F85
from egrasp_drake.estimation.hand import MAX_EXACT_POINTS, HandModel, Surroundings, fit_support
from egrasp_drake.estimation.synthetic import plane_patch, random_rotation

CLEARANCE = 0.0015


def points_in_hand(spec, R, origin, opening, points, inflate):
    """Brute force: how many points lie inside the (inflated) finger and housing boxes."""
    local = (points - origin) @ R
    return sum(int(b.contains(local, inflate).sum()) for b in spec.collision_boxes(opening)[:3])


def points_in_column(spec, R, origin, opening, points, inflate):
    """How many points lie between the fingers, over their length (the hand model keeps that
    space for the target too)."""
    local = (points - origin) @ R
    tip = spec.tip_offset
    return int(
        np.sum(
            (np.abs(local[:, 0]) <= 0.5 * opening + inflate)
            & (np.abs(local[:, 1]) <= 0.5 * spec.pad_width + inflate)
            & (local[:, 2] <= tip + inflate)
            & (local[:, 2] >= tip - spec.finger_length - inflate)
        )
    )


def lowest_corner(spec, R, origin, opening, normal, offset):
    centres, half = spec.hand_boxes([opening])
    signs = np.array(
        [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float
    )
    corners = (centres[0][:, None, :] + signs[None] * half[0][:, None, :]).reshape(
        -1, 3
    ) @ R.T + origin
    return float((corners @ normal + offset).min())


def random_hands(rng, n, spec):
    R = np.stack([random_rotation(rng) for _ in range(n)])
    origins = rng.uniform([-0.1, -0.1, 0.18], [0.1, 0.1, 0.3], size=(n, 3))
    openings = rng.uniform(0.01, spec.max_opening, n)
    return R, origins, openings


@pytest.mark.parametrize("spec", [ROBOTIQ_2F85, AG95])
def test_a_hand_that_passes_holds_no_point_and_stays_above_the_plane(spec):
    rng = np.random.default_rng(0)
    clutter = rng.uniform([-0.15, -0.15, 0.0], [0.15, 0.15, 0.35], size=(40, 3))
    surroundings = Surroundings(clutter, np.zeros(len(clutter)), np.array([0.0, 0.0, 1.0]), 0.0)
    hand = HandModel(spec, CLEARANCE)
    R, origins, openings = random_hands(rng, 400, spec)
    ok, why = hand.test(R, origins, openings, surroundings)
    assert 20 < ok.sum() < 380, ok.sum()  # both verdicts occur: the test decides something
    for k in range(len(R)):
        inside = points_in_hand(spec, R[k], origins[k], openings[k], clutter, CLEARANCE)
        low = lowest_corner(spec, R[k], origins[k], openings[k], np.array([0, 0, 1.0]), 0.0)
        if ok[k]:
            assert inside == 0 and low >= CLEARANCE - 1e-12, (k, inside, low)
        else:
            # every refusal has a real cause: a point in the hand or between its fingers, the
            # support, or its far side
            between = points_in_column(spec, R[k], origins[k], openings[k], clutter, CLEARANCE)
            assert inside + between > 0 or low < CLEARANCE or R[k][2, 2] > 0, (k, why[k])


def test_columns_make_what_rests_on_the_support_solid():
    # one point 8 cm up: the column below it (down to the table) is an obstacle, not just the point
    top = np.array([[0.0, 0.0, 0.08]])
    surroundings = Surroundings(top, np.array([0.08]), np.array([0.0, 0.0, 1.0]), 0.0)
    hand = HandModel(ROBOTIQ_2F85, CLEARANCE)
    # a hand from the side, closing downwards (its housing clear of the table): both fingers
    # pass through the column, the upper one at 7.3 cm, just below the point
    x, z = np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0])  # closing down, approach along +x
    R = np.column_stack((x, np.cross(z, x), z))
    opening = 0.04
    # the left finger sits at x_G = -(o/2 + t/2): in W, +z by that much above the origin
    # +x_G points down: the left finger is o/2 + t/2 above the origin, the right one as far below
    origin = np.array([0.0, 0.0, 0.05])
    ok, _ = hand.test(R[None], origin[None], [opening], surroundings)
    assert not ok[0]
    point_only = Surroundings(top, np.zeros(1), np.array([0.0, 0.0, 1.0]), 0.0)
    assert hand.test(R[None], origin[None], [opening], point_only)[0][0]


def test_free_shift_is_the_deepest_passing_depth():
    rng = np.random.default_rng(1)
    spec = ROBOTIQ_2F85
    hand = HandModel(spec, CLEARANCE)
    clutter = rng.uniform([-0.12, -0.12, 0.02], [0.12, 0.12, 0.2], size=(1500, 3))
    surroundings = Surroundings(clutter, np.zeros(len(clutter)), np.array([0.0, 0.0, 1.0]), 0.0)
    R, origins, openings = random_hands(rng, 200, spec)
    R[:, :, 2] = np.where(R[:, 2:3, 2] > 0, -R[:, :, 2], R[:, :, 2])  # approaches from above
    R[:, :, 1] = np.cross(R[:, :, 2], R[:, :, 0])
    s_hi, s_lo = np.zeros(len(R)), np.full(len(R), -0.08)
    s = hand.free_shift(R, origins, openings, surroundings, s_hi, s_lo)
    found = np.isfinite(s)
    assert 10 < found.sum() < 190
    moved = origins + np.nan_to_num(s)[:, None] * R[:, :, 2]
    ok, _ = hand.test(R, moved, openings, surroundings)
    assert ok[found].all()
    # 0.5 mm deeper (when below s_hi) the hand no longer passes: s is the deepest free depth
    deeper = found & (s < s_hi - 5e-4)
    ok2, _ = hand.test(
        R[deeper], moved[deeper] + 5e-4 * R[deeper][:, :, 2], openings[deeper], surroundings
    )
    assert not ok2.any()
    # and none is free where free_shift says so: at every 2 mm on [s_lo, s_hi]
    for k in np.flatnonzero(~found)[:40]:
        for d in np.arange(s_lo[k], s_hi[k] + 1e-9, 0.002):
            assert not hand.test(
                R[k][None], (origins[k] + d * R[k][:, 2])[None], [openings[k]], surroundings
            )[0][0]


def test_an_approach_from_the_far_side_of_the_support_is_refused():
    hand = HandModel(ROBOTIQ_2F85, CLEARANCE)
    surroundings = Surroundings(np.zeros((0, 3)), np.zeros(0), np.array([0.0, 0.0, 1.0]), 0.0)
    up = np.column_stack(([1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]))  # approach +z: from below
    ok, why = hand.test(up[None], np.array([[0.0, 0.0, 0.5]]), [0.05], surroundings)
    assert not ok[0] and "far side" in why[0]


def test_noise_of_the_support_is_explained_but_a_low_obstacle_is_not():
    rng = np.random.default_rng(2)
    sigma = 0.003
    table = plane_patch((0, 0, 0), (0, 0, 1), 0.4, 40000, rng)
    table[:, 2] += rng.normal(scale=sigma, size=len(table))
    # an 8 mm high plate (below 4 sigma = 12 mm, the band) 5 cm away, seen with the same noise
    plate = np.column_stack(
        (rng.uniform(0.04, 0.09, 800), rng.uniform(-0.03, 0.03, 800), np.full(800, 0.008))
    )
    plate[:, 2] += rng.normal(scale=sigma, size=len(plate))
    target = np.column_stack(
        (rng.uniform(-0.02, 0.02, 500), rng.uniform(-0.02, 0.02, 500), rng.uniform(0, 0.05, 500))
    )
    s = Surroundings.from_cloud(np.concatenate((table, plate)), target=target, clearance=CLEARANCE)
    assert s.has_plane and abs(s.noise - sigma) < 0.001 and s.band >= 4 * 0.002
    near_plate = (
        (s.points[:, 0] > 0.035) & (s.points[:, 0] < 0.095) & (np.abs(s.points[:, 1]) < 0.035)
    )
    assert near_plate.sum() > 50  # the plate is kept, as columns
    assert (~near_plate).sum() < 20  # the table's own noise is not
    # a hand whose fingertips would go down beside the target onto the plate cannot
    hand = HandModel(ROBOTIQ_2F85, CLEARANCE)
    down = np.column_stack(([0.0, 1.0, 0], [1.0, 0, 0], [0, 0, -1.0]))
    tip = ROBOTIQ_2F85.tip_offset
    ok, _ = hand.test(down[None], np.array([[0.065, 0.0, tip + 0.003]]), [0.02], s)
    assert not ok[0]


def test_many_points_without_a_support_keep_every_occupied_cell():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.1, 0.1, size=(MAX_EXACT_POINTS + 5000, 3))
    s = Surroundings.from_cloud(pts, support=None)
    assert len(s.points) < len(pts) and s.inflation > 0
    # every point lies within the inflation of a kept cell centre
    from scipy.spatial import cKDTree

    d, _ = cKDTree(s.points).query(pts)
    assert d.max() <= s.inflation + 1e-12


def test_support_fit_ignores_a_taller_neighbour_and_refits_to_the_table():
    rng = np.random.default_rng(4)
    table = plane_patch((0, 0, 0.7), (0, 0, 1), 0.4, 3000, rng)
    box_top = plane_patch((0.1, 0, 0.82), (0, 0, 1), 0.12, 6000, rng)  # more points than the table
    target = rng.uniform([-0.03, -0.03, 0.7], [0.03, 0.03, 0.76], size=(400, 3))
    fit = fit_support(np.concatenate((table, box_top)), (0, 0, 1), target)
    assert fit is not None
    assert abs(fit.offset + 0.7) < 1e-4 and fit.normal[2] > 1 - 1e-8


@pytest.mark.parametrize(
    "up, needle",
    [
        (np.zeros((500, 3)), r"shape \(500, 3\)"),  # a cloud passed where the up axis goes
        ((0.0, 0.0, 0.0), r"nonzero"),
        ((0.0, np.nan, 1.0), r"\[0.0, nan, 1.0\]"),
        ((0.0, 1.0), r"shape \(2,\)"),
    ],
)
def test_a_bad_up_axis_is_refused_by_name(up, needle):
    # (a cloud given as ``up`` once reached the compiled RANSAC as a numba typing error)
    from egrasp_drake import GraspEstimationError

    rng = np.random.default_rng(0)
    table = plane_patch((0.5, 0.0, 0.0), (0, 0, 1), 0.6, 2000, rng)
    with pytest.raises(GraspEstimationError, match="up must be a finite nonzero 3-vector") as e:
        Surroundings.from_cloud(table, up)
    assert e.match(needle)
    with pytest.raises(GraspEstimationError, match=needle):
        fit_support(table, up)
