"""Frame to grasp on one core: segmentation, clouds and estimate on the shared real frames.

``python benchmarks/bench_frame_to_grasp.py`` (with ``taskset -c 0`` for a
strict single core).  Each (frame, prompt) is run on a freshly loaded frame
(no cached grids or planes; reading the .npz is not counted) after one
warm-up; prints the median wall and CPU time (``time.process_time``, which
other processes on a shared machine do not inflate) and the design target of
30 ms.  The prompts are the objects of ``tests/real/test_real_frames.py``.
Needs ``../shared/data/real_rgbd`` (UOIS RealSense frames); exits 2 without it.
"""

from __future__ import annotations

import os

# One thread for BLAS/OpenMP, set before numpy loads (it reads them once).
os.environ.update(
    dict.fromkeys(("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), "1")
)

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from egrasp_drake.estimation.rgbd import estimate_from_frame, load_rgbd

REAL_RGBD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real_rgbd"
#: frame, prompt (u, v): soup can, potted meat can, mustard bottle, cracker box
TIMED = [(0, (540, 360)), (0, (70, 305)), (0, (285, 100)), (0, (500, 240))]
TARGET_S = 0.030


def frame_to_grasp_times(repeats: int = 7, clock=time.perf_counter, root: Path = REAL_RGBD) -> dict:
    """Median frame-to-grasp seconds per (frame, prompt) with ``clock`` (wall by default)."""
    out = {}
    for index, prompt in TIMED:
        path = root / f"uois_realsense_{index:02d}.npz"
        estimate_from_frame(load_rgbd(path), prompt)  # warm-up (imports, first calls)
        times = []
        for _ in range(repeats):
            frame = load_rgbd(path)
            t = clock()
            estimate_from_frame(frame, prompt)
            times.append(clock() - t)
        out[(index, prompt)] = float(np.median(times))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument(
        "--frames", type=Path, default=REAL_RGBD, help=f"folder of the frames (default {REAL_RGBD})"
    )
    args = ap.parse_args(argv)
    if not (args.frames / "uois_realsense_00.npz").is_file():
        print(
            f"no real frames at {args.frames} (../shared/data is absent in a fresh clone)",
            file=sys.stderr,
        )
        return 2
    wall = frame_to_grasp_times(args.repeats, root=args.frames)
    cpu = frame_to_grasp_times(args.repeats, time.process_time, root=args.frames)
    print(
        f"frame to grasp, one BLAS thread, median of {args.repeats} (target {1e3 * TARGET_S:.0f} "
        "ms)"
    )
    for key in wall:
        print(
            f"frame {key[0]:02d} prompt {key[1]}: wall {1e3 * wall[key]:.1f} ms, CPU "
            f"{1e3 * cpu[key]:.1f} ms"
        )
    worst = max(cpu.values())
    print(
        f"worst CPU {1e3 * worst:.1f} ms: the {1e3 * TARGET_S:.0f} ms target is "
        f"{'met' if worst <= TARGET_S else 'not met'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
