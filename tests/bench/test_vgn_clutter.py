"""Clutter removal by the VGN / GIGA protocol (sim/benchmarks/vgn_packed.yaml, vgn_pile.yaml;
egrasp_drake/apps/vgn_clutter.py): the Dex-Net depth noise's statistics, the packed
placement's no-touch rule and its try count, the pile's drop ranges, the retreat rule, the
round-end rules, GSR / DR in the report, the grid file's errors, and one short simulated
round through ``egrasp bench`` and ``egrasp report``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from egrasp_drake.systems import models
from tests.bench.conftest import ROOT, bench_short_grid, db_rows, egrasp

# ---------------------------------------------------------------------------
# the depth noise


def test_the_gamma_scale_is_one_draw_an_image_with_mean_1_and_spread_1_over_sqrt_1000():
    from egrasp_drake.systems.depth_noise import DexNetDepthNoise

    noise = DexNetDepthNoise(gp_probability=0.0)
    depth = np.full((48, 64), 0.6, np.float32)
    depth[:5, :5] = 0.0  # invalid pixels stay invalid
    rng = np.random.default_rng(5)
    scales = []
    for _ in range(4000):
        out = noise.apply(depth, seed=rng)
        assert np.all(out[:5, :5] == 0.0)
        valid = out[5:, 5:]
        assert np.ptp(valid) < 1e-6  # one factor for the whole image, no field
        scales.append(float(valid[0, 0]) / 0.6)
    scales = np.array(scales)
    assert abs(scales.mean() - 1.0) < 0.002  # k theta = 1
    assert abs(scales.std() - 1 / math.sqrt(1000)) < 0.003  # sqrt(k) theta = 0.0316


def test_the_gaussian_field_is_5_mm_at_quarter_resolution_half_the_time():
    from egrasp_drake.systems.depth_noise import DexNetDepthNoise

    noise = DexNetDepthNoise()
    rng = np.random.default_rng(7)
    with_field = 0
    for _ in range(400):
        scale, field = noise.draw((48, 64), rng)
        if field is not None:
            with_field += 1
            assert field.shape == (48, 64)
    assert 160 <= with_field <= 240  # p = 1/2 (binomial, 400 draws: +-4 sigma)
    # the field alone (no scale error): a 5 mm Gaussian at 120 x 160, upsampled cubic
    only = DexNetDepthNoise(gamma_shape=1e12, gamma_scale=1e-12, gp_probability=1.0)
    depth = np.full((480, 640), 0.6, np.float32)
    residual = only.apply(depth, seed=11).astype(float) - 0.6
    assert 0.003 < residual.std() < 0.0055
    assert abs(residual.mean()) < 5e-4
    # correlated over neighbouring pixels (white noise would not be), not over 40 pixels
    near = np.corrcoef(residual[:, :-1].ravel(), residual[:, 1:].ravel())[0, 1]
    far = np.corrcoef(residual[:, :-40].ravel(), residual[:, 40:].ravel())[0, 1]
    assert near > 0.8 and abs(far) < 0.1
    with pytest.raises(ValueError, match="gp_probability"):
        DexNetDepthNoise(gp_probability=1.5)
    from egrasp_drake.systems.depth_noise import make_depth_noise

    with pytest.raises(ValueError, match="'gauss'"):
        make_depth_noise("gauss")


# ---------------------------------------------------------------------------
# placement


def _settings(**kw):
    from egrasp_drake.apps.bench.grid import VgnSettings

    return VgnSettings(**{"mode": "packed", **kw})


def _pool():
    from egrasp_drake.systems import models

    names = ["apple", "banana", "bottle", "box", "can", "cup", "glasses_case", "glue", "mouse"]
    return names, {n: models.OBJECTS[n] for n in names}


def test_packed_placements_never_touch_and_the_tries_are_counted():
    from egrasp_drake.apps.vgn_clutter import footprints_touch, place_packed

    pool, specs = _pool()
    ws = _settings()
    touches = footprints_touch(specs)
    counts = []
    for seed in range(40):
        calls = []

        def logged(name, X, placed, calls=calls):
            calls.append(len(placed))
            return touches(name, X, placed)

        poses, tries, rejected = place_packed(pool, specs, ws, np.random.default_rng(seed), logged)
        assert tries == len(calls) <= 12 and rejected == tries - len(poses)
        assert len(poses) == 5 or tries == 12  # stops at 5 objects or 12 tries
        names = list(poses)
        for i, a in enumerate(names):
            p = poses[a].translation()
            assert 0.45 + 0.08 <= p[0] <= 0.45 + 0.22 and -0.15 + 0.08 <= p[1] <= -0.15 + 0.22
            assert p[2] == pytest.approx(specs[a].rest_height + 0.002)  # upright
            assert poses[a].rotation().matrix()[2, 2] == pytest.approx(1.0)
            others = {b: poses[b] for b in names[:i]}
            assert not touches(a, poses[a], others)
        counts.append(len(poses))
    assert min(counts) >= 1 and max(counts) > min(counts)
    # every try rejected: nothing placed after the 12 tries; none: 5 objects in 5 tries
    poses, tries, rejected = place_packed(
        pool, specs, ws, np.random.default_rng(0), lambda *a: True
    )
    assert (poses, tries, rejected) == ({}, 12, 12)
    poses, tries, rejected = place_packed(
        pool, specs, ws, np.random.default_rng(0), lambda *a: False
    )
    assert (len(poses), tries, rejected) == (5, 5, 0)


def test_the_shape_test_sees_touching_objects_and_not_apart_ones():
    from pydrake.math import RigidTransform

    from egrasp_drake.apps.vgn_clutter import drop_scene
    from egrasp_drake.systems.scenario import load_scenario

    sc = load_scenario(ROOT / "sim" / "vgn_clutter.yaml")
    scene = drop_scene(sc, _settings())
    X = RigidTransform([0.6, 0.0, 0.063])
    assert scene.touches("can", RigidTransform([0.65, 0.0, 0.063]), {"bottle": X})
    assert not scene.touches("can", RigidTransform([0.75, 0.0, 0.063]), {"bottle": X})


def test_pile_drops_are_20_cm_up_over_the_middle_third_with_random_rotations():
    from egrasp_drake.apps.vgn_clutter import pile_drops

    pool, _ = _pool()
    ws = _settings(mode="pile")
    zs, xs = [], []
    for seed in range(30):
        drops = pile_drops(pool, ws, np.random.default_rng(seed), top=0.0)
        assert len(drops) == 5 and len(set(drops)) == 5  # five different objects
        for X in drops.values():
            p = X.translation()
            assert 0.45 + 0.10 <= p[0] <= 0.45 + 0.20 and -0.15 + 0.10 <= p[1] <= -0.15 + 0.20
            zs.append(p[2])
            xs.append(X.rotation().matrix()[:, 2])
    assert np.allclose(zs, 0.20)
    z_axes = np.array(xs)
    assert abs(z_axes.mean(axis=0)).max() < 0.2  # the object's z points anywhere
    assert z_axes[:, 2].min() < -0.5 and z_axes[:, 2].max() > 0.5


def test_the_retreat_is_vertical_from_the_side_and_back_along_the_approach_from_above():
    from pydrake.math import RigidTransform, RollPitchYaw

    from egrasp_drake.systems.validation import retreat_pose

    def approach(deg_from_down):  # z_G turned from -z_W towards +x_W
        return RigidTransform(RollPitchYaw(0, math.pi - math.radians(deg_from_down), 0), [0, 0, 0])

    for deg, expect in ((0, [0, 0, 0.1]), (45, None), (70, [0, 0, 0.1]), (90, [0, 0, 0.1])):
        X = approach(deg)
        p = retreat_pose(X, 0.1, "vgn").translation()
        if expect is None:  # back along the approach: -z_G
            expect = -0.1 * X.rotation().col(2)
        assert np.allclose(p, expect, atol=1e-9), deg
        assert np.allclose(retreat_pose(X, 0.1).translation(), [0, 0, 0.1])
    with pytest.raises(ValueError, match="'sideways'"):
        retreat_pose(approach(0), 0.1, "sideways")


# ---------------------------------------------------------------------------
# the round's end and the rates


def test_a_round_ends_cleared_after_two_failures_on_an_empty_view_or_without_a_grasp():
    from egrasp_drake.apps.vgn_clutter import end_reason

    assert end_reason(3, 0, 2, 3, True) == ""
    assert end_reason(3, 1, 2, 3, True) == ""  # one failure: go on
    assert end_reason(3, 2, 2, 3, True) == "failures"
    assert end_reason(0, 2, 2, 0, False) == "cleared"
    assert end_reason(2, 0, 2, 0, True) == "empty_cloud"
    assert end_reason(2, 1, 2, 2, False) == "no_grasp"
    assert end_reason(2, 2, 3, 2, True) == ""  # max_failures is the grid's


def _round(placed, outcomes, end):
    attempts = [{"outcome": o, "target": "x", "model": "x"} for o in outcomes]
    return {
        "n_placed": placed,
        "n_attempts": len(outcomes),
        "n_cleared": outcomes.count("success"),
        "attempts": attempts,
        "end": end,
        "left_workspace": [],
        "planner_skips": 1,
        "tries": 7,
    }


def test_gsr_and_dr_are_pooled_over_rounds_in_the_rates_and_the_report():
    from egrasp_drake.apps.bench.report import _vgn_section, vgn_table
    from egrasp_drake.apps.vgn_clutter import vgn_rates

    rounds = [
        _round(5, ["success"] * 5, "cleared"),
        _round(4, ["success", "execution", "pregrasp_contact"], "failures"),
        _round(3, ["slip", "success"], "no_grasp"),
    ]
    r = vgn_rates(rounds)
    assert (r["successes"], r["attempts"], r["placed"]) == (7, 10, 12)
    assert r["gsr"] == pytest.approx(0.7) and r["dr"] == pytest.approx(7 / 12)
    rows = [
        {"method": "adaptive", "outcome": "incomplete", "result_json": json.dumps(x), "t_cpu": 9.0}
        for x in rounds
    ] + [
        {"method": "adaptive", "outcome": "error", "result_json": None, "t_cpu": 1.0}
        | {"cell": "arm/ws/0mm", "idx": 3, "reason": "RuntimeError: boom"}
    ]
    t = vgn_table(rows)["adaptive"]
    assert (t["rounds"], t["errors"], t["attempts"], t["successes"]) == (4, 1, 10, 7)
    assert t["ends"] == {"cleared": 1, "failures": 1, "no_grasp": 1}
    spec = {"scenario": "vgn_clutter.yaml", "vgn": _settings().__dict__}
    out = []
    md = "\n".join(_vgn_section("g", rows, ["adaptive"], spec, out))
    assert "7/10 = 70.0 % [39.7-89.2]" in md  # GSR, Wilson 95 %
    assert "7/12 = 58.3 % [32.0-80.7]" in md  # DR
    assert "| published: VGN | 100 x 5 seeds | (5 a round) | - | 74.5 % | 79.2 % |" in md
    assert out[0]["gsr_pct"] == 70.0 and out[0]["attempts_pregrasp_contact"] == 1
    assert out[0]["end_failures"] == 1
    assert "`adaptive/arm/ws/0mm/3`: RuntimeError: boom" in md  # (not in the rates)


# ---------------------------------------------------------------------------
# the grid file


GRID = f"""
name: vgn_short
scenario: {ROOT / "sim" / "vgn_clutter.yaml"}
trials: 1
methods: [adaptive]
distances:
  - {{name: ws, min: 0.4, max: 0.9}}
