"""Inputs that used to end in a traceback (or a silent answer) get a message
naming the value: a depth_scale stored as an array, non-finite pixel
prompts, a base pose at 1e308 m (or 10^10 m, which gave a grasp)."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake.apps.cli import main
from egrasp_drake.estimation.rgbd import FrameError, load_rgbd


def usage_error(capsys, *argv) -> str:
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    (line,) = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    return line


def frame_file(tmp_path, **extra):
    h, w = 48, 64
    p = tmp_path / "frame.npz"
    np.savez(
        p,
        depth=np.full((h, w), 500, np.uint16),
        rgb=np.zeros((h, w, 3), np.uint8),
        K=np.array([[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]]),
        **extra,
    )
    return p


def test_depth_scale_stored_as_an_array_is_refused(tmp_path, capsys):
    p = frame_file(tmp_path, depth_scale=np.array([0.001, 0.001]))
    with pytest.raises(FrameError, match=r"'depth_scale' must be one number .* shape \(2,\)"):
        load_rgbd(p)
    line = usage_error(capsys, "estimate", "--rgbd", p, "--prompt", "30,20")
    assert str(p) in line and "depth_scale" in line


def test_depth_scale_nan_or_text_is_refused_and_a_scalar_loads(tmp_path):
    with pytest.raises(FrameError, match="depth_scale.*must be finite"):
        load_rgbd(frame_file(tmp_path, depth_scale=np.float64("nan")))
    with pytest.raises(FrameError, match="'depth_scale' must be one number"):
        load_rgbd(frame_file(tmp_path, depth_scale=np.array("0.001")))
    frame = load_rgbd(frame_file(tmp_path, depth_scale=np.array([0.001])))
    assert frame.depth[0, 0] == pytest.approx(0.5)


@pytest.mark.parametrize("prompt", ["inf,1", "1,-inf", "nan,3"])
def test_non_finite_prompt_is_refused(tmp_path, capsys, prompt):
    line = usage_error(capsys, "estimate", "--rgbd", frame_file(tmp_path), "--prompt", prompt)
    assert "--prompt" in line and prompt in line


@pytest.mark.parametrize("pose", ["1e308,0,0", "1e10,0,0", "0,0,-150", "0,0,0,1e308"])
def test_absurd_base_pose_is_refused(capsys, pose):
    line = usage_error(capsys, "estimate", "--example", "can", f"--base-pose={pose}")
    assert "within 100 m" in line and pose in line


def test_a_sane_base_pose_still_gives_a_grasp(capsys):
    assert main(["estimate", "--example", "can", "--base-pose=-0.1,0,0,90"]) == 0
    assert "approach" in capsys.readouterr().out
