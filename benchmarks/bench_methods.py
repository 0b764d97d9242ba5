"""Grasp methods side by side: ``estimate()`` latency (one core) and simulated pick success.

``python benchmarks/bench_methods.py latency [--methods adaptive,paper,antipodal,pointnet]
[--repeats 20]``
    median and p95 latency of ``estimate(target, environment, X_WB)`` on the
    bundled example clouds (single views with 5 mm noise on a table with a
    clutter block: ``egrasp_drake.data``), one thread for BLAS and torch.

``python benchmarks/bench_methods.py picks [--objects can,box,apple,pen] [--seeds 0-4]
[--workers 2]``
    full simulated picks (``run_pick``, the harness's trial) of every method on
    the same placements and noise draws; prints each trial, then per method
    the successes per object, the total and the median estimation time inside
    the pick (on the perceived clouds).  Trials run in ``--workers`` processes,
    each single-threaded.
"""

from __future__ import annotations

import os

# One thread for BLAS/OpenMP, set before numpy loads (it reads them once).
os.environ.update(
    dict.fromkeys(("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), "1")
)

import argparse
import json
import time

import numpy as np

METHODS = "adaptive,paper,antipodal,pointnet"


def _single_thread():
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def latency(methods, repeats: int, gripper_name: str) -> dict:
    from egrasp_drake import data
    from egrasp_drake.estimation.errors import GraspEstimationError
    from egrasp_drake.estimation.gripper import gripper_by_name
    from egrasp_drake.methods.registry import make_method

    _single_thread()
    gripper = gripper_by_name(gripper_name)
    env = data.load_environment()
    out = {}
    for name in methods:
        m = make_method(name, gripper)
        per = {}
        for obj in data.example_names():
            tgt = data.load_example(obj)
            times = []
            ok = True
            for i in range(repeats + 1):
                t = time.perf_counter()
                try:
                    m.estimate(tgt, env, X_WB=np.eye(4))
                except GraspEstimationError:
                    ok = False
                if i:  # the first call warms up
                    times.append(time.perf_counter() - t)
            per[obj] = {
                "median_ms": 1e3 * float(np.median(times)),
                "p95_ms": 1e3 * float(np.percentile(times, 95)),
                "found": ok,
                "target_points": int(tgt.shape[0]),
            }
        allmed = float(np.median([v["median_ms"] for v in per.values()]))
        out[name] = {"per_object": per, "median_of_medians_ms": allmed}
        print(
            f"{name:10s} "
            + "  ".join(f"{o} {v['median_ms']:7.1f} ms" for o, v in per.items())
            + f"   | median {allmed:7.1f} ms",
            flush=True,
        )
    print(f"(environment {env.shape[0]} points; {repeats} repeats after one warm-up; one thread)")
    return out


def _trial(job):
    _single_thread()
    from egrasp_drake.apps.pick import PickOptions, TrialSetup, run_pick

    t = time.perf_counter()
    try:
        r = run_pick(
            job["scenario"],
            job["object"],
            TrialSetup(job["noise"], job["seed"]),
            PickOptions(method=job["method"]),
        )
        res = {
            "outcome": r.outcome,
            "reason": r.reason[:100],
            "estimation": r.timings.get("estimation"),
        }
    except Exception as exc:  # report, do not stop the sweep
        res = {
            "outcome": "error",
            "reason": f"{type(exc).__name__}: {exc}"[:100],
            "estimation": None,
        }
    return {**job, **res, "wall": time.perf_counter() - t}


def picks(methods, objects, seeds, noise: float, scenario: str, workers: int) -> list[dict]:
    import multiprocessing as mp

    jobs = [
        {"method": m, "object": o, "seed": s, "noise": noise, "scenario": scenario}
        for m in methods
        for o in objects
        for s in seeds
    ]
    results = []
    if workers > 1:
        with mp.get_context("spawn").Pool(workers) as pool:
            for r in pool.imap_unordered(_trial, jobs):
                results.append(r)
                print(
                    f"{r['method']:10s} {r['object']:8s} seed {r['seed']:3d} {r['outcome']:18s} "
                    f"wall {r['wall']:.1f} s  {r['reason']}",
                    flush=True,
                )
    else:
        for j in jobs:
            r = _trial(j)
            results.append(r)
            print(
                f"{r['method']:10s} {r['object']:8s} seed {r['seed']:3d} {r['outcome']:18s} "
                f"wall {r['wall']:.1f} s  {r['reason']}",
                flush=True,
            )
    print()
    header = "| method | " + " | ".join(objects) + " | total | median estimation in the pick |"
    print(header)
    print("|" + "---|" * (len(objects) + 3))
    for m in methods:
        rs = [r for r in results if r["method"] == m]
        cells = []
        for o in objects:
            ro = [r for r in rs if r["object"] == o]
            cells.append(f"{sum(r['outcome'] == 'success' for r in ro)}/{len(ro)}")
        est = [r["estimation"] for r in rs if r["estimation"] is not None]
        tot = sum(r["outcome"] == "success" for r in rs)
        print(
            f"| {m} | "
            + " | ".join(cells)
            + f" | {tot}/{len(rs)} ({100 * tot / max(len(rs), 1):.0f} %) | "
            + (f"{1e3 * np.median(est):.0f} ms |" if est else "- |")
        )
    return results


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    a = sub.add_parser("latency")
    a.add_argument("--methods", default=METHODS)
    a.add_argument("--repeats", type=int, default=20)
    a.add_argument("--gripper", default="robotiq_2f85")
    a.add_argument("--json", default=None)
    b = sub.add_parser("picks")
    b.add_argument("--methods", default=METHODS)
    b.add_argument("--objects", default="can,box,apple,pen")
    b.add_argument("--seeds", default="0-4")
    b.add_argument("--noise", type=float, default=0.005)
    b.add_argument("--scenario", default="tabletop")
    b.add_argument("--workers", type=int, default=2)
    b.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    methods = [m for m in args.methods.split(",") if m]
    if args.what == "latency":
        out = latency(methods, args.repeats, args.gripper)
    else:
        out = picks(
            methods,
            args.objects.split(","),
            _seeds(args.seeds),
            args.noise,
            args.scenario,
            args.workers,
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
