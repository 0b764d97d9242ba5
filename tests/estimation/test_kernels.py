"""The compiled path (numba, ``estimation/kernels_numba.py``) against the numpy path it
replaces (issue 14): each kernel on random inputs, and the estimator's grasps on scenes of
every kind -- the benchmark's, the tabletop objects, the bundled example clouds and clutter
frame, the truth suite's -- the same pose (to 1e-9), width, cost and candidates, or the same
failure message, on both paths and in both modes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from egrasp_drake.data import example_names, frame_path, load_environment, load_example
from egrasp_drake.estimation import kernels
from egrasp_drake.estimation.cloud import ransac_plane
from egrasp_drake.estimation.errors import GraspEstimationError, PointCloudError
from egrasp_drake.estimation.grasp import GraspEstimator
from egrasp_drake.estimation.gripper import ROBOTIQ_2F85
from egrasp_drake.estimation.hand import HandModel, Surroundings, fit_support
from egrasp_drake.estimation.params import GraspEstimatorParams
from egrasp_drake.estimation.synthetic import plane_patch, random_rotation
from egrasp_drake.estimation.truth import truth_suite
from egrasp_drake.estimation.warm_up import warm_up
from tests.estimation.scenes import OBJECTS, tabletop, upright_bottle

pytest.importorskip("numba")

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_estimate import make_scene  # noqa: E402


def both(fn):
    """``fn()`` on the numpy path, then on the compiled one."""
    with kernels.use("numpy"):
        ref = fn()
    with kernels.use("numba"):
        fast = fn()
    return ref, fast


def answer(est, target, env, X_WB=None):
    """What an estimate returns that the comparison checks: the best grasp and every
    candidate's pose, width, cost and depth, or the failure's message."""
    try:
        g = est.estimate(target, env, X_WB)
    except GraspEstimationError as e:
        return str(e)
    c = g.candidates
    return (g.T_WG, g.width, g.cost, c.T_WG, c.width, c.cost, c.depth_shift)


def assert_same(ref, fast, what):
    if isinstance(ref, str) or isinstance(fast, str):
        assert ref == fast, what
        return
    for a, b in zip(ref, fast, strict=True):
        a, b = np.asarray(a), np.asarray(b)
        assert a.shape == b.shape, what
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9, err_msg=what)


ESTIMATORS = {
    mode: GraspEstimator(GraspEstimatorParams(gripper=ROBOTIQ_2F85, mode=mode))
    for mode in ("adaptive", "paper")
}


def check_scenes(scenes, modes=tuple(ESTIMATORS)):
    """Both paths' answers on every scene in each of ``modes``; returns how many were grasps."""
    n_ok = 0
    for key, target, env, X_WB in scenes:
        for mode in modes:
            est = ESTIMATORS[mode]
            ref, fast = both(lambda est=est, t=target, e=env, X=X_WB: answer(est, t, e, X))
            assert_same(ref, fast, f"{key} ({mode})")
            n_ok += not isinstance(ref, str)
    return n_ok


def test_the_switch():
    """The override, the context manager and the environment variable select the path."""
    assert kernels.available()
    with kernels.use("numpy"):
        assert not kernels.enabled() and kernels.compiled() is None
        with kernels.use("numba"):
            assert kernels.enabled() and kernels.compiled() is not None
        assert not kernels.enabled()
    with pytest.raises(ValueError):
        with kernels.use("cuda"):
            pass
    code = "from egrasp_drake.estimation import kernels; print(kernels.enabled())"
    for value, expected in (("1", "False"), ("0", "True")):
        out = subprocess.run(
            [sys.executable, "-c", code],
            env={**os.environ, "EGRASP_NO_NUMBA": value},
            capture_output=True,
            text=True,
            check=True,
        )
        assert out.stdout.strip() == expected


def test_masked_kth_matches_the_sort():
    rng = np.random.default_rng(3)
    mask = rng.random((7, 40)) < 0.3
    mask[0] = False
    mask[1] = True
    values = rng.normal(size=(7, 40))
    values[2, :5] = 0.25  # ties
    k1, k2 = rng.integers(0, 20, 7), rng.integers(0, 40, 7)
    ref, fast = both(lambda: kernels.masked_kth(mask, values, k1, k2))
    for a, b in zip(ref, fast, strict=True):
        np.testing.assert_array_equal(a, b)
    # and it is the order statistic
    for r in range(7):
        row = np.sort(values[r, mask[r]])
        assert ref[0][r] == (row[k1[r]] if k1[r] < row.size else np.inf)
    shared = both(lambda: kernels.masked_kth(mask, values[3], k1))  # one row for all
    np.testing.assert_array_equal(*shared)


