"""A worker reuses one pick diagram across the trials of an object; a trial's
outcome must not depend on which trials ran before it in that worker.

The trials run in a child process rendering with Mesa's softpipe
(``GALLIUM_DRIVER=softpipe``), not the default llvmpipe.  llvmpipe's renders
are not bit-reproducible across the GL contexts of one process: with the same
camera and scene, a reused diagram's later context rendered one pixel at the
can's contact with the table (a depth tie between the can and the table) as
table, a fresh diagram as can, after any earlier diagram in the process (the
failure CI saw: 0.4 mm of lift apart, the grasp 1.9 mm apart).  softpipe
renders them alike, in every order tried, so the child can hold the reuse to
the bit.  (On a GPU, GALLIUM_DRIVER does nothing.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

_TRIALS = r"""
import json
from egrasp_drake.apps.bench import runner
from egrasp_drake.apps.bench.grid import GRID_DIR, grid_from_text

# d1 first, then d3: the second trial reuses the first one's diagram, whose scenario holds
# the d1 annulus; the camera must look at d3's (a regression: it looked at d1's, the can
# was out of view and the trial failed "perception")
grid = grid_from_text(
    "name: reuse\n"
    "scenario: ../tabletop.yaml\n"
    "trials: 1\n"
    "objects: [can]\n"
    "distances:\n"
    "  - {name: d1, min: 0.6, max: 0.8}\n"
    "  - {name: d3, min: 1.0, max: 1.2}\n"
    "noise_mm: [5]\n"
    "seed: 0\n",
    base_dir=GRID_DIR,
)
settings = runner.TrialSettings.from_grid(grid)
trials = grid.all_trials(["adaptive"])
# an earlier diagram in the process first (the history under which llvmpipe differed)
runner.run_trial(trials[0], settings, reuse=False)
runner._DIAGRAMS.clear()
keep = ("cell", "outcome", "reason", "lifted_height", "failure_stage")
out = {
    "bins": [t.bin.name for t in trials],
    "reused": [runner.run_trial(t, settings, reuse=True) for t in trials],
    "fresh": [runner.run_trial(t, settings, reuse=False) for t in trials],
}
for k in ("reused", "fresh"):
    out[k] = [{f: r[f] for f in keep} for r in out[k]]
print(json.dumps(out))
"""


def test_reused_diagram_aims_the_camera_at_the_trials_own_bin():
    env = {**os.environ, "GALLIUM_DRIVER": "softpipe"}
    run = subprocess.run(
        [sys.executable, "-c", _TRIALS], env=env, capture_output=True, text=True, timeout=900
    )
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["bins"] == ["d1", "d3"]
    for r, f in zip(out["reused"], out["fresh"], strict=True):
        assert (r["outcome"], r["reason"]) == (f["outcome"], f["reason"]), r["cell"]
        assert r["lifted_height"] == pytest.approx(f["lifted_height"], abs=1e-6), r["cell"]
    # and the can was seen at d3 (the view, not luck, decided the stage)
    assert out["reused"][1]["failure_stage"] != "perception", out["reused"][1]["reason"]
