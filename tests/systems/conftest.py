"""Shared helpers of the station tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
SIM = REPO / "sim"
#: Real data from outside the project (absent in a user's fresh clone).
SHARED_DATA = REPO.parent / "shared" / "data"
REAL_RGBD = SHARED_DATA / "real_rgbd"

needs_real_rgbd = pytest.mark.skipif(
    not sorted(REAL_RGBD.glob("*.npz")),
    reason=f"real RGB-D frames not found in {REAL_RGBD} (../shared/data is not part of a fresh "
    "clone)",
)

#: A fixed camera 0.6 m above the table looking straight down (the mount
#: frame's z forward = world -z), the Elfin5 at its home pose out of view.
FIXED_CAMERA_SCENE = """
plant_config: {time_step: 0.005, discrete_contact_approximation: sap,
               contact_model: hydroelastic_with_fallback}
arm: {model: elfin5}
gripper: {model: ag95}
cameras:
  - mode: fixed
    pose: {translation: [1.0, 0.0, 0.6], rotation: !Rpy {deg: [180, 0, 0]}}
    config:
      name: top
      width: 848
      height: 480
      focal: !FovDegrees {x: 87, y: 58}
      z_near: 0.1
      z_far: 3.0
      rgb: true
      depth: true
      label: true
      renderer_name: vtk
      renderer_class: !RenderEngineVtkParams {}
supports:
  - {name: table, model: table, pose: {translation: [0.7, 0, 0]}}
objects:
"""


def fixed_camera_scenario(objects_yaml: str, source="<fixed camera scene>"):
    from egrasp_drake.systems.scenario import load_scenario

    return load_scenario(FIXED_CAMERA_SCENE + objects_yaml, source=source)


def write_fake_frames(folder: Path, n=3, width=64, height=48) -> list[Path]:
    """Small synthetic RGB-D frames in the real_rgbd layout."""
    K = np.array([[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]])
    paths = []
    for i in range(n):
        depth = np.full((height, width), 0.5 + 0.1 * i, np.float32)
        depth[0, 0] = 0.0
        rgb = np.full((height, width, 3), 10 * i, np.uint8)
        p = folder / f"frame_{i:02d}.npz"
        np.savez(p, depth=depth, rgb=rgb, K=K)
        paths.append(p)
    return paths
