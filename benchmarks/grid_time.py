"""How long a whole grid takes, projected from the trials stored in a database.

``python benchmarks/grid_time.py DB [--grid NAME] [--method adaptive] [--trials 72000] [--cores 2]``

From the stored trials of ``--method`` (all, or of grid ``--grid``): the
count, the CPU per trial (``t_cpu``: mean, median and a 95 % interval of
the mean), the wall-clock rate of the trials' finishing times (the span from
the first to the last, so one run's worth: the rate of the run that stored
them), and the projected time of ``--trials`` trials (one method's
``paper_table1``: 72,000) on ``--cores`` cores and per core added (trials
are independent: the CPU adds up, so hours = trials x CPU per trial / cores;
the parallel efficiency of the pool, 1.96 on 2 workers here, is not in it).
"""

from __future__ import annotations

import argparse

import numpy as np

from egrasp_drake.apps.bench.store import ResultStore


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("db")
    ap.add_argument("--grid", default=None)
    ap.add_argument("--method", default="adaptive")
    ap.add_argument("--trials", type=int, default=72_000, help="trials to project (default 72,000)")
    ap.add_argument("--cores", type=int, default=2)
    args = ap.parse_args(argv)
    with ResultStore(args.db, readonly=True) as s:
        rows = [r for r in s.rows(args.grid) if r["method"] == args.method and r["t_cpu"]]
    if not rows:
        raise SystemExit(f"{args.db}: no trial of method {args.method!r} with a CPU time")
    cpu = np.array([r["t_cpu"] for r in rows])
    n = len(cpu)
    half = 1.96 * cpu.std(ddof=1) / np.sqrt(n) if n > 1 else float("nan")
    done = np.sort([r["finished_at"] for r in rows])
    span = done[-1] - done[0]
    print(
        f"{n} trials of {args.method} in {args.db}" + (f" (grid {args.grid})" if args.grid else "")
    )
    print(
        f"CPU per trial: mean {cpu.mean():.3f} s "
        f"[{cpu.mean() - half:.3f}-{cpu.mean() + half:.3f}], median {np.median(cpu):.3f} s; "
        f"{60 / cpu.mean():.1f} trials per minute per core of CPU"
    )
    if span > 0:
        print(
            f"wall: {n - 1} trials finished in {span / 60:.1f} min after the first: "
            f"{60 * (n - 1) / span:.1f} trials/min (the run that stored them, on its workers and "
            "its machine's load)"
        )
    hours = args.trials * cpu.mean() / 3600
    print(
        f"{args.trials} trials: {hours:.1f} CPU hours; on {args.cores} cores "
        f"{hours / args.cores:.1f} h; "
        + ", ".join(f"{k} cores {hours / k:.1f} h" for k in range(args.cores + 1, args.cores + 7))
        + f"; 3 h needs {int(np.ceil(hours / 3))} cores"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
