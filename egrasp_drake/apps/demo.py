"""``egrasp demo``: one full simulated pick, with files a person can look at.

Writes to ``--out`` (default ``demo_out/``):
  summary.json    the outcome, X_WG, width, the ellipsoid, timings, seeds;
  recording.html  a Meshcat recording (open it in any browser): the scene,
                  the perceived cloud, the fitted ellipsoid and the grasp frame;
  camera.png      the wrist camera's image at the observation (the dark
                  block in it is the gripper's own finger, a few cm from the
                  lens, nearer than the depth camera's 0.1 m range);
  grasp.png       that image with the target, the ellipsoid's outline, the
                  fingertips, the closing line and the approach drawn, and
                  beside it the target enlarged;
  frame.npz       that view as an RGB-D frame (rgb, depth in metres, K), the
                  input of ``egrasp estimate --rgbd``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from egrasp_drake.apps.pick import PickOptions, TrialResult, TrialSetup, run_pick

#: what run_demo writes into its folder
DEMO_FILES = ("summary.json", "recording.html", "camera.png", "grasp.png", "frame.npz")


def write_images(out: Path, result: TrialResult) -> None:
    """camera.png (the wrist camera's image as rendered), grasp.png (the
    two-panel :func:`~egrasp_drake.apps.visualize.demo_figure`) and frame.npz
    (that view as an RGB-D frame for ``egrasp estimate --rgbd``), from a
    result of ``run_pick(..., details=True)``."""
    import matplotlib.image

    from egrasp_drake.apps.visualize import demo_figure

    seen, grasp = result.details.observation, result.details.status.grasp
    rgb = seen.camera_rgb
    matplotlib.image.imsave(out / "camera.png", rgb)
    title = (
        f"{result.object}: {result.outcome}"
        + (f", width {1e3 * result.width:.0f} mm" if result.width else "")
        + (f" -- {result.reason}" if result.reason else "")
    )
    depth = seen.camera_depth
    pick = result.details.pick
    mode = pick.scenario.camera(pick.camera).mode
    fig = demo_figure(
        rgb,
        seen.intrinsics,
        seen.X_WC.GetAsMatrix4(),
        grasp,
        seen.target_cloud,
        title=title,
        near_mask=depth == 0.0,
        view=f"the {mode} camera's view",  # (wrist or fixed)
    )
    fig.savefig(out / "grasp.png")
    # Drake's depth: 0 nearer than the camera's range, inf beyond it; a frame has 0 for both
    np.savez_compressed(
        out / "frame.npz",
        rgb=rgb,
        depth=np.where(np.isfinite(depth), depth, 0.0).astype(np.float32),
        K=seen.intrinsics.K,
    )


def run_demo(
    scenario="tabletop",
    obj=None,
    trial: TrialSetup | None = None,
    options: PickOptions | None = None,
    out="demo_out",
    serve_meshcat=False,
    stream=None,
    extra: dict | None = None,
) -> TrialResult:
    """Run one pick (:func:`run_pick` with ``trial`` and ``options``: the defaults, or a
    benchmark trial's for its replay) and write the files above; returns the trial result.
    ``extra`` is added to summary.json.  It prints to ``stream`` (default: ``sys.stdout`` when
    called)."""
    from pydrake.geometry import Meshcat, MeshcatParams

    stream = sys.stdout if stream is None else stream
    trial = TrialSetup() if trial is None else trial
    options = PickOptions() if options is None else options

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # loopback only: the recording needs a Meshcat (a web server), not a network; on an
    # ephemeral port unless the live view is asked for (then the usual 7000, 7001, ...)
    meshcat = Meshcat(MeshcatParams(host="localhost", port=None if serve_meshcat else 0))
    if serve_meshcat:
        print(f"meshcat: {meshcat.web_url()}", file=stream, flush=True)
    t0 = time.perf_counter()
    result = run_pick(
        scenario,
        obj,
        trial,
        options,
        meshcat=meshcat,
        record=True,
        details=True,
    )
    wall = time.perf_counter() - t0
    (out / "recording.html").write_text(meshcat.StaticHtml())
    write_images(out, result)
    summary = {
        **result.to_dict(),
        "scenario": str(getattr(scenario, "source", scenario)),
        "seeds": {"placement": trial.placement, "noise": trial.seed},
        **(extra or {}),
        "wall_time": wall,
        "files": list(DEMO_FILES),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    t = result.timings
    print(
        f"object {result.object} at {result.distance:.2f} m, method {options.method}, noise "
        f"{1e3 * trial.noise:.1f} mm, seed {trial.seed}"
        + (f", placement seed {trial.placement_seed}" if trial.placement_seed is not None else ""),
        file=stream,
    )
    print(
        f"outcome: {result.outcome}"
        + (f" ({result.reason})" if result.reason else "")
        + f", lifted {result.lifted_height:.3f} m",
        file=stream,
    )
    print(
        "timings: "
        + ", ".join(
            f"{k} {1e3 * t[k]:.0f} ms"
            for k in ("perception", "estimation", "validation", "simulation", "build")
            if k in t
        )
        + f"; wall {wall:.2f} s",
        file=stream,
    )
    print(f"wrote {out}/{', '.join(DEMO_FILES)}", file=stream)
    if serve_meshcat and sys.stdin.isatty():
        input("meshcat is serving the live view; press Enter to quit ")
    return result
