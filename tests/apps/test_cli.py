"""The ``egrasp`` command line and the bundled example clouds.

Most tests call ``main([...])`` in-process and read its stdout/stderr; two run
the installed console script and ``python -m egrasp_drake.apps.cli`` in a
subprocess.  Geometry is checked against the truth in ``examples.json``.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from egrasp_drake import AG95, ROBOTIQ_2F85
from egrasp_drake.apps.cli import GRASPNET_COLUMNS, main, parse_base_pose
from egrasp_drake.data import (
    DATA_DIR,
    example_info,
    example_names,
    examples_info,
    load_environment,
    load_example,
)

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "scripts" / "make_example_clouds.py"
GRIPPERS = {"ag95": AG95, "robotiq_2f85": ROBOTIQ_2F85}
NAMES = ["apple", "box", "can", "pen"]


def run(capsys, *argv):
    """main(argv) -> (status, stdout, stderr)."""
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def estimate_json(capsys, *argv) -> dict:
    status, out, err = run(capsys, "estimate", "--json", *argv)
    assert status == 0, err
    return json.loads(out)


def assert_usage_error(capsys, argv, *fragments):
    status, out, err = run(capsys, *argv)
    assert status == 2, (status, out, err)
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert len(lines) == 1, err
    for frag in fragments:
        assert frag in lines[0], (frag, lines[0])
    return lines[0]


def true_extent(info: dict, direction: np.ndarray) -> float:
    """The object's extent (support width) along ``direction`` (W), from its true shape and pose."""
    X = np.asarray(info["X_WO"])
    q = X[:3, :3].T @ (np.asarray(direction) / np.linalg.norm(direction))
    size = np.asarray(info["size"])
    if info["shape"] == "box":
        return float(np.abs(q) @ size)
    if info["shape"] == "ellipsoid":
        return float(2 * np.linalg.norm(q * size))
    r, length = size
    return float(2 * r * np.sqrt(max(0.0, 1 - q[2] ** 2)) + length * abs(q[2]))


def smallest_dimension(info: dict) -> float:
    size = np.asarray(info["size"])
    return {"box": size.min(), "ellipsoid": 2 * size.min(), "cylinder": min(2 * size[0], size[1])}[
        info["shape"]
    ]


def segment_distance(p, a, b) -> float:
    ab = b - a
    t = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


# -- the bundled examples ----------------------------------------------------------------------
def test_bundled_examples_are_described_and_small():
    info = examples_info()
    assert sorted(info["examples"]) == NAMES == example_names()
    total = 0
    for name in NAMES:
        ex = example_info(name)
        pts = np.load(DATA_DIR / ex["file"])
        total += (DATA_DIR / ex["file"]).stat().st_size
        assert pts.ndim == 2 and pts.shape[1] == 3 and 100 <= pts.shape[0] <= 3000
        assert pts.shape[0] == ex["num_points"]
        assert np.isfinite(pts).all()
        c = np.asarray(ex["center"])
        assert abs(np.hypot(c[0], c[1]) - 0.85) < 0.05, (name, c)  # about 0.85 m from the base
        assert np.allclose(np.asarray(ex["X_WO"])[:3, 3], c)
        # a single view: the cloud hugs the object and the hidden support face is gone
        assert np.linalg.norm(pts.mean(axis=0) - c) < 0.03
        assert np.percentile(pts[:, 2], 5) > -0.01
    env = load_environment()
    assert env.shape == (info["environment"]["num_points"], 3) and 2000 <= env.shape[0] <= 20000
    total += (DATA_DIR / info["environment"]["file"]).stat().st_size + (
        DATA_DIR / "examples.json"
    ).stat().st_size
    assert total < 500_000
    assert np.median(np.abs(env[:, 2])) < 0.01  # mostly table at z = 0
    assert example_info("can")["size"] == [0.0335, 0.101]
    assert load_example("can").dtype == np.float64


