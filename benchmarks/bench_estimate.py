"""Latency of ``GraspEstimator.estimate`` on one core (``make bench``).

Target clouds of 1k, 5k and 20k points (a single view of a can-sized
cylinder with 5 mm noise) on a table, with environment clouds of 0, 20k and
100k points (the table and a wall of clutter).  Prints the median and p95
latency, peak traced memory, and the ratio of the median to a bare
``numpy.linalg.lstsq`` of the paper's 9-column design matrix on the same
target (the floor no ellipsoid method can beat).

Run it alone on a quiet machine; it pins BLAS/OpenMP to one thread.  The estimator takes its
compiled path where numba is installed (``egrasp_drake.estimation.kernels``); set
``EGRASP_NO_NUMBA=1`` to time the numpy path.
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
import tracemalloc

import numpy as np

from egrasp_drake.estimation import kernels
from egrasp_drake.estimation.ellipsoid import design_matrix
from egrasp_drake.estimation.grasp import GraspEstimator
from egrasp_drake.estimation.gripper import ROBOTIQ_2F85
from egrasp_drake.estimation.params import GraspEstimatorParams
from egrasp_drake.estimation.synthetic import (
    cylinder_surface,
    drop_hidden_by_support,
    plane_patch,
    resting_on_table,
)


def make_scene(n_target: int, n_env: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    camera = np.array([0.4, 0.0, 0.6])
    # sample densely, then keep exactly n_target visible points
    body = cylinder_surface(0.0335, 0.101, 3 * n_target + 100, rng)
    placed, _ = resting_on_table(body, np.eye(3), (0.85, 0.05))
    seen = drop_hidden_by_support(placed).visible_from(camera).points[:n_target]
    target = seen + rng.normal(scale=0.005, size=seen.shape)
    if n_env == 0:
        return target, None
    n_wall = n_env // 5
    table = plane_patch((0.85, 0.0, 0.0), (0, 0, 1), 0.8, n_env - n_wall, rng)
    wall = plane_patch((0.85, 0.12, 0.08), (0, 1, 0), 0.16, n_wall, rng)
    return target, np.concatenate((table, wall))


def timeit(fn, repeats: int) -> np.ndarray:
    fn()  # warm up
    out = np.empty(repeats)
    for i in range(repeats):
        t = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--mode", default="adaptive", choices=("adaptive", "paper"))
    ap.add_argument("--json", help="also write the results to this file")
    args = ap.parse_args(argv)

    est = GraspEstimator(GraspEstimatorParams(gripper=ROBOTIQ_2F85, mode=args.mode))
    rows = []
    path = "numba" if kernels.enabled() else "numpy"
    print(f"mode={args.mode}, {args.repeats} repeats per cell, 1 thread, {path} path")
    print(
        f"{'target':>7} {'env':>7} {'median ms':>10} {'p95 ms':>8} {'lstsq ms':>9} {'ratio':>6} "
        f"{'peak MiB':>9}"
    )
    for n_t in (1000, 5000, 20000):
        for n_e in (0, 20000, 100000):
            target, env = make_scene(n_t, n_e)
            ones = np.ones(len(target))
            lat = timeit(lambda t=target, e=env: est.estimate(t, e), args.repeats)
            floor = timeit(
                lambda t=target, b=ones: np.linalg.lstsq(design_matrix(t), b, rcond=None),
                args.repeats,
            )
            tracemalloc.start()
            est.estimate(target, env)
            peak = tracemalloc.get_traced_memory()[1] / 2**20
            tracemalloc.stop()
            row = dict(
                path=path,
                target=n_t,
                env=n_e,
                median_ms=1e3 * np.median(lat),
                p95_ms=1e3 * np.percentile(lat, 95),
                lstsq_ms=1e3 * np.median(floor),
                peak_mib=peak,
            )
            row["ratio"] = row["median_ms"] / row["lstsq_ms"]
            rows.append(row)
            print(
                f"{n_t:>7} {n_e:>7} {row['median_ms']:>10.3f} {row['p95_ms']:>8.3f} "
                f"{row['lstsq_ms']:>9.3f} {row['ratio']:>6.1f} {peak:>9.2f}"
            )
    key = next(r for r in rows if r["target"] == 5000 and r["env"] == 20000)
    verdict = lambda bound: "meets" if key["median_ms"] <= bound else "MISSES"  # noqa: E731
    print(
        f"5k target + 20k environment: median {key['median_ms']:.3f} ms ({verdict(2.5)} the 2.5 ms "
        f"bound, {verdict(1.0)} the 1 ms design target)"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
