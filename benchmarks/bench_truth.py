"""The truth suite: grasps judged on exact geometry (``python benchmarks/bench_truth.py``).

Synthetic scenes (:mod:`egrasp_drake.estimation.truth`): ellipsoids, boxes,
upright and lying cylinders, thin plates, and bodies wider than the stroke
with a handle or grips (mug, pan, gamepad); on a table, on a 15-30 degree
incline, or 1-2.5 cm from box neighbours; single and full views; target
noise 0, 5, 10, 15 mm (the environment's up to 5 mm).  Each method's grasp is
judged on the noise-free solids (:mod:`egrasp_drake.systems.judge`): the hand
(fingers at least 8 x 24 mm) opened to the returned width must not enter the
support, a neighbour or the target, and must close across the target.  A
scene is feasible when the judge's own search finds such a grasp.

Prints the pass rate on the feasible scenes with its Wilson 95 % interval,
broken down by shape, setting, noise and view, the failure reasons, the
number of grasps entering the true support, and the median time.

Seeds: tune on 0-1 (the development seeds), measure on others (``--seeds 100,101``).
"""

from __future__ import annotations

import os

# One thread for BLAS/OpenMP unless set, before numpy loads (it reads them once).
os.environ.update(
    {
        v: os.environ.get(v, "1")
        for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    }
)

import argparse
import collections
import json
import re
import sys

import numpy as np

from egrasp_drake.apps.bench.report import wilson
from egrasp_drake.estimation.gripper import gripper_by_name
from egrasp_drake.estimation.truth import SHAPES, truth_suite
from egrasp_drake.methods.registry import make_method
from egrasp_drake.systems.judge import evaluate


def _rate(rows) -> str:
    k, n = sum(r.ok for r in rows), len(rows)
    if n == 0:
        return "-"
    lo, hi = wilson(k, n)
    return f"{k}/{n} = {100 * k / n:.0f} % [{100 * lo:.0f}-{100 * hi:.0f}]"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--seeds",
        default="100,101",
        help="scene seeds, comma-separated (default 100,101: held out)",
    )
    ap.add_argument(
        "--methods", default="adaptive", help="comma-separated methods (default adaptive)"
    )
    ap.add_argument("--gripper", default="robotiq_2f85")
    ap.add_argument("--kinds", default=None, help=f"shapes (default all: {','.join(SHAPES)})")
    ap.add_argument("--json", help="write the per-scene records here")
    ap.add_argument("--failures", type=int, default=0, help="print this many failures per method")
    args = ap.parse_args(argv)
    seeds = tuple(int(s) for s in args.seeds.split(","))
    gripper = gripper_by_name(args.gripper)
    kinds = args.kinds.split(",") if args.kinds else None
    out = {}
    for name in args.methods.split(","):
        method = make_method(name, gripper)
        scenes = truth_suite(seeds=seeds, kinds=kinds)
        done = []

        def progress(i, rec, name=name, done=done):
            done.append(rec)
            if i % 48 == 0:
                print(
                    f"  {name}: {i} scenes, {sum(r.ok for r in done)} acceptable",
                    file=sys.stderr,
                    flush=True,
                )

        rows = evaluate(method, scenes, gripper, progress=progress)
        feas = [r for r in rows if r.feasible]
        print(
            f"\n## {name} ({gripper.name}), seeds {seeds}: {len(rows)} scenes, {len(feas)} feasible"
        )
        print(f"acceptable on feasible scenes: {_rate(feas)}")
        print(
            f"grasps entering the true support: {sum(r.support_hit for r in rows)} of {len(rows)}"
        )
        print(
            f"infeasible scenes: {len(rows) - len(feas)}, of which a grasp was returned (and "
            f"judged) in {sum(r.grasp is not None for r in rows if not r.feasible)}"
        )
        print(
            f"estimate() median {np.median([r.time_ms for r in rows]):.2f} ms, p95 "
            f"{np.percentile([r.time_ms for r in rows], 95):.2f} ms (with the judge's process "
            "around it)"
        )
        for field, values in (
            ("kind", list(kinds or SHAPES)),
            ("setting", None),
            ("sigma", None),
            ("view", None),
        ):
            values = values or sorted({getattr(r, field) for r in feas})
            cells = [f"{v}: {_rate([r for r in feas if getattr(r, field) == v])}" for v in values]
            print(f"- by {field}: " + "; ".join(cells))
        # (a reason without its millimetres: "finger_left 1.2 mm inside the target" counts with
        # the other fingers inside the target)
        reasons = collections.Counter(
            r.reason.split(":")[0]
            if r.reason.startswith("no grasp")
            else re.sub(r" -?\d+(\.\d+)? mm", "", r.reason)
            for r in feas
            if not r.ok
        )
        print("- failures: " + "; ".join(f"{k} ({v})" for k, v in reasons.most_common()))
        for r in [r for r in feas if not r.ok][: args.failures]:
            print(f"    {r.key}: {r.reason[:160]}")
        out[name] = [{k: v for k, v in r.__dict__.items() if k != "grasp"} for r in rows]
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