def _load_generator():
    spec = importlib.util.spec_from_file_location("make_example_clouds", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_clouds_regenerate_byte_identically(tmp_path):
    gen = _load_generator()
    assert gen.main(["--out", str(tmp_path), "--quiet"]) == 0
    index = json.loads((DATA_DIR / "examples.json").read_text())
    # the example set: its index, its environment and each example's target (other
    # data, such as trained weights, may sit beside it)
    listed = {"examples.json", index["environment"]["file"]} | {
        e["file"] for e in index["examples"].values()
    }
    made = sorted(p.name for p in tmp_path.iterdir())
    assert made == sorted(listed)
    assert all((DATA_DIR / name).is_file() for name in listed)
    for name in made:
        assert (tmp_path / name).read_bytes() == (DATA_DIR / name).read_bytes(), (
            f"{name} differs from the bundled file"
        )


# -- estimate on the examples ----------------------------------------------------------------------
@pytest.mark.parametrize("gripper", sorted(GRIPPERS))
@pytest.mark.parametrize("mode", ["adaptive", "paper"])
@pytest.mark.parametrize("name", NAMES)
def test_estimate_example_geometry(capsys, name, mode, gripper):
    info = example_info(name)
    g = GRIPPERS[gripper]
    d = estimate_json(
        capsys, "--example", name, "--environment-example", "--gripper", gripper, "--mode", mode
    )
    assert d["mode"] == mode and d["gripper"] == gripper
    T = np.asarray(d["T_WG"])
    R, p = T[:3, :3], T[:3, 3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(R), 1.0)
    centre = np.asarray(info["center"])
    approach = R[:, 2]
    # the fingers open wide enough for the object's thinnest part, within the stroke
    assert 0.0 < d["width"] <= g.max_opening + 1e-12
    if mode == "adaptive":
        assert d["width"] >= smallest_dimension(info), (d["width"], smallest_dimension(info))
    # the ellipsoid sits on the object
    assert np.linalg.norm(np.asarray(d["ellipsoid"]["center"]) - centre) < 0.02
    # the grasp centre is at the object centre, or backed off from it along the approach
    assert np.linalg.norm(p - centre) < 0.02 + d["depth_shift"]
    # and the object centre lies between the pads (the pad segment along z_G), within 2 cm
    tip = g.tip_offset
    assert segment_distance(centre, p - tip * approach, p + tip * approach) < 0.02
    # the pads close across the object: the closing axis is not along a cylinder's length
    if info["shape"] == "cylinder" and name == "pen":
        axis = np.asarray(info["X_WO"])[:3, 2]
        assert abs(R[:, 0] @ axis) < 0.5
    # ranked candidates, best first
    assert d["num_candidates"] >= 1 and len(d["graspnet_candidates"]) == d["num_candidates"]


@pytest.mark.parametrize("name", NAMES)
def test_from_above_keeps_the_approach_in_the_cone(capsys, name):
    d = estimate_json(capsys, "--example", name, "--environment-example", "--from-above", "30")
    for row in [d["graspnet"]] + d["graspnet_candidates"]:
        approach = np.asarray(row[4:13]).reshape(3, 3)[:, 0]  # graspnet x = approach
        assert np.degrees(np.arccos(np.clip(-approach[2], -1, 1))) <= 30.0 + 1e-6
    assert d["inputs"]["from_above_deg"] == 30.0


def test_a_tight_cone_from_above_gets_its_axis(capsys):
    # a cone always holds its axis as a candidate: half a degree about -z on an upright can
    d = estimate_json(capsys, "--example", "can", "--from-above", "0.5")
    approach = np.asarray(d["T_WG"])[:3, 2]
    assert np.degrees(np.arccos(np.clip(-approach[2], -1, 1))) <= 0.5 + 1e-9, approach


def test_json_has_grasp_dict_and_graspnet_row(capsys):
    d = estimate_json(
        capsys, "--example", "can", "--environment-example", "--gripper", "robotiq_2f85"
    )
    for key in (
        "T_WG",
        "width",
        "pitch",
        "yaw",
        "cost",
        "closing_axis",
        "depth_shift",
        "mode",
        "ellipsoid",
        "timings",
        "num_candidates",
    ):
        assert key in d
    row = np.asarray(d["graspnet"])
    assert row.shape == (17,) and len(d["graspnet_columns"]) == 17 == len(GRASPNET_COLUMNS)
    assert all(len(r) == 17 for r in d["graspnet_candidates"])
    T = np.asarray(d["T_WG"])
    assert np.isclose(row[1], d["width"])
    assert np.isclose(row[2], ROBOTIQ_2F85.pad_width) and np.isclose(
        row[3], ROBOTIQ_2F85.tip_offset
    )
    assert np.allclose(row[4:13].reshape(3, 3), T[:3, [2, 0, 1]])
    assert np.allclose(row[13:16], T[:3, 3])
    assert 0 < row[0] <= 1
    assert set(d["timings"]) >= {"fit", "pose", "total"}
    assert d["inputs"]["target_points"] == example_info("can")["num_points"]


def test_human_summary(capsys):
    status, out, err = run(capsys, "estimate", "--example", "box", "--environment-example")
    assert status == 0, err
    for word in (
        "gripper",
        "ag95",
        "method",
        "adaptive",
        "ellipsoid",
        "radii",
        "position",
        "approach",
        "closing",
        "width",
        "pitch",
        "yaw",
        "deg",
        "candidates",
        "timings",
        "ms",
    ):
        assert word in out, word
    assert err == ""
    assert len(out.splitlines()) <= 20


def test_no_environment_and_base_pose(capsys):
    a = estimate_json(capsys, "--example", "apple")
    b = estimate_json(capsys, "--example", "apple", "--base-pose", "0,0,0")
    assert np.allclose(a["T_WG"], b["T_WG"])
    assert a["inputs"]["environment_points"] == 0
    # a base right beside the apple: the approach comes down more steeply than from 0.85 m away
    c = np.asarray(example_info("apple")["center"])
    near = estimate_json(capsys, "--example", "apple", f"--base-pose={c[0] - 0.3},{c[1]},0,45")
    assert np.allclose(near["inputs"]["X_WB"][0][3], c[0] - 0.3)
    assert near["pitch"] >= a["pitch"] - 1e-9


def test_parse_base_pose():
    T = parse_base_pose("1, 2, 3, 90")
    assert np.allclose(T[:3, 3], [1, 2, 3]) and np.allclose(T[:3, 0], [0, 1, 0])
    assert np.allclose(parse_base_pose("0,0,0"), np.eye(4))


# -- file formats ---------------------------------------------------------------------------------
def _write_o3d(path: Path, pts: np.ndarray) -> Path:
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(pts, dtype=np.float64)))
    assert o3d.io.write_point_cloud(str(path), pcd)
    return path