noise_mm: [0]
success_height: 0.04
lift_height: 0.10
hold_time: 0.5
observe: fixed
physics: fast
seed: 2
vgn:
  mode: packed
  objects_per_round: 2
"""


@pytest.mark.parametrize(
    "change, message",
    [
        (("mode: packed", "mode: heap"), "key 'vgn.mode': must be one of packed, pile, got 'heap'"),
        (("objects_per_round: 2", "objects_per_round: 0"), "'vgn.objects_per_round': must be >= 1"),
        (
            ("objects_per_round: 2", "objects_per_round: 2\n  pile_xy: [0.2, 0.1]"),
            "'vgn.pile_xy': must be [lo, hi] with 0 <= lo < hi",
        ),
        (
            ("objects_per_round: 2", "objects_per_round: 2\n  hand: gantry"),
            "key 'vgn.hand': must be one of arm, floating, got 'gantry'",
        ),
        (("seed: 2", "seed: 2\nobjects: [can]"), "key 'objects': a clutter-removal grid"),
        (
            ("objects_per_round: 2", "objects_per_round: 2\n  pool: [can, ycb_soup_kan]"),
            "key 'vgn.pool': unknown models ['ycb_soup_kan']; the models are [",
        ),
        (
            ("objects_per_round: 2", "objects_per_round: 2\n  pool: [can, can, apple]"),
            "key 'vgn.pool': lists ['can'] more than once",
        ),
        (
            ("objects_per_round: 2", "objects_per_round: 3\n  pool: [can, apple]"),
            "key 'vgn.pool': has 2 models, fewer than objects_per_round 3",
        ),
        (
            ("objects_per_round: 2", "objects_per_round: 2\n  depth_tare: 1"),
            "key 'vgn.depth_tare': expected bool (true or false), got '1'",
        ),
    ],
)
def test_a_bad_vgn_section_is_an_error_naming_the_key_and_value(change, message):
    from egrasp_drake.apps.bench.grid import GridError, grid_from_text

    with pytest.raises(GridError, match=None) as e:
        grid_from_text(GRID.replace(*change), "vgn_short.yaml")
    assert message in str(e.value)


@pytest.mark.parametrize("mode", ["packed", "pile"])
def test_the_tared_grids_are_the_protocols_with_the_tare_and_it_reaches_the_pick(mode):
    from egrasp_drake.apps.bench.grid import load_grid
    from egrasp_drake.apps.bench.runner import TrialSettings, trial_pick

    plain = load_grid(ROOT / "sim" / "benchmarks" / f"vgn_{mode}.yaml")
    tared = load_grid(ROOT / "sim" / "benchmarks" / f"vgn_{mode}_tared.yaml")
    a, b = plain.spec(), tared.spec()
    # the same protocol and seed: only the name and the tare differ (the plain grid's
    # fingerprint is that of the grids stored before the key)
    assert b["vgn"].pop("depth_tare") is True and "depth_tare" not in a["vgn"]
    assert {k: v for k, v in a.items() if k != "name"} == {
        k: v for k, v in b.items() if k != "name"
    }
    for grid, tare in ((plain, False), (tared, True)):
        (o, d, n) = grid.cells()[0]
        trial = grid.trial("adaptive", o, d, n, 0)
        _, options = trial_pick(trial, TrialSettings.from_grid(grid))
        assert options.depth_tare is tare and options.depth_noise == "dexnet"
        assert options.validator_params.pregrasp_distance == 0.05
        # the pregrasp where planned, as tight as the grasp (not the loose default)
        vp = options.validator_params
        assert vp.pregrasp_tolerance == vp.position_tolerance == 0.002


@pytest.mark.parametrize("mode", ["packed", "pile"])
def test_the_ycb_grids_are_the_floating_tared_ones_with_the_scans_in_the_pool(mode):
    from egrasp_drake.apps.bench.grid import load_grid
    from egrasp_drake.apps.vgn_clutter import pool_scenario
    from egrasp_drake.systems.scenario import load_scenario

    base = load_grid(ROOT / "sim" / "benchmarks" / f"vgn_{mode}_floating_tared.yaml")
    ycb = load_grid(ROOT / "sim" / "benchmarks" / f"vgn_{mode}_ycb_floating_tared.yaml")
    a, b = base.spec(), ycb.spec()
    pool = b["vgn"].pop("pool")
    assert {k: v for k, v in a.items() if k != "name"} == {
        k: v for k, v in b.items() if k != "name"
    }
    scenario = load_scenario(ycb.scenario)
    own = [x.model for x in scenario.objects]
    # the scenario's ten models and all six scans, once each
    assert pool == own + list(models.YCB_OBJECTS) and len(models.YCB_OBJECTS) == 6
    s = pool_scenario(scenario, ycb.vgn)
    assert [(x.name, x.model) for x in s.objects] == [(m, m) for m in pool]
    # parked below the table, apart: out of every view until a round places them
    z = [x.pose.GetDeterministicValue().translation()[2] for x in s.objects]
    assert max(z) < -0.1
    assert pool_scenario(scenario, base.vgn) is scenario  # no pool: the scenario's objects


def test_the_adaptive_method_plans_for_the_validators_pregrasp():
    from egrasp_drake.apps.pick import PickOptions, method_params
    from egrasp_drake.systems.validation import GraspValidatorParams

    vp = GraspValidatorParams(pregrasp_distance=0.05, max_candidates=7)
    assert method_params(PickOptions(method="adaptive", validator_params=vp)) == {
        "pregrasp_distance": 0.05,
        "num_candidates": 7,
    }
    # the default pick's 10 cm and 10 candidates; the baselines are offered as many candidates
    # as the validator tries and plan no pregrasp; the paper's mode takes its defaults
    assert method_params(PickOptions(method="adaptive")) == {
        "pregrasp_distance": 0.10,
        "num_candidates": 10,
    }
    assert method_params(PickOptions(method="antipodal", validator_params=vp)) == {
        "num_selected": 7
    }
    assert method_params(PickOptions(method="pointnet", validator_params=vp)) == {"num_selected": 7}
    assert method_params(PickOptions(method="paper", validator_params=vp)) == {}


# ---------------------------------------------------------------------------
# one short round, simulated


@pytest.fixture(scope="module")
def short_db(tmp_path_factory):
    return bench_short_grid(tmp_path_factory, "vgn_short", GRID)


def _check_round(row, hand: str):
    """A stored round's outcomes add up and agree with the plant's truth they were judged on."""
    assert row["cell"] == f"{hand}/ws/0mm"
    res = json.loads(row["result_json"])
    assert res["mode"] == "packed" and 1 <= res["n_placed"] <= 2 and res["tries"] <= 12
    assert res["end"] in ("cleared", "failures", "no_grasp", "empty_cloud")
    # the attempts' outcomes add up: successes are the cleared objects, the round's end follows
    outcomes = [a["outcome"] for a in res["attempts"]]
    assert outcomes.count("success") == res["n_cleared"] == len(res["cleared"])
    assert set(res["cleared"]) <= set(res["placed"])
    if res["end"] == "cleared":
        assert len(res["cleared"]) + len(res["left_workspace"]) == res["n_placed"]
    if res["end"] == "failures":
        assert outcomes[-2:] == [o for o in outcomes[-2:] if o != "success"]
    for a in res["attempts"]:  # every executed attempt was planned (a grasp found and checked)
        assert a["outcome"] not in ("perception", "estimation", "no_valid_candidate")
    # each attempt's outcome agrees with the plant's truth it was judged on
    assert res["attempts"], "the round made no attempt"
    for a in res["attempts"]:
        if a["outcome"] == "success":
            assert a["lifted_height"] >= 0.04
        elif a["outcome"] == "execution":
            assert a["lifted_height"] < 0.04
        elif a["outcome"] == "pregrasp_contact":
            assert "robot touches" in a["reason"] and "finger" in a["reason"] + "arm"
    return res


def test_a_short_round_runs_and_is_judged_on_the_plant(short_db, tmp_path):
    grid, db = short_db
    (row,) = db_rows(db)
    _check_round(row, "arm")
    out = tmp_path / "report"
    r = egrasp("report", db, "--out", out)
    assert r.returncode == 0, r.stderr
    md = (out / "report.md").read_text()
    assert "clutter removal by the VGN / GIGA protocol" in md and "published: GIGA" in md
    assert "the gripper on the arm, not the papers' free-floating hand" in md
    assert (out / "vgn.csv").exists()


def test_the_same_round_with_the_free_floating_hand(short_db, tmp_path_factory, tmp_path):
    # the same placements and noise draws (the grid's seed), the hand floating instead of the
    # arm: the round runs, is judged on the plant, and the report says which hand it was
    grid, db = bench_short_grid(
        tmp_path_factory,
        "vgn_short_floating",
        GRID.replace("name: vgn_short", "name: vgn_short_floating").replace(
            "  mode: packed", "  mode: packed\n  hand: floating"
        ),
    )
    (row,) = db_rows(db)
    res = _check_round(row, "floating")
    (arm_row,) = db_rows(short_db[1])
    arm = json.loads(arm_row["result_json"])
    assert res["placed"] == arm["placed"] and res["tries"] == arm["tries"]
    # the same seeds: the rounds pair with the arm's (the first attempt sees the same image)
    assert (row["placement_seed"], row["noise_seed"]) == (
        arm_row["placement_seed"],
        arm_row["noise_seed"],
    )
    for a in res["attempts"]:  # no arm links ("(link3)"): only the gripper can touch
        assert a["outcome"] != "pregrasp_contact" or "(link" not in a["reason"]
    out = tmp_path / "report"
    r = egrasp("report", db, "--out", out)
    assert r.returncode == 0, r.stderr
    md = (out / "report.md").read_text()
    assert "the hand: `floating` (the papers' free-floating hand" in md


def test_a_round_draws_its_objects_from_the_pool_of_ycb_scans(tmp_path_factory):
    # the free-floating hand on a round of two objects drawn from the six YCB scans only
    pool = ", ".join(models.YCB_OBJECTS)
    grid, db = bench_short_grid(
        tmp_path_factory,
        "vgn_short_ycb",
        GRID.replace("name: vgn_short", "name: vgn_short_ycb").replace(
            "  mode: packed", f"  mode: packed\n  hand: floating\n  pool: [{pool}]"
        ),
    )
    (row,) = db_rows(db)
    res = _check_round(row, "floating")
    assert set(res["placed"]) <= set(models.YCB_OBJECTS)
    assert {a["target"] for a in res["attempts"]} <= set(res["placed"])


def test_the_paired_comparison_pools_rounds_and_resamples_them_together(short_db):
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "vgn_paired", ROOT / "benchmarks" / "vgn_paired.py"
    )
    vgn_paired = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(vgn_paired)
    # two rounds of 2 attempts and 2 objects each: 1 + 0 successes before, 2 + 2 after
    r = vgn_paired.compare({0: (1, 2, 2), 1: (0, 2, 2)}, {0: (2, 2, 2), 1: (2, 2, 2)})
    assert r["rounds"] == 2 and r["gsr"][0] == pytest.approx(75.0)
    # a resample of the rounds holds round 0 twice (+50), round 1 twice (+100) or both (+75)
    assert r["gsr"][1] == pytest.approx(50.0) and r["gsr"][2] == pytest.approx(100.0)
    # the short round against itself: its stored rates and no difference
    grid, db = short_db
    (row,) = db_rows(db)
    res = json.loads(row["result_json"])
    rounds = vgn_paired.rounds(db, None, "adaptive")
    assert rounds == {
        0: (
            sum(a["outcome"] == "success" for a in res["attempts"]),
            len(res["attempts"]),
            res["n_placed"],
        )
    }
    same = vgn_paired.compare(rounds, rounds)
    assert same["gsr"] == (0.0, 0.0, 0.0) and same["dr"] == (0.0, 0.0, 0.0)
