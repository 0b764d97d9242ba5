"""How ``GraspEstimator.estimate`` grows with the clouds (issue 14): target clouds of 1k to 1M
points (environment 20k), and environments of 0 to 10M points (target 5k), on one core.

The scenes are :func:`bench_estimate.make_scene`'s (a single view of a can on a table, 5 mm
noise, a wall of clutter).  For each size: the median CPU time over ``--repeats`` runs (fewer for
the largest clouds), the time per million points against the previous size (linear growth keeps
it flat), and the peak memory the estimate allocates beyond its inputs (``tracemalloc``: numpy's
buffers are traced), in MiB and as a multiple of the input clouds' size::

    python benchmarks/bench_scaling.py --json report/scaling.json

Run it on a quiet machine; it pins BLAS/OpenMP to one thread.
"""

from __future__ import annotations

import os

os.environ.update(
    dict.fromkeys(("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), "1")
)

import argparse
import json
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_estimate import make_scene  # noqa: E402

from egrasp_drake.estimation import kernels  # noqa: E402
from egrasp_drake.estimation.grasp import GraspEstimator  # noqa: E402
from egrasp_drake.estimation.gripper import ROBOTIQ_2F85  # noqa: E402

TARGETS = (1_000, 10_000, 100_000, 1_000_000)
ENVIRONMENTS = (0, 100_000, 1_000_000, 10_000_000)


def repeats_for(points: int, repeats: int) -> int:
    """Fewer repeats for the big clouds: a 10M-point estimate takes seconds."""
    return max(3, min(repeats, int(repeats * 100_000 / max(points, 1))))


def cpu_times(fn, repeats: int) -> np.ndarray:
    """CPU seconds of ``repeats`` calls (after one warm-up): process time, not wall time, so
    that other work on a shared machine does not inflate it."""
    fn()
    out = np.empty(repeats)
    for i in range(repeats):
        t = time.process_time()
        fn()
        out[i] = time.process_time() - t
    return out


def measure(est: GraspEstimator, n_target: int, n_env: int, repeats: int) -> dict:
    target, env = make_scene(n_target, n_env)
    lat = cpu_times(lambda: est.estimate(target, env), repeats_for(n_target + n_env, repeats))
    inputs = target.nbytes + (0 if env is None else env.nbytes)
    tracemalloc.start()
    est.estimate(target, env)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return dict(
        target=n_target,
        env=n_env,
        median_ms=1e3 * float(np.median(lat)),
        peak_mib=peak / 2**20,
        peak_over_inputs=peak / inputs,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--json", help="also write the rows to this file")
    ap.add_argument(
        "--max-points", type=int, default=10_000_000, help="skip clouds larger than this"
    )
    args = ap.parse_args(argv)
    est = GraspEstimator(ROBOTIQ_2F85)
    # (tracemalloc sees numpy's buffers, not the numba kernels' own: EGRASP_NO_NUMBA=1 for the
    # numpy path's full peak)
    print(f"{'numba' if kernels.enabled() else 'numpy'} path")
    rows = []
    for label, sizes, grow in (
        ("target", TARGETS, "target"),
        ("environment", ENVIRONMENTS, "env"),
    ):
        print(f"-- growing the {label} ({'environment 20k' if grow == 'target' else 'target 5k'})")
        print(
            f"{'target':>9} {'env':>10} {'median ms':>10} {'ms / M pts':>10} {'peak MiB':>9} "
            f"{'x inputs':>8}"
        )
        prev = None
        for n in (n for n in sizes if n <= args.max_points):
            row = (
                measure(est, n, 20_000, args.repeats)
                if grow == "target"
                else measure(est, 5_000, n, args.repeats)
            )
            row["grow"] = grow
            row["path"] = "numba" if kernels.enabled() else "numpy"
            # the marginal cost of the added points (flat when the growth is linear)
            if prev is not None:
                added = (n - prev[grow]) / 1e6
                row["ms_per_mpts"] = (row["median_ms"] - prev["median_ms"]) / added
            prev = row
            rows.append(row)
            per = f"{row['ms_per_mpts']:>10.1f}" if "ms_per_mpts" in row else f"{'-':>10}"
            print(
                f"{row['target']:>9} {row['env']:>10} {row['median_ms']:>10.2f} {per} "
                f"{row['peak_mib']:>9.1f} {row['peak_over_inputs']:>8.2f}"
            )
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
