"""First use of ``egrasp``: the inputs a new user gets wrong (clouds in
millimetres, a mesh saved as a cloud, contradicting options), custom
grippers from YAML, the 2F-140 preset, a closed pipe, and help texts that
say what every option does and defaults to."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np
import pytest

from egrasp_drake import GRIPPERS, ROBOTIQ_2F140, GripperSpec
from egrasp_drake.apps.cli import MAX_EXTENT, build_parser, check_units, load_gripper_spec
from egrasp_drake.data import load_environment, load_example
from tests.apps.test_cli import _env, assert_usage_error, estimate_json, run


# -- units and meshes -------------------------------------------------------------------------
def test_a_target_in_millimetres_is_refused_saying_so(capsys, tmp_path):
    path = tmp_path / "can_mm.npy"
    np.save(path, 1000 * load_example("can"))
    line = assert_usage_error(
        capsys, ["estimate", "--target", path], "can_mm.npy", "millimetres", "metres", "1000"
    )
    assert "m across" not in line and "spans" in line


def test_an_environment_in_millimetres_is_refused_saying_so(capsys, tmp_path):
    # a target in metres among a scene in millimetres would silently see no obstacle at all
    path = tmp_path / "table_mm.npy"
    np.save(path, 1000 * load_environment())
    assert_usage_error(
        capsys,
        ["estimate", "--example", "can", "--environment", path],
        "environment cloud",
        "table_mm.npy",
        "millimetres",
    )


def test_a_cloud_in_metres_with_stray_points_is_not_mistaken_for_millimetres(capsys, tmp_path):
    target = load_example("can").copy()
    target[:3] = [40.0, 0.0, 0.0]  # three wild returns far away
    np.save(tmp_path / "t.npy", target)
    scene = np.concatenate(
        [load_environment(), [[0.0, 30.0, 0.0]]]
    )  # and one in the scene, 30 m off
    np.save(tmp_path / "e.npy", scene)
    check_units(scene, "scene", "environment")
    d = estimate_json(capsys, "--target", tmp_path / "t.npy", "--environment", tmp_path / "e.npy")
    assert d["width"] <= 0.095


@pytest.mark.parametrize("kind, extent", [("target", 4.0), ("environment", 40.0)])
def test_unit_check_thresholds(kind, extent):
    check_units(np.array([[0.0, 0, 0], [extent, 0, 0]] * 50), "cloud", kind)  # plausible in metres
    with pytest.raises(ValueError, match=f"{MAX_EXTENT[kind]:g} m"):
        check_units(np.array([[0.0, 0, 0], [2 * MAX_EXTENT[kind], 0, 0]] * 50), "cloud", kind)


def _box_mesh(o3d):
    return o3d.geometry.TriangleMesh.create_box(0.05, 0.05, 0.10).translate((0.775, -0.025, 0.0))


def test_a_mesh_file_is_refused_with_how_to_sample_it(capsys, tmp_path):
    o3d = pytest.importorskip("open3d")
    path = tmp_path / "box_mesh.ply"
    o3d.io.write_triangle_mesh(str(path), _box_mesh(o3d))
    assert_usage_error(
        capsys,
        ["estimate", "--target", path],
        "box_mesh.ply",
        "triangle mesh",
        "8 vertices",
        "12 faces",
        "sample_points_uniformly",
    )
    assert_usage_error(
        capsys,
        ["estimate", "--example", "box", "--environment", path],
        "environment cloud",
        "triangle mesh",
    )
    # ... and the sampled surface is a cloud the estimator grasps
    o3d.utility.random.seed(0)
    o3d.io.write_point_cloud(
        str(tmp_path / "box.ply"), _box_mesh(o3d).sample_points_uniformly(3000)
    )
    d = estimate_json(capsys, "--target", tmp_path / "box.ply", "--gripper", "robotiq_2f85")
    assert 0.05 <= d["width"] <= 0.085


# -- methods and options ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv, fragments",
    [
        (
            ["--mode", "paper", "--from-above", "30"],
            ("--from-above 30", "'paper'", "no approach cone", "--method adaptive"),
        ),
        (["--method", "paper", "--from-above", "30"], ("--from-above 30", "'paper'")),
        (
            ["--method", "antipodal", "--from-above", "20"],
            ("--from-above 20", "'antipodal'", "ignore"),
        ),
        (
            ["--mode", "paper", "--method", "adaptive"],
            ("--mode paper", "--method adaptive", "disagree"),
        ),
    ],
)
def test_options_a_method_would_ignore_are_refused(capsys, argv, fragments):
    assert_usage_error(capsys, ["estimate", "--example", "box", *argv], *fragments)


def test_mode_paper_runs_the_paper_method(capsys):
    by_mode = estimate_json(capsys, "--example", "box", "--mode", "paper")
    by_method = estimate_json(capsys, "--example", "box", "--method", "paper")
    adaptive = estimate_json(capsys, "--example", "box")
    assert by_mode["mode"] == "paper" and np.allclose(by_mode["T_WG"], by_method["T_WG"])
    assert adaptive["mode"] == "adaptive" and not np.allclose(adaptive["T_WG"], by_mode["T_WG"])
    status, out, _ = run(capsys, "estimate", "--example", "box", "--mode", "paper")
    assert status == 0 and "method       paper" in out


# -- grippers --------------------------------------------------------------------------------------
GRIPPER_YAML = """\
# a 110 mm gripper
name: my_gripper
max_opening: 0.11
pad_length: 0.03
pad_width: 0.02
finger_length: 0.05
housing: [0.14, 0.07, 0.09]
max_force: 80
"""


def test_gripper_spec_file(capsys, tmp_path):
    path = tmp_path / "g.yaml"
    path.write_text(GRIPPER_YAML)
    spec = load_gripper_spec(path)
    assert spec == GripperSpec.custom(
        "my_gripper", 0.11, 0.03, 0.02, finger_length=0.05, housing=(0.14, 0.07, 0.09), max_force=80
    )
    d = estimate_json(capsys, "--example", "box", "--environment-example", "--gripper-spec", path)
    assert d["gripper"] == "my_gripper" and 0 < d["width"] <= 0.11
    # the 11 cm opening grasps the box across a side the 95 mm AG-95 cannot span
    assert d["width"] > estimate_json(capsys, "--example", "box", "--environment-example")["width"]
    status, out, _ = run(capsys, "estimate", "--example", "box", "--gripper-spec", path)
    assert status == 0 and f"from {path}" in out


@pytest.mark.parametrize(
    "text, fragments",
    [
        ("name: g\nmax_opening: 0.1\npad_length: 0.03\n", ("missing pad_width",)),
        (
            "name: g\nmax_opening: 0.1\npad_length: 0.03\npad_width: 0.02\nstroke: 3\n",
            ("unknown key", "stroke"),
        ),
        (
            "name: g\nmax_opening: .nan\npad_length: 0.03\npad_width: 0.02\n",
            ("max_opening", "finite number"),
        ),
        (
            "name: g\nmax_opening: '0.1'\npad_length: 0.03\npad_width: 0.02\n",
            ("max_opening", "finite number"),
        ),
        ("name: g\nmax_opening: -0.1\npad_length: 0.03\npad_width: 0.02\n", ("max_opening", "> 0")),
        (
            "name: g\nmax_opening: 0.1\npad_length: 0.03\npad_width: 0.02\nhousing: [0.1, 0.1]\n",
            ("housing", "three"),
        ),
        ("- 0.1\n- 0.2\n", ("must be a mapping",)),
        ("a: &x [1, 2]\nb: *x\n", ("aliases",)),
        ("name: [unclosed\n", ("cannot be read as YAML",)),
    ],
)
def test_bad_gripper_spec_files_say_what_is_wrong(capsys, tmp_path, text, fragments):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert_usage_error(
        capsys, ["estimate", "--example", "box", "--gripper-spec", path], "bad.yaml", *fragments
    )


def test_gripper_spec_file_problems_before_parsing(capsys, tmp_path):
    assert_usage_error(
        capsys,
        ["estimate", "--example", "box", "--gripper-spec", tmp_path / "none.yaml"],
        "none.yaml",
        "not found",
    )
    big = tmp_path / "big.yaml"
    big.write_text("name: g\n" + "# padding\n" * 10000)
    assert_usage_error(
        capsys, ["estimate", "--example", "box", "--gripper-spec", big], "big.yaml", "bytes"
    )
    assert_usage_error(
        capsys,
        ["estimate", "--example", "box", "--gripper", "ag95", "--gripper-spec", big],
        "not allowed with",
    )


def test_the_demo_refuses_a_custom_gripper_saying_why(capsys, tmp_path):
    path = tmp_path / "g.yaml"
    path.write_text(GRIPPER_YAML)
    assert_usage_error(
        capsys,
        ["demo", "--gripper-spec", path],
        "--gripper-spec",
        "Drake model",
        "ag95",
        "robotiq_2f85",
        "egrasp estimate",
    )


def test_robotiq_2f140_preset(capsys):
    assert GRIPPERS["robotiq_2f140"] is ROBOTIQ_2F140
    assert ROBOTIQ_2F140.max_opening == pytest.approx(
        0.140
    ) and ROBOTIQ_2F140.max_force == pytest.approx(125.0)
    wide = estimate_json(
        capsys, "--example", "box", "--environment-example", "--gripper", "robotiq_2f140"
    )
    assert wide["gripper"] == "robotiq_2f140" and 0.095 < wide["width"] <= 0.140


def test_help_says_which_gripper_each_command_uses(capsys):
    _, out, _ = run(capsys, "estimate", "--help")
    assert (
        "default ag95" in out
        and "robotiq_2f85" in out
        and "--gripper-spec" in out
        and "robotiq_2f140" in out
    )
    _, out, _ = run(capsys, "demo", "--help")
    assert "Robotiq 2F-85" in out and "AG-95" in out


# -- help texts ----------------------------------------------------------------------------------
def _subparsers():
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return sub.choices


@pytest.mark.parametrize("command", sorted(_subparsers()))
def test_every_option_says_what_it_does_and_its_default(command):
    p = _subparsers()[command]
    for action in p._actions:
        if (
            isinstance(action, (argparse._HelpAction, argparse._VersionAction))
            or action.help == argparse.SUPPRESS
        ):
            continue
        name = "/".join(action.option_strings) or action.dest
        assert action.help and len(action.help) > 10, f"egrasp {command} {name}: no help text"
        has_default = isinstance(action.default, np.ndarray) or action.default not in (None, False)
        if action.option_strings and has_default:
            assert "default" in action.help, (
                f"egrasp {command} {name}: the help does not give the default"
            )


# -- a closed pipe ---------------------------------------------------------------------------------
def test_a_closed_stdout_ends_quietly():
    # `egrasp estimate ... | head`: the reader is gone before the output is written
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "egrasp_drake.apps.cli",
            "estimate",
            "--example",
            "can",
            "--environment-example",
            "--json",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=_env(),
    )
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert proc.returncode == 141, (proc.returncode, err)
    assert err == "", err


def test_json_output_is_whole_when_read(capsys):
    d = json.loads(run(capsys, "estimate", "--example", "can", "--json")[1])
    assert d["gripper"] == "ag95"
