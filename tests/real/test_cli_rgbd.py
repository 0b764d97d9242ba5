"""`egrasp estimate --rgbd` on the real frames (its time: benchmarks/bench_frame_to_grasp.py)."""

from __future__ import annotations

import json

from egrasp_drake.apps.cli import main
from tests.real.conftest import frame_path


def test_cli_json_and_overlay(tmp_path, capsys):
    out = tmp_path / "grasp.png"
    code = main(
        [
            "estimate",
            "--rgbd",
            str(frame_path(0)),
            "--prompt",
            "540,360",
            "--json",
            "--overlay",
            str(out),
        ]
    )
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert (
        data["inputs"]["segmenter"] == "region" and data["inputs"]["camera_pose"] == "table frame"
    )
    assert 0 < data["width"] <= 0.095 and out.stat().st_size > 10_000
    assert data["extraction"]["target_points"] > 500


def test_cli_errors_exit_2(tmp_path, capsys):
    assert main(["estimate", "--rgbd", str(frame_path(0)), "--prompt", "100,450"]) == 2
    assert "lies on the support plane" in capsys.readouterr().err
    assert main(["estimate", "--rgbd", str(frame_path(0))]) == 2
    assert "--prompt U,V, --box" in capsys.readouterr().err
    assert main(["estimate", "--example", "can", "--prompt", "1,2"]) == 2
    assert "need an RGB-D frame" in capsys.readouterr().err
    assert main(["estimate", "--rgbd", str(frame_path(0)), "--box", "1,2,3"]) == 2
    assert "4 comma-separated" in capsys.readouterr().err
