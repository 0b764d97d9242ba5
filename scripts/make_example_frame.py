"""Regenerate the bundled RGB-D example frame ``egrasp_drake/data/clutter_frame.npz``.

One clutter scene (:func:`egrasp_drake.systems.clutter.render_clutter_frame`,
seed 3: nine objects on the table, four pairs touching) rendered by the
simulated station's D455 at 640x480 with RealSense-like depth noise and
holes.  The file holds ``rgb``, ``depth`` (uint16, ``depth_scale`` metres per
unit), ``K``, ``labels`` (uint8: 0 the background, i + 1 the i-th object of
``names``), ``names`` and ``X_WC``; ``frames.json`` gives each object's
centre pixel and box, for the README's commands and the tests.

    python scripts/make_example_frame.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from egrasp_drake.systems.clutter import render_clutter_frame

SEED = 3
DATA = Path(__file__).resolve().parents[1] / "egrasp_drake" / "data"
DEPTH_SCALE = 0.0001  # 0.1 mm per unit: the sensor's noise is ten times that


def main() -> None:
    from scipy import ndimage

    cf = render_clutter_frame(SEED, size=(640, 480), fov_deg=(75.0, 58.0))
    names = list(cf.objects)
    labels = np.zeros(cf.labels.shape, np.uint8)
    objects = {}
    for i, name in enumerate(names):
        m = cf.labels == cf.objects[name]["label"]
        labels[m] = i + 1
        if not m.any():
            continue
        dt = ndimage.distance_transform_edt(np.pad(m, 1))[1:-1, 1:-1]
        v, u = np.unravel_index(int(np.argmax(dt)), m.shape)
        vs, us = np.nonzero(m)
        objects[name] = {
            "label": i + 1,
            "model": cf.objects[name]["model"],
            "touching": cf.objects[name]["touching"],
            "centre_pixel": [int(u), int(v)],
            "pixels": int(m.sum()),
            "box": [int(us.min()), int(vs.min()), int(us.max()), int(vs.max())],
        }
    depth = np.round(cf.depth / DEPTH_SCALE).astype(np.uint16)
    np.savez_compressed(
        DATA / "clutter_frame.npz",
        rgb=cf.rgb,
        depth=depth,
        depth_scale=np.float64(DEPTH_SCALE),
        K=cf.K,
        labels=labels,
        names=np.array(names),
        X_WC=cf.X_WC,
    )
    info = {
        "clutter": {
            "file": "clutter_frame.npz",
            "seed": SEED,
            "camera": "simulated D455, 640x480, fixed",
            "noise": "REALSENSE_NOISE (egrasp_drake.systems.clutter)",
            "X_WC": cf.X_WC.tolist(),
            "objects": objects,
        }
    }
    (DATA / "frames.json").write_text(json.dumps(info, indent=1) + "\n")
    print(
        f"wrote {DATA / 'clutter_frame.npz'} "
        f"({(DATA / 'clutter_frame.npz').stat().st_size // 1024} kB)"
    )
    for name, o in objects.items():
        print(name, o["centre_pixel"], o["box"], o["touching"])


if __name__ == "__main__":
    main()
