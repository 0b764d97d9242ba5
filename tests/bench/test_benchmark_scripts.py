"""``benchmarks/paired_validation.py`` and ``benchmarks/grid_time.py`` on
synthetic stores (no simulation): the pairs, flips, difference and CPU they
print, and the projected grid time; ``benchmarks/bench_scaling.py`` on small clouds."""

from __future__ import annotations

import json
import subprocess
import sys

from egrasp_drake.apps.bench.report import paired_difference, wilson
from egrasp_drake.apps.bench.store import ResultStore
from tests.bench.conftest import ROOT
from tests.bench.test_store_report import row


def _script(name, *args) -> str:
    r = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / name), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    return r.stdout


def _store(path, outcomes, cpu, grid="g"):
    with ResultStore(path) as s:
        for i, (o, c) in enumerate(zip(outcomes, cpu, strict=True)):
            s.add(
                {**row(idx=i, outcome=o), "grid": grid, "t_cpu": c, "finished_at": 100.0 + 6.0 * i}
            )
    return path


def test_paired_validation_counts_the_flips(tmp_path):
    ref = ["success"] * 8 + ["execution"] * 2 + ["success"]
    new = ["success"] * 7 + ["slip"] + ["success", "execution"] + ["success"]
    a = _store(tmp_path / "a.sqlite", ref, [1.0] * 11, grid="g")
    b = _store(tmp_path / "b.sqlite", new[:10], [0.5] * 10, grid="h")  # (one trial run only in A)
    out = _script("paired_validation.py", a, b)
    d, lo, hi = paired_difference(7, 1, 1, 1)
    k_lo, k_hi = wilson(2, 10)
    assert "10 paired trials (adaptive; 11 in" in out
    assert "TGSR reference: 8/10 = 80.0 %" in out and "TGSR new:       8/10 = 80.0 %" in out
    assert f"+0.0 points [{100 * lo:+.1f}, {100 * hi:+.1f}]" in out and d == 0
    assert f"flipped outcomes: 2/10 = 20.0 % [{100 * k_lo:.1f}-{100 * k_hi:.1f}]" in out
    assert "success -> slip 1" in out and "execution -> success 1" in out
    assert "paired ratio new/reference median 0.500 (10 pairs)" in out


def test_grid_time_projects_from_the_mean_cpu(tmp_path):
    db = _store(tmp_path / "r.sqlite", ["success"] * 4, [1.0, 1.0, 2.0, 2.0])
    out = _script("grid_time.py", db, "--trials", 7200, "--cores", 2)
    assert "4 trials of adaptive" in out and "mean 1.500 s" in out and "median 1.500 s" in out
    assert "40.0 trials per minute per core of CPU" in out
    assert "3 trials finished in 0.3 min after the first: 10.0 trials/min" in out
    assert (
        "7200 trials: 3.0 CPU hours; on 2 cores 1.5 h; 3 cores 1.0 h" in out
        and "3 h needs 1 cores" in out
    )


def test_scaling_reports_time_and_memory_per_size(tmp_path):
    out = tmp_path / "scaling.json"
    _script("bench_scaling.py", "--repeats", "1", "--max-points", "100000", "--json", out)
    rows = json.loads(out.read_text())
    assert [(r["grow"], r["target"], r["env"]) for r in rows] == [
        ("target", 1000, 20000),
        ("target", 10000, 20000),
        ("target", 100000, 20000),
        ("env", 5000, 0),
        ("env", 5000, 100000),
    ]
    for r in rows:
        assert r["median_ms"] > 0 and r["peak_mib"] > 0
        # what the estimate allocates stays within a few times its inputs
        assert 0 < r["peak_over_inputs"] < 10
    assert "ms_per_mpts" in rows[-1] and "ms_per_mpts" not in rows[0]


def _grasp_in_object_frame():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "grasp_in_object_frame", ROOT / "benchmarks" / "grasp_in_object_frame.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_grasp_in_the_objects_frame_follows_its_pose():
    import numpy as np
    import pytest
    from pydrake.math import RigidTransform, RollPitchYaw

    from egrasp_drake.estimation.gripper import AG95

    g = _grasp_in_object_frame()
    X_WO = RigidTransform(RollPitchYaw(0.0, 0.0, np.radians(30.0)), [0.5, 0.1, 0.004])
    grasp = g.object_frame_grasp(X_WO, [-0.0785, 0.0, 0.0172], [0.0, 1.0, 0.0], 0.09, AG95)
    R = grasp.T_WG[:3, :3]
    np.testing.assert_allclose(grasp.position, X_WO.multiply([-0.0785, 0.0, 0.0172]), atol=1e-12)
    np.testing.assert_allclose(R[:, 0], [-0.5, np.sqrt(3) / 2, 0.0], atol=1e-12)  # O's y, yawed
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0])  # straight down
    assert np.linalg.det(R) == pytest.approx(1.0) and grasp.width == 0.09
    # an object on its side: the closing is made level; one along the vertical is refused
    tilted = RigidTransform(RollPitchYaw(np.radians(90.0), 0.0, 0.0), [0.5, 0.0, 0.05])
    level = g.object_frame_grasp(tilted, [0, 0, 0], [0.0, 1.0, 1.0], 0.09, AG95)
    np.testing.assert_allclose(level.T_WG[:3, 0], [0.0, -1.0, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="vertical in W"):
        g.object_frame_grasp(tilted, [0, 0, 0], [0.0, 1.0, 0.0], 0.09, AG95)


def test_a_stored_trial_reruns_with_a_grasp_fixed_to_the_objects_true_pose(quick_pool_db):
    # the quick grid's apple (adaptive, 0.8-1.0 m, 5 mm): straight down across its middle it
    # is lifted; 15 cm beside it the fingers close on nothing
    args = ("--object", "apple", "--cell", "apple/d2/5mm", "--closing", "1,0,0")
    out = _script("grasp_in_object_frame.py", quick_pool_db, *args, "--at=0,0,0")
    assert "with the grasp in O success" in out and "1/1 = 100 %" in out, out
    out = _script("grasp_in_object_frame.py", quick_pool_db, *args, "--at=150,0,0")
    assert "closed on nothing" in out and "0/1 = 0 %" in out, out
