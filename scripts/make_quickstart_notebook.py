"""Writes notebooks/quickstart.ipynb (run: python scripts/make_quickstart_notebook.py).

The notebook is kept as a generated file so that its cells stay reviewable as
code here; tests/test_notebooks.py executes it."""

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

cells = [
    new_markdown_cell("""# egrasp-drake quickstart

Build the simulated station, look through the wrist camera, fit the ellipsoid,
estimate and validate a grasp, then run the whole pick in Drake.
Frames and units: see `docs/algorithm.md` (W world, z up; G the grasp frame, +z_G the
approach, +x_G the closing axis)."""),
    new_code_cell("""import numpy as np
import matplotlib.pyplot as plt

from egrasp_drake import GraspEstimator, GraspEstimatorParams, fit_ellipsoid
from egrasp_drake.apps.pick import TrialSetup, make_simulated_pick, set_trial
from egrasp_drake.systems.scenario import load_scenario
from egrasp_drake.systems.drake_values import rgb_array, depth_array, label_array

# sim/tabletop.yaml: UR10-class arm, Robotiq 2F-85, wrist D455, a can
scenario = load_scenario("tabletop")
# the station, the pick diagram on it, the can's prompt from the labels
pick = make_simulated_pick(scenario)
context = pick.diagram.CreateDefaultContext()
# the trial's noise and placement
set_trial(pick, context, scenario, TrialSetup(noise=0.005, seed=0), look_at=False)
ports = range(pick.station.num_output_ports())
print([pick.station.get_output_port(i).get_name() for i in ports])"""),
    new_markdown_cell("## What the wrist camera sees"),
    new_code_cell("""station_context = pick.station.GetMyContextFromRoot(context)
cam = pick.camera
rgb = rgb_array(pick.station.GetOutputPort(f"{cam}.rgb_image").Eval(station_context))
depth = depth_array(pick.station.GetOutputPort(f"{cam}.depth_image").Eval(station_context))
fig, ax = plt.subplots(1, 2, figsize=(12, 3.5))
ax[0].imshow(rgb); ax[0].set_title("rgb"); ax[0].axis("off")
im = ax[1].imshow(np.where(np.isfinite(depth), depth, np.nan))
ax[1].set_title("depth (m)"); ax[1].axis("off")
plt.colorbar(im, ax=ax[1]);"""),
    new_markdown_cell("## The target cloud and its ellipsoid"),
    new_code_cell("""extraction_context = pick.extraction.GetMyContextFromRoot(context)
from egrasp_drake.systems.drake_values import from_point_cloud
target = from_point_cloud(pick.extraction.GetOutputPort("target_cloud").Eval(extraction_context))
environment = from_point_cloud(
    pick.extraction.GetOutputPort("environment_cloud").Eval(extraction_context)
)
ellipsoid = fit_ellipsoid(target)
print(f"{len(target)} target points, {len(environment)} environment points")
print("ellipsoid:", ellipsoid.method, "centre", np.round(ellipsoid.center, 3),
      "radii (mm)", np.round(1e3 * ellipsoid.radii, 1))

# the ellipsoid as a shaded surface: centre + R (radii * unit sphere)
u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.linspace(0, np.pi, 20))
sphere = np.stack((np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)), axis=-1)
surface = ellipsoid.center + (sphere * ellipsoid.radii) @ ellipsoid.R.T
fig = plt.figure(figsize=(6, 5))
ax = fig.add_subplot(projection="3d")
ax.plot_surface(*np.moveaxis(surface, -1, 0), color="tab:blue", alpha=0.45, linewidth=0.3,
                edgecolor="navy", shade=True, label="fitted ellipsoid")
ax.scatter(*target[::3].T, s=2, c="red", depthshade=False, label="target points")
ax.set_box_aspect(np.ptp(surface.reshape(-1, 3), axis=0))
ax.set_xlabel("x (m)"); ax.set_ylabel("y (m)")
ax.legend(loc="upper left");"""),
    new_markdown_cell("## Estimate and validate the grasp"),
    new_code_cell("""params = GraspEstimatorParams(gripper=scenario.gripper.spec.spec)
grasp = GraspEstimator(params).estimate(target, environment, X_WB=np.eye(4))
print("grasp position", np.round(grasp.position, 3), "approach", np.round(grasp.approach, 2),
      "closing", np.round(grasp.closing, 2), f"width {1e3 * grasp.width:.0f} mm",
      f"in {1e3 * grasp.timings['total']:.1f} ms")
# the GraspValidatorSystem's validator
result = pick.validator.validator.validate(grasp, environment)
print(result.summary())
print("joint targets (rad): pregrasp", np.round(result.q_pregrasp, 2),
      "grasp", np.round(result.q_grasp, 2))"""),
    new_markdown_cell(
        "## Run the whole pick\n`run_pick` builds its own diagram, simulates observe -> approach "
        "-> close -> lift 0.22 m -> hold 1 s, and judges the outcome on the simulated object: "
        "success when it ends at least 0.20 m up, still between the fingers "
        "(`egrasp_drake/apps/success.py`)."
    ),
    new_code_cell("""from egrasp_drake.apps.pick import run_pick
trial = run_pick("tabletop", "can", TrialSetup(noise=0.005, seed=0), details=True)
print(trial.outcome, f"lifted {trial.lifted_height:.3f} m",
      {k: round(v, 3) for k, v in trial.timings.items()})
from egrasp_drake.apps.visualize import demo_figure

seen = trial.details.observation
demo_figure(seen.camera_rgb, seen.intrinsics, seen.X_WC.GetAsMatrix4(),
            trial.details.status.grasp, seen.target_cloud, title=f"{trial.object}: {trial.outcome}",
            near_mask=seen.camera_depth == 0)"""),
]
nb = new_notebook(
    cells=cells,
    metadata={"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}},
)
out = Path(__file__).resolve().parents[1] / "notebooks" / "quickstart.ipynb"
out.parent.mkdir(exist_ok=True)
nbformat.write(nb, out)
print(f"wrote {out}")
