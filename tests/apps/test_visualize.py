"""The demo's pictures: the target enlarged beside the whole view, a legend
whose every entry can be seen, titles that fit, and the wrist camera's view
of its own gripper named rather than left as an unexplained block."""

from __future__ import annotations

import numpy as np
import pytest

from egrasp_drake import ROBOTIQ_2F85, GraspEstimator, GraspEstimatorParams
from egrasp_drake.apps.visualize import NEAR_LABEL, demo_figure, grasp_overlay, wrapped, zoom_window
from egrasp_drake.estimation.camera import CameraIntrinsics
from egrasp_drake.estimation.synthetic import cylinder_surface

W, H = 848, 480


@pytest.fixture(scope="module")
def scene():
    """A can 0.9 m below a camera looking straight down: small in a wide image, like the demo's."""
    can = cylinder_surface(0.033, 0.12, 3000, seed=1).points + [0.9, 0.0, 0.06]
    table = np.stack(
        np.meshgrid(np.linspace(0.5, 1.3, 60), np.linspace(-0.4, 0.4, 60), [0.0]), -1
    ).reshape(-1, 3)
    grasp = GraspEstimator(GraspEstimatorParams(gripper=ROBOTIQ_2F85)).estimate(
        can, table, X_WB=np.eye(4)
    )
    K = CameraIntrinsics.from_K(
        np.array([[420.0, 0, W / 2 - 0.5], [0, 420.0, H / 2 - 0.5], [0, 0, 1]]), W, H
    )
    T_WC = np.eye(4)
    T_WC[:3, :3] = [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]  # +z_C down, towards the table
    T_WC[:3, 3] = [0.75, 0.1, 1.0]
    rgb = np.full((H, W, 3), 150, np.uint8)
    near = np.zeros((H, W), bool)
    near[300:, 450:] = True
    return dict(rgb=rgb, K=K, T_WC=T_WC, grasp=grasp, target=can, near=near)


def _figure(scene, title="can: success"):
    return demo_figure(
        scene["rgb"],
        scene["K"],
        scene["T_WC"],
        scene["grasp"],
        scene["target"],
        title=title,
        near_mask=scene["near"],
    )


def _pixels(scene, points):
    from egrasp_drake.estimation.camera import project_points
    from egrasp_drake.estimation.frames import invert_transform, transform_points

    uv, z = project_points(transform_points(invert_transform(scene["T_WC"]), points), scene["K"])
    return uv[z > 0]


def test_the_target_is_enlarged_to_fill_its_panel(scene):
    fig = _figure(scene)
    whole, near = fig.axes
    uv = _pixels(scene, scene["target"])
    target_area = np.prod(np.ptp(uv, axis=0))
    assert target_area / (W * H) < 0.05  # in the whole view: a small spot
    x0, x1 = sorted(near.get_xlim())
    y0, y1 = sorted(near.get_ylim())
    assert (
        x0 <= uv[:, 0].min()
        and uv[:, 0].max() <= x1
        and y0 <= uv[:, 1].min()
        and uv[:, 1].max() <= y1
    )
    assert target_area / ((x1 - x0) * (y1 - y0)) > 0.2  # enlarged: a fifth of its panel or more
    assert (x1 - x0) / (y1 - y0) == pytest.approx(W / H)  # the image's own aspect
    assert sorted(whole.get_xlim()) == pytest.approx([-0.5, W - 0.5])


def test_zoom_window_stays_inside_the_image():
    assert zoom_window(np.array([[2.0, 3.0], [10.0, 12.0]]), (H, W)) == pytest.approx(
        (-0.5, 105.5, 59.5, -0.5)
    )
    x0, x1, y0, y1 = zoom_window(np.array([[840.0, 470.0]]), (H, W))
    assert x1 == pytest.approx(W - 0.5) and y0 == pytest.approx(H - 0.5)
    assert zoom_window(np.zeros((0, 2)), (H, W)) == (-0.5, W - 0.5, H - 0.5, -0.5)


def test_every_legend_entry_can_be_seen(scene):
    fig = _figure(scene)
    legend = fig.axes[1].get_legend()
    entries = dict(
        zip([t.get_text() for t in legend.get_texts()], legend.legend_handles, strict=True)
    )
    assert {"target points", "ellipsoid", "closing line", "fingertips", NEAR_LABEL} <= set(entries)
    marker = entries["target points"]
    assert marker.get_markersize() >= 4 and (marker.get_alpha() or 1.0) >= 0.8


def test_a_long_failure_title_is_wrapped_to_fit(scene):
    reason = (
        "no valid candidate: #0: the grasp pose is reachable only in collision: base -84.9 mm "
        "from the environment; #1: no IK solution for the grasp pose (out of reach or joint "
        "limits); #2: the lift pose is reachable only in collision"
    )
    fig = _figure(scene, title=f"box: no_valid_candidate, width 85 mm -- {reason}")
    fig.canvas.draw()
    title = fig._suptitle
    box = title.get_window_extent()
    assert title.get_text().count("\n") >= 1
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width and box.y1 <= fig.bbox.height
    for ax in fig.axes:  # above the panels, not over them
        assert box.y0 >= ax.get_window_extent().y1 - 1
    assert " ".join(title.get_text().split()) == " ".join(
        f"box: no_valid_candidate, width 85 mm -- {reason}".split()
    )


def test_wrapped_keeps_short_titles_on_one_line():
    assert wrapped("can: success, width 85 mm", 1696, 10) == "can: success, width 85 mm"
    assert all(len(line) <= 60 for line in wrapped("word " * 100, 500, 10).splitlines())


def test_the_gripper_in_front_of_the_lens_is_hatched_and_named(scene):
    from matplotlib.figure import Figure

    ax = Figure().add_subplot()
    grasp_overlay(
        ax, scene["rgb"], scene["K"], scene["T_WC"], None, scene["target"], near_mask=scene["near"]
    )
    assert [c for c in ax.collections if "//" in (getattr(c, "hatches", None) or [c.get_hatch()])]
    legend = ax.get_legend()
    entries = dict(
        zip([t.get_text() for t in legend.get_texts()], legend.legend_handles, strict=True)
    )
    assert entries[NEAR_LABEL].get_hatch() == "//"
    plain = Figure().add_subplot()
    grasp_overlay(plain, scene["rgb"], scene["K"], scene["T_WC"], None, scene["target"])
    assert NEAR_LABEL not in [t.get_text() for t in plain.get_legend().get_texts()]
