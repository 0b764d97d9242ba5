"""Real RealSense frames from ../shared/data/real_rgbd (see its README); the
tests skip when the folder is absent (a fresh clone has no shared/)."""

from __future__ import annotations

from pathlib import Path

import pytest

REAL_RGBD = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real_rgbd"


def frame_path(index: int) -> Path:
    path = REAL_RGBD / f"uois_realsense_{index:02d}.npz"
    if not path.is_file():
        pytest.skip(
            f"real RGB-D frames not found at {REAL_RGBD} (../shared/data is absent in a fresh "
            "clone)"
        )
    return path


@pytest.fixture(scope="session")
def frame0_path() -> Path:
    return frame_path(0)