def test_ply_pcd_and_text_give_the_same_grasp_as_npy(capsys, tmp_path):
    target, env = load_example("pen"), load_environment()
    np.save(tmp_path / "t.npy", target.astype(np.float32))
    np.save(tmp_path / "e.npy", env.astype(np.float32))
    ref = estimate_json(capsys, "--target", tmp_path / "t.npy", "--environment", tmp_path / "e.npy")
    bundled = estimate_json(capsys, "--example", "pen", "--environment-example")
    assert np.allclose(ref["T_WG"], bundled["T_WG"], atol=1e-12)
    np.savetxt(tmp_path / "t.csv", target, delimiter=",", fmt="%.17g")  # exact round trip
    for t_name, e_name in (
        ("t.ply", "e.ply"),
        ("t.pcd", "e.pcd"),
        ("t.pcd", "e.npy"),
        ("t.csv", "e.npy"),
    ):
        if t_name.endswith((".ply", ".pcd")):
            _write_o3d(tmp_path / t_name, target)
        if e_name.endswith((".ply", ".pcd")):
            _write_o3d(tmp_path / e_name, env)
        d = estimate_json(capsys, "--target", tmp_path / t_name, "--environment", tmp_path / e_name)
        assert np.allclose(d["T_WG"], ref["T_WG"], atol=1e-6), (t_name, e_name)
        assert np.isclose(d["width"], ref["width"], atol=1e-6)
        assert d["inputs"]["target_points"] == target.shape[0]


# -- bad input -------------------------------------------------------------------------------------
def test_missing_file(capsys, tmp_path):
    missing = tmp_path / "nope.npy"
    assert_usage_error(capsys, ["estimate", "--target", missing], str(missing), "not found")
    assert_usage_error(
        capsys,
        ["estimate", "--example", "can", "--environment", tmp_path / "env.pcd"],
        "environment cloud",
        "env.pcd",
        "not found",
    )


@pytest.mark.parametrize(
    "array, fragments",
    [
        (np.zeros((50, 2)), ("shape (50, 2)", "expected (N, 3)")),
        (np.zeros((0, 3)), ("empty", "(0, 3)")),
        (np.full((40, 3), np.nan), ("all NaN", "40 rows")),
        (np.zeros((4, 3, 3)), ("shape (4, 3, 3)",)),
        (np.array(["a", "b", "c"]), ("dtype",)),
    ],
)
def test_bad_target_arrays(capsys, tmp_path, array, fragments):
    path = tmp_path / "bad.npy"
    np.save(path, array)
    assert_usage_error(
        capsys, ["estimate", "--target", path], "target cloud", str(path), *fragments
    )


def test_bad_environment_array(capsys, tmp_path):
    path = tmp_path / "env.npy"
    np.save(path, np.ones((30, 4)))
    assert_usage_error(
        capsys,
        ["estimate", "--example", "can", "--environment", path],
        "environment cloud",
        "shape (30, 4)",
    )


def test_too_few_points_is_an_estimation_error(capsys, tmp_path):
    path = tmp_path / "few.npy"
    np.save(path, np.random.default_rng(0).normal(size=(5, 3)))
    assert_usage_error(capsys, ["estimate", "--target", path], "5 finite points", "at least")