def test_hand_kernels_match_on_random_hands():
    """free_shift (the pairs, their intervals and the step-down search), sweep_extent and the
    support's height map and noise, on clutter about random hands."""
    rng = np.random.default_rng(5)
    hand = HandModel(ROBOTIQ_2F85, 0.0015)
    table = plane_patch((0, 0, 0), (0, 0, 1), 0.4, 6000, rng) + rng.normal(0, 0.002, (6000, 3))
    box = rng.uniform((-0.03, -0.03, 0.0), (0.03, 0.03, 0.08), (1500, 3))
    env = np.concatenate((table, box))
    support = fit_support(env, (0, 0, 1))
    n = 24
    R = np.array([random_rotation(i) for i in range(n)])
    R[: n // 2, :, 2] *= np.sign(-R[: n // 2, 2, 2])[:, None]  # half of them come down
    R[: n // 2, :, 1] = np.cross(R[: n // 2, :, 2], R[: n // 2, :, 0])
    origins = rng.uniform((-0.05, -0.05, 0.02), (0.05, 0.05, 0.15), (n, 3))
    openings = rng.uniform(0.02, 0.085, n)
    s_hi, s_lo = np.full(n, 0.05), np.full(n, -0.15)

    def run():
        surr = Surroundings.from_cloud(env, support=support)
        shifts = hand.free_shift(R, origins, openings, surr, s_hi, s_lo)
        Q = hand.local(R, origins, box)
        cols = np.maximum(surr.height(box), 0.0)
        ext = hand.sweep_extent(Q, hand._down(R, surr), cols, np.nan_to_num(shifts))
        return surr.points, surr.columns, surr.height_noise(box), shifts, *ext

    ref, fast = both(run)
    assert np.isfinite(ref[3]).sum() >= 3 and np.isnan(ref[3]).sum() >= 3  # both kinds tested
    assert ref[2] > 0
    for a, b in zip(ref, fast, strict=True):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12, equal_nan=True)


def test_ransac_matches_and_fails_alike():
    """The support's RANSAC core: the same plane on a noisy table with clutter, the same
    error for collinear points and for planes all beyond the tilt."""
    rng = np.random.default_rng(2)
    up = np.array([0.0, 0.0, 1.0])
    table = plane_patch((0, 0, 0), (0, 0.2, 1), 0.5, 400, rng) + rng.normal(0, 0.003, (400, 3))
    pts = np.concatenate((table, rng.uniform(-0.2, 0.2, (200, 3))))

    def run(points, max_tilt):
        try:
            return ransac_plane(points, 0.006, 48, np.random.default_rng(0), up, 3, max_tilt)
        except PointCloudError as e:
            return str(e)

    line = np.outer(np.linspace(0, 1, 50), [1.0, 2.0, 3.0])
    wall = plane_patch((0, 0, 0), (1, 0, 0), 0.5, 300, rng)
    for points, tilt in ((pts, None), (pts, 0.5), (line, None), (wall, 0.3)):
        ref, fast = both(lambda p=points, t=tilt: run(p, t))
        if isinstance(ref, str):
            assert ref == fast
        else:
            np.testing.assert_allclose(fast[0], ref[0], rtol=0, atol=1e-12)
            assert abs(fast[1] - ref[1]) < 1e-12 and fast[2] == ref[2] > 300
    assert "degenerate" in both(lambda: run(line, None))[1]
    assert "deg of up" in both(lambda: run(wall, 0.3))[1]


def test_the_benchmark_scenes():
    scenes = [
        (f"bench {n_t} + {n_e}", *make_scene(n_t, n_e), None)
        for n_t, n_e in ((1000, 0), (5000, 20000), (20000, 100000))
    ]
    assert check_scenes(scenes) == 6


def test_the_tabletop_scenes():
    def scenes():
        for name in OBJECTS:
            for kw in ({}, {"wall": True}, {"incline_deg": 20.0}, {"sigma": 0.0}):
                s = tabletop(name, seed=1, **kw)
                yield f"{name} {kw}", s.target, s.environment, None
        s = upright_bottle()
        yield "bottle", s.target, s.environment, None

    assert check_scenes(scenes()) >= 30


def test_the_bundled_clouds_and_clutter_frame():
    from egrasp_drake.estimation.pipeline import extract_clouds
    from egrasp_drake.estimation.rgbd import load_rgbd

    def scenes():
        env = load_environment()
        for name in example_names():
            yield f"example {name}", load_example(name), env, None
        path = frame_path("clutter")
        frame = load_rgbd(path)
        with np.load(path) as f:
            labels = f["labels"]
        for i in np.unique(labels)[1::3]:  # (three of the nine objects: an extraction is slow)
            clouds = extract_clouds(frame, labels == i)
            yield f"clutter object {i}", clouds.target, clouds.environment, None

    assert check_scenes(scenes()) >= 6


def test_the_truth_suite_scenes():
    """Every shape in every setting, a single view at 1 cm of noise (seed 0), adaptive mode:
    the part searches of the bodies wider than the stroke, inclines, neighbours."""
    scenes = (
        (s.key, s.target_cloud, s.environment, s.X_WB)
        for s in truth_suite(seeds=(0,), views=("single",), sigmas=(0.010,))
    )
    assert check_scenes(scenes, ("adaptive",)) >= 12


def test_warm_up_runs_the_compiled_path_and_restores_the_switch():
    with kernels.use("numpy"):
        assert warm_up() > 0
        assert not kernels.enabled()
