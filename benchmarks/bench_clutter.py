"""Segmentation and grasps on cluttered frames with truth (issue 11).

Renders clutter scenes with the simulated station
(:func:`egrasp_drake.systems.clutter.render_clutter_frame`: 5-10 objects on
the table, touching and apart, a fixed D455 0.5-1.0 m away, RealSense-like
depth noise and holes; the label image is the truth) and, for every object
with at least ``--min-pixels`` visible pixels:

* **mask IoU** of the default segmenter's mask against the object's labelled
  pixels, for a prompt at the object's centre pixel (the labelled pixel
  farthest from the mask's border) and for a box prompt (the labelled
  pixels' bounding box);
* **grasps** (``--grasps``): the frame pipeline (``estimate_from_frame``,
  the camera's true pose, Robotiq 2F-85) from the centre-pixel prompt, and
  on the grasp it returns (a) the estimator's hand contract
  (docs/design.md; :class:`~egrasp_drake.estimation.hand.HandModel` ``.test``)
  against every valid pixel of the frame outside the target mask and its
  rim (the sensor's mixed depths at the target's silhouette, at most 2 px
  from it and 1 cm from its points: ``pipeline._rim``), at full
  resolution (other objects, the table, the robot), each point tested
  exactly against the hand's boxes inflated by the clearance (but the
  support's own points, within 4 sigma of its noise, which the contract
  gives to the support), and the support plane fitted to them
  (``hand.fit_support``) as a half-space; (b) on the truth: no point of
  another object or of the robot (clean depth, full resolution) inside the
  fingers or the housing at the pre-grasp opening, and the closing line
  within 1 cm of at least 3 points of the prompted object.

Each mask's confidence (``Segmentation.score``, the region segmenter's
:class:`~egrasp_drake.estimation.segmentation.SegmentationConfidence`) is
recorded, and the summary says how well it separates good masks (IoU >= 0.8)
from bad: the rate among the top and the bottom half of the prompts by score,
and the ROC AUC.  ``--overlays DIR`` writes a picture of every prompt whose
IoU is below 0.8.

Rates come with their counts and Wilson 95 % intervals.  The segmenter was
tuned on seeds 0-7 (``--seeds 0-7``) and checked on seeds 8-29; the README
reports seeds 100-129, which were not looked at while tuning::

    python benchmarks/bench_clutter.py --seeds 100-129 --grasps --json out/clutter.json

``--real`` runs the default pipeline on the shared real frames 02 and 03
(touching objects; no truth: the overlays are for the eye) with the prompts
of :data:`REAL_PROMPTS` and the same hand-contract check::

    python benchmarks/bench_clutter.py --real --overlays docs/images
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

#: the shared real frames, beside the repository (absent in a fresh clone)
REAL_RGBD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real_rgbd"


def parse_seeds(text: str) -> list[int]:
    """``"100-129"`` or ``"0,3,5"`` (or a mix) -> list of ints."""
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return out


def centre_pixel(mask: np.ndarray) -> tuple[int, int]:
    """(u, v) of the mask pixel farthest from its border."""
    from scipy import ndimage

    dt = ndimage.distance_transform_edt(np.pad(mask, 1))[1:-1, 1:-1]
    v, u = np.unravel_index(int(np.argmax(dt)), mask.shape)
    return int(u), int(v)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = int(np.count_nonzero(a | b))
    return int(np.count_nonzero(a & b)) / union if union else 0.0


def grasp_checks(fg, cf, label: int, frame, gripper) -> dict:
    """The checks (a) and (b) of the module docstring on a frame grasp."""
    from egrasp_drake.estimation.camera import backproject_depth
    from egrasp_drake.estimation.frames import invert_transform, transform_points
    from egrasp_drake.estimation.hand import HandModel, Surroundings, fit_support

    g = fg.grasp
    opening = gripper.pregrasp_opening(g.width)
    R, origin = g.T_WG[:3, :3][None], g.position[None]
    # (a) the hand contract (docs/design.md) against everything else the frame saw: every valid
    # pixel outside the target, each tested exactly as a point against the inflated boxes, and
    # the support plane (fitted to them as the estimator fits it) as a half-space
    valid = frame.valid((0.1, 2.0)) & ~fg.clouds.target_mask & ~fg.clouds.rim_mask
    env_W = transform_points(fg.T_WC, frame.backproject(*np.nonzero(valid)[::-1]))
    hand = HandModel(gripper)
    support = fit_support(env_W, (0.0, 0.0, 1.0), fg.target)
    obstacles = env_W
    if (
        support is not None
    ):  # (the support's own points, within its noise band, are the half-space's)
        obstacles = env_W[support.height(env_W) > max(4.0 * support.noise, hand.clearance)]
    ok_points, why_points = hand.test(
        R, origin, [opening], Surroundings(obstacles, np.zeros(obstacles.shape[0]))
    )
    ok_plane, why_plane = True, [""]
    if support is not None:
        ok_plane, why_plane = hand.test(
            R,
            origin,
            [opening],
            Surroundings(np.zeros((0, 3)), np.zeros(0), support.normal, support.offset),
        )
        ok_plane = bool(ok_plane[0])
    # (b) on the truth: other bodies' points (clean depth) in the hand, the closing line on the
    # object
    K = frame.intrinsics
    body_labels = {o["label"] for o in cf.objects.values()} | set(cf.robot_labels)
    others = (cf.labels != label) & (cf.depth_clean > 0) & np.isin(cf.labels, list(body_labels))
    pts_o = (
        transform_points(cf.X_WC, backproject_depth(cf.depth_clean, K, mask=others))
        if others.any()
        else np.zeros((0, 3))
    )
    mine = (cf.labels == label) & (cf.depth_clean > 0)
    pts_t = transform_points(cf.X_WC, backproject_depth(cf.depth_clean, K, mask=mine))
    inside = 0
    if pts_o.shape[0]:
        loc = transform_points(invert_transform(g.T_WG), pts_o)
        for box in gripper.collision_boxes(opening)[:3]:
            inside += int(np.count_nonzero(box.contains(loc)))
    tips = g.fingertip_positions()
    ab = tips[1] - tips[0]
    t = np.clip((pts_t - tips[0]) @ ab / (ab @ ab), 0.0, 1.0)
    near_line = int(
        np.count_nonzero(np.linalg.norm(pts_t - (tips[0] + t[:, None] * ab), axis=1) <= 0.01)
    )
    return {
        "contract": bool(ok_points[0]) and ok_plane,
        "contract_reason": "; ".join(r for r in (str(why_points[0]), str(why_plane[0])) if r),
        "others_in_hand": inside,
        "closing_on_object": near_line >= 3,
        "environment_points": int(env_W.shape[0]),
    }


def run(
    seeds,
    grasps: bool = False,
    min_pixels: int = 300,
    verbose: bool = True,
    overlays: Path | None = None,
) -> dict:
    """The rows and summary of the module docstring on scenes ``seeds``; with
    ``overlays``, a picture of each prompt whose mask IoU is below 0.8 there
    (:func:`_save_failure`)."""
    from egrasp_drake.estimation.errors import EgraspError
    from egrasp_drake.estimation.grasp import GraspEstimator
    from egrasp_drake.estimation.gripper import ROBOTIQ_2F85
    from egrasp_drake.estimation.params import GraspEstimatorParams
    from egrasp_drake.estimation.pipeline import estimate_from_frame
    from egrasp_drake.estimation.rgbd import RGBDFrame
    from egrasp_drake.estimation.segmentation import Prompt, RegionGrowingSegmenter
    from egrasp_drake.systems.clutter import render_clutter_frame

    seg = RegionGrowingSegmenter()
    method = GraspEstimator(GraspEstimatorParams(gripper=ROBOTIQ_2F85))
    rows = []
    for seed in seeds:
        cf = render_clutter_frame(seed)
        frame = RGBDFrame(cf.rgb, cf.depth, cf.K, source=f"clutter scene {seed}")
        for name, o in cf.objects.items():
            truth = cf.labels == o["label"]
            if np.count_nonzero(truth) < min_pixels:
                continue
            u, v = centre_pixel(truth)
            vs, us = np.nonzero(truth)
            box = (int(us.min()), int(vs.min()), int(us.max()), int(vs.max()))
            row = {
                "seed": seed,
                "object": name,
                "model": o["model"],
                "touching": bool(o["touching"]),
                "pixels": int(np.count_nonzero(truth)),
                "point": (u, v),
                "box": box,
            }
            for kind, prompt in (("point", Prompt(point=(u, v))), ("box", Prompt(box=box))):
                t0 = time.perf_counter()
                mask = None
                try:
                    sg = seg.segment(frame, prompt)
                    mask = sg.mask
                    row[f"iou_{kind}"] = iou(mask, truth)
                    row[f"error_{kind}"] = ""
                    row[f"score_{kind}"] = sg.score
                    row[f"confidence_{kind}"] = sg.confidence.to_dict()
                except EgraspError as exc:
                    row[f"iou_{kind}"], row[f"error_{kind}"] = 0.0, str(exc)
                    row[f"score_{kind}"], row[f"confidence_{kind}"] = None, None
                row[f"seconds_{kind}"] = time.perf_counter() - t0
                if overlays is not None and row[f"iou_{kind}"] < 0.8:
                    _save_failure(
                        overlays / f"clutter_{seed}_{name}_{kind}.png", cf.rgb, truth, mask, prompt
                    )
            if grasps:
                try:
                    fg = estimate_from_frame(
                        frame, Prompt(point=(u, v)), segmenter=seg, method=method, T_WC=cf.X_WC
                    )
                    row.update(grasp_checks(fg, cf, o["label"], frame, ROBOTIQ_2F85))
                    row["grasp"] = True
                    row["frame_seconds"] = fg.timings["total"]
                except EgraspError as exc:
                    row.update({"grasp": False, "grasp_error": str(exc)})
            rows.append(row)
            if verbose:
                extra = ""
                if grasps:
                    if not row["grasp"]:
                        verdict = "-"
                    else:
                        verdict = "contract ok" if row["contract"] else "CONTRACT"
                    extra = f" grasp {verdict}" + (
                        f" others-in-hand {row['others_in_hand']} on-object "
                        f"{row['closing_on_object']}"
                        if row.get("grasp")
                        else ""
                    )
                sc = row["score_point"]
                print(
                    f"seed {seed} {name:16s} iou point {row['iou_point']:.2f} box "
                    f"{row['iou_box']:.2f} score {'-' if sc is None else f'{sc:.2f}'}{extra}",
                    flush=True,
                )
    return {"seeds": list(seeds), "rows": rows, "summary": summarise(rows, grasps)}


def roc_auc(scores, good) -> float:
    """The probability that a good case scores above a bad one (ties count half); NaN
    without both."""
    scores, good = np.asarray(scores, float), np.asarray(good, bool)
    pos, neg = scores[good], scores[~good]
    if pos.size == 0 or neg.size == 0:
        return float("nan")
    above = (pos[:, None] > neg[None, :]).mean()
    ties = (pos[:, None] == neg[None, :]).mean()
    return float(above + 0.5 * ties)


def _save_failure(path: Path, rgb, truth, mask, prompt) -> None:
    """A crop of the frame about a prompt's object: the mask's pixels on the object
    blue, its pixels off the object red, the object's pixels it missed green, the
    prompt (pixel or box) yellow."""
    from PIL import Image

    img = rgb.astype(np.float64).copy()
    mask = np.zeros_like(truth) if mask is None else mask
    for sel, colour in (
        (truth & ~mask, (0, 255, 0)),
        (mask & ~truth, (255, 0, 0)),
        (mask & truth, (0, 0, 255)),
    ):
        img[sel] = 0.4 * img[sel] + 0.6 * np.array(colour, float)
    h, w = truth.shape
    if prompt.point is not None:
        u, v = prompt.point
        img[max(0, v - 4) : v + 5, u] = img[v, max(0, u - 4) : u + 5] = (255, 255, 0)
    else:
        u0, v0, u1, v1 = prompt.box
        img[v0 : v1 + 1, [u0, u1]] = (255, 255, 0)
        img[[v0, v1], u0 : u1 + 1] = (255, 255, 0)
    vs, us = np.nonzero(truth | mask)
    r0, r1 = max(0, vs.min() - 40), min(h, vs.max() + 41)
    c0, c1 = max(0, us.min() - 40), min(w, us.max() + 41)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(img[r0:r1, c0:c1].astype(np.uint8)).save(path)


def summarise(rows, grasps: bool) -> dict:
    from egrasp_drake.apps.bench.report import wilson

    def rate(k, n):
        lo, hi = wilson(k, n) if n else (0.0, 0.0)
        return {"k": int(k), "n": int(n), "rate": k / n if n else 0.0, "wilson95": [lo, hi]}

    out = {}
    for kind in ("point", "box"):
        for subset, sel in (
            ("all", rows),
            ("touching", [r for r in rows if r["touching"]]),
            ("apart", [r for r in rows if not r["touching"]]),
        ):
            out[f"iou>=0.8 {kind} {subset}"] = rate(
                sum(r[f"iou_{kind}"] >= 0.8 for r in sel), len(sel)
            )
        out[f"median iou {kind}"] = (
            float(np.median([r[f"iou_{kind}"] for r in rows])) if rows else 0.0
        )
        # the confidence score: how well it ranks the good masks (IoU >= 0.8) above the bad
        scored = [r for r in rows if r.get(f"score_{kind}") is not None]
        if scored:
            sc = np.array([r[f"score_{kind}"] for r in scored])
            good = np.array([r[f"iou_{kind}"] >= 0.8 for r in scored])
            order = np.argsort(-sc, kind="stable")
            half = len(order) // 2
            top, bottom = good[order[:half]], good[order[half:]]
            out[f"iou>=0.8 {kind} top half by score"] = rate(top.sum(), top.size)
            out[f"iou>=0.8 {kind} bottom half by score"] = rate(bottom.sum(), bottom.size)
            out[f"score roc auc {kind}"] = roc_auc(sc, good)
        out[f"median seconds {kind}"] = (
            float(np.median([r[f"seconds_{kind}"] for r in rows])) if rows else 0.0
        )
    if grasps:
        found = [r for r in rows if r.get("grasp")]
        out["grasp found"] = rate(len(found), len(rows))
        out["hand contract (of found)"] = rate(sum(r["contract"] for r in found), len(found))
        out["no other body in the hand (of found)"] = rate(
            sum(r["others_in_hand"] == 0 for r in found), len(found)
        )
        out["closing across the object (of found)"] = rate(
            sum(r["closing_on_object"] for r in found), len(found)
        )
        good = sum(
            r["contract"] and r["others_in_hand"] == 0 and r["closing_on_object"] for r in found
        )
        out["all checks (of all prompts)"] = rate(good, len(rows))
    return out


#: Prompts on the shared real frames with touching objects (../shared/data/real_rgbd), by eye
REAL_PROMPTS = {
    2: {
        "soup can": (150, 180),
        "potted meat can": (150, 262),
        "mustard bottle": (185, 125),
        "cracker box": (262, 70),
        "drill": (385, 175),
        "mug": (482, 135),
        "can in the bowl": (310, 200),
        "teal bowl (rim)": (262, 190),
    },
    3: {
        "soup can": (150, 180),
        "potted meat can": (150, 262),
        "mustard bottle": (185, 125),
        "cracker box": (262, 70),
        "drill": (385, 175),
        "mug": (490, 120),
        "water bottle": (530, 160),
        "can in the bowl": (310, 200),
    },
}


def real_frames(folder: Path, out: Path | None = None, verbose: bool = True) -> list[dict]:
    """The default pipeline on the real frames 02 and 03 (touching objects) with
    :data:`REAL_PROMPTS`, and on the bundled clutter frame with its objects' centre pixels:
    per prompt the mask's size, whether a grasp was found, the hand contract against every
    other valid pixel (as in :func:`grasp_checks`), the closing line on the target and the
    approach from the camera's side; with ``out``, one overlay per frame (each prompt's mask in
    its own colour, the closing line between the fingertips in red, the prompts as crosses)."""
    from egrasp_drake.data import frame_info, frame_path

    jobs = [
        (f"{i:02d}", folder / f"uois_realsense_{i:02d}.npz", prompts)
        for i, prompts in REAL_PROMPTS.items()
    ]
    bundled = {
        name: tuple(o["centre_pixel"]) for name, o in frame_info("clutter")["objects"].items()
    }
    jobs.append(("clutter", frame_path("clutter"), bundled))
    from egrasp_drake.estimation.errors import EgraspError
    from egrasp_drake.estimation.frames import invert_transform, transform_points
    from egrasp_drake.estimation.gripper import AG95
    from egrasp_drake.estimation.hand import HandModel, Surroundings, fit_support
    from egrasp_drake.estimation.pipeline import estimate_from_frame
    from egrasp_drake.estimation.rgbd import load_rgbd

    rows = []
    for index, path, prompts in jobs:
        if not path.is_file():
            print(f"{path}: not found (../shared/data is absent in a fresh clone); skipped")
            continue
        frame = load_rgbd(path)
        picture = frame.rgb.astype(np.float64).copy()
        colours = np.array(
            [
                [255, 200, 0],
                [0, 200, 255],
                [255, 0, 200],
                [120, 255, 0],
                [255, 120, 0],
                [0, 120, 255],
                [200, 0, 255],
                [0, 255, 160],
            ],
            float,
        )
        lines = []
        for k, (name, prompt) in enumerate(prompts.items()):
            row = {"frame": index, "object": name, "prompt": prompt}
            try:
                fg = estimate_from_frame(frame, prompt)
            except EgraspError as exc:
                row.update({"grasp": False, "error": str(exc)})
                rows.append(row)
                if verbose:
                    print(f"frame {index} {name:18s} no grasp: {exc}")
                continue
            m = fg.clouds.target_mask
            picture[m] = 0.45 * picture[m] + 0.55 * colours[k % len(colours)]
            g = fg.grasp
            opening = AG95.pregrasp_opening(g.width)
            valid = frame.valid((0.1, 2.0)) & ~m & ~fg.clouds.rim_mask
            env_W = transform_points(fg.T_WC, frame.backproject(*np.nonzero(valid)[::-1]))
            support = fit_support(env_W, (0.0, 0.0, 1.0), fg.target)
            hand = HandModel(AG95)
            obstacles = (
                env_W
                if support is None
                else env_W[support.height(env_W) > max(4.0 * support.noise, hand.clearance)]
            )
            R, origin = g.T_WG[:3, :3][None], g.position[None]
            ok = bool(
                hand.test(R, origin, [opening], Surroundings(obstacles, np.zeros(len(obstacles))))[
                    0
                ][0]
            )
            if support is not None:
                ok &= bool(
                    hand.test(
                        R,
                        origin,
                        [opening],
                        Surroundings(np.zeros((0, 3)), np.zeros(0), support.normal, support.offset),
                    )[0][0]
                )
            tips = g.fingertip_positions()
            ab = tips[1] - tips[0]
            t = np.clip((fg.target - tips[0]) @ ab / (ab @ ab), 0.0, 1.0)
            on_line = int(
                np.count_nonzero(
                    np.linalg.norm(fg.target - (tips[0] + t[:, None] * ab), axis=1) <= 0.01
                )
            )
            ray = g.position - fg.camera_position
            row.update(
                {
                    "grasp": True,
                    "mask_pixels": int(m.sum()),
                    "width": g.width,
                    "contract": ok,
                    "closing_on_target": on_line >= 3,
                    "from_camera_side": bool(g.approach @ ray / np.linalg.norm(ray) > 0.2),
                    "frame_seconds": fg.timings["total"],
                }
            )
            rows.append(row)
            tips_C = transform_points(invert_transform(fg.T_WC), tips)
            K = frame.K
            uv = (tips_C[:, :2] / tips_C[:, 2:]) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
            lines.append(uv)
            if verbose:
                print(
                    f"frame {index} {name:18s} mask {row['mask_pixels']:6d} px, width "
                    f"{1e3 * g.width:.0f} mm, contract {'ok' if ok else 'FAILS'}, closing on "
                    f"target {row['closing_on_target']}, from the camera's side "
                    f"{row['from_camera_side']}"
                )
        if out is not None:
            _save_overlay(out / f"clutter_frame_{index}.jpg", picture, lines, prompts)
    return rows


def _save_overlay(path: Path, picture: np.ndarray, lines, prompts) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, w = picture.shape[:2]
    fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.imshow(picture.astype(np.uint8))
    for uv in lines:
        ax.plot(uv[:, 0], uv[:, 1], "-", color="red", lw=2)
        ax.plot(uv[:, 0], uv[:, 1], "o", mfc="white", mec="red", ms=5)
    for u, v in prompts.values():
        ax.plot([u], [v], "+", color="black", ms=9, mew=2)
    ax.set_axis_off()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, **({"pil_kwargs": {"quality": 85}} if path.suffix == ".jpg" else {}))
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--seeds", default="100-129", help="scene seeds, e.g. 100-129 or 0,1,2 (default 100-129)"
    )
    ap.add_argument(
        "--grasps", action="store_true", help="also estimate a grasp per centre prompt and check it"
    )
    ap.add_argument(
        "--min-pixels", type=int, default=300, help="objects with fewer visible pixels are skipped"
    )
    ap.add_argument("--json", type=Path, help="write the rows and the summary here")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument(
        "--real",
        type=Path,
        metavar="DIR",
        nargs="?",
        const=REAL_RGBD,
        help=f"instead: the real frames 02 and 03 of DIR (default {REAL_RGBD}) and the bundled "
        "frame",
    )
    ap.add_argument(
        "--overlays",
        type=Path,
        metavar="DIR",
        help="write overlays here: with --real one per frame, else one per prompt with IoU < 0.8",
    )
    args = ap.parse_args(argv)
    if args.real is not None:
        rows = real_frames(args.real, args.overlays, verbose=not args.quiet)
        found = [r for r in rows if r["grasp"]]
        for key in ("contract", "closing_on_target", "from_camera_side"):
            print(
                f"{key}: {sum(r[key] for r in found)}/{len(found)} of the grasps found "
                f"({len(found)}/{len(rows)} prompts)"
            )
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(rows, indent=1))
        return 0
    result = run(
        parse_seeds(args.seeds),
        grasps=args.grasps,
        min_pixels=args.min_pixels,
        verbose=not args.quiet,
        overlays=args.overlays,
    )
    for key, val in result["summary"].items():
        if isinstance(val, dict):
            lo, hi = val["wilson95"]
            print(
                f"{key}: {val['k']}/{val['n']} = {100 * val['rate']:.0f} % "
                f"[{100 * lo:.0f}-{100 * hi:.0f}]"
            )
        else:
            print(f"{key}: {val:.3f}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