def test_unreadable_files(capsys, tmp_path):
    for name, payload in (
        ("junk.npy", b"not a numpy file"),
        ("junk.ply", b"ply\nformat nonsense\n"),
        ("junk.pcd", b"\x00\x01garbage"),
    ):
        (tmp_path / name).write_bytes(payload)
        assert_usage_error(
            capsys, ["estimate", "--target", tmp_path / name], name, "cannot be read"
        )
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    assert_usage_error(
        capsys, ["estimate", "--target", tmp_path / "obj.npy"], "obj.npy", "cannot be read"
    )
    (tmp_path / "cloud.obj").write_text("v 0 0 0\n")
    assert_usage_error(
        capsys, ["estimate", "--target", tmp_path / "cloud.obj"], "unsupported file type", ".obj"
    )
    assert_usage_error(capsys, ["estimate", "--target", tmp_path], "is a directory")


def test_object_too_wide_for_the_gripper(capsys, tmp_path):
    from egrasp_drake.estimation.synthetic import ellipsoid_surface

    path = tmp_path / "ball.npy"
    np.save(path, ellipsoid_surface([0.15, 0.15, 0.15], 800, seed=3).points + [0.8, 0, 0.15])
    assert_usage_error(capsys, ["estimate", "--target", path], "too wide", "ag95")


@pytest.mark.parametrize(
    "argv, fragments",
    [
        (["estimate", "--example", "can", "--gripper", "xx"], ("--gripper", "'xx'", "ag95")),
        (["estimate", "--example", "teapot"], ("'teapot'", "can")),
        (["estimate", "--example", "can", "--mode", "fast"], ("--mode", "'fast'")),
        (["estimate", "--example", "can", "--from-above", "200"], ("--from-above", "'200'")),
        (["estimate", "--example", "can", "--base-pose", "1,2"], ("base pose", "'1,2'")),
        (["estimate", "--example", "can", "--base-pose", "a,b,c"], ("base pose", "'a,b,c'")),
        (["estimate", "--example", "can", "--num-candidates", "0"], ("--num-candidates", "'0'")),
        (["estimate"], ("--target", "--example")),
        (["estimate", "--example", "can", "--target", "x.npy"], ("not allowed with",)),
        (["frobnicate"], ("'frobnicate'",)),
        ([], ("COMMAND",)),
    ],
)
def test_usage_errors(capsys, argv, fragments):
    assert_usage_error(capsys, argv, *fragments)


def test_help_returns_zero(capsys):
    status, out, _ = run(capsys, "estimate", "--help")
    assert status == 0 and "--environment-example" in out and "--from-above" in out


# -- as a program ----------------------------------------------------------------------------------
def _env():
    # run the tree under test, whatever the installed copy resolves to
    return {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])),
    }


def test_console_script(tmp_path):
    exe = Path(sys.executable).parent / "egrasp"
    if not exe.exists():
        pytest.skip(f"console script not installed next to {sys.executable}")
    ok = subprocess.run(
        [str(exe), "estimate", "--example", "can", "--environment-example", "--json"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_env(),
        timeout=60,
    )
    assert ok.returncode == 0, ok.stderr
    d = json.loads(ok.stdout)
    assert len(d["graspnet"]) == 17
    # on the can's axis, and within its height (the AG-95's fingers are shorter than the can
    # is tall, so the hand stops with its housing above the rim rather than at the centre)
    p_WG = np.asarray(d["T_WG"])[:3, 3]
    centre = np.asarray(example_info("can")["center"])
    assert np.linalg.norm(p_WG[:2] - centre[:2]) < 0.02
    assert 0.0 < p_WG[2] < 2 * centre[2]
    bad = subprocess.run(
        [str(exe), "estimate", "--target", "missing.ply"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_env(),
        timeout=60,
    )
    assert bad.returncode == 2
    assert "error: " in bad.stderr and "missing.ply" in bad.stderr and "Traceback" not in bad.stderr
    assert bad.stdout == ""


def test_module_entry_point_does_not_import_pydrake(tmp_path):
    code = (
        "import sys\n"
        "from egrasp_drake.apps.cli import main\n"
        "status = main(['estimate', '--example', 'apple', '--environment-example'])\n"
        "assert status == 0, status\n"
        "assert 'pydrake' not in sys.modules, 'egrasp estimate pulled in pydrake'\n"
        "assert 'open3d' not in sys.modules, 'egrasp estimate on .npy pulled in open3d'\n"
    )
    subprocess.run(
        [sys.executable, "-c", code],
        check=True,
        cwd=tmp_path,
        env=_env(),
        timeout=60,
        capture_output=True,
    )
    run_m = subprocess.run(
        [sys.executable, "-m", "egrasp_drake.apps.cli", "estimate", "--example", "pen"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_env(),
        timeout=60,
    )
    assert run_m.returncode == 0, run_m.stderr
    assert "width" in run_m.stdout
