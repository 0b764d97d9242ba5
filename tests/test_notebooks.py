"""The notebooks run top to bottom (so they cannot rot), and their pictures show what they say."""

import base64
import io
from pathlib import Path

import matplotlib.image
import nbformat
import numpy as np
import pytest
from nbclient import NotebookClient

REPO = Path(__file__).resolve().parents[1]


def _blue_share(png: bytes) -> float:
    """The share of an image's pixels that are clearly blue (the fitted ellipsoid's colour)."""
    rgb = matplotlib.image.imread(io.BytesIO(png))[..., :3]
    return float(np.mean((rgb[..., 2] - rgb[..., 0] > 0.2) & (rgb[..., 2] > rgb[..., 1])))


@pytest.mark.parametrize("name", ["quickstart.ipynb"])
def test_notebook_executes(name, tmp_path):
    nb = nbformat.read(REPO / "notebooks" / name, as_version=4)
    NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "candidate 0 passed" in text or "passed" in text
    assert "success" in text, text[-2000:]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 3
    # the 3-D plot shows the fitted ellipsoid as a surface one can see, not a few faint dots
    (plot,) = [
        o
        for c in nb.cells
        if c.cell_type == "code" and 'projection="3d"' in c.source
        for o in c.get("outputs", [])
        if "image/png" in o.get("data", {})
    ]
    assert _blue_share(base64.b64decode(plot["data"]["image/png"])) > 0.03
