"""Full simulated picks: success per object and wall time per trial (one core).

``python benchmarks/bench_pick.py [--objects can,box,apple,pen] [--seeds 5] [--method adaptive]
[--reuse]``
prints each trial, then per object the successes and the median wall time of
a trial (scene build, perception, estimation, validation and simulation).
Each trial builds its scene afresh, unless ``--reuse``: then, as the
benchmark harness does, the pick diagram of an object is built at its first
trial and reused (each trial still starts from a fresh context).
"""

from __future__ import annotations

import os

# One thread for BLAS/OpenMP, set before numpy loads (it reads them once).
os.environ.update(
    dict.fromkeys(("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), "1")
)

import argparse
import time

import numpy as np

from egrasp_drake.apps.pick import PickOptions, TrialSetup, run_pick
from egrasp_drake.systems.scenario import load_scenario


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default="can,box,apple,pen")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--noise", type=float, default=0.005)
    ap.add_argument("--method", default="adaptive", choices=("adaptive", "paper"))
    ap.add_argument("--scenario", default="tabletop")
    ap.add_argument(
        "--reuse", action="store_true", help="reuse each object's diagram across its trials"
    )
    args = ap.parse_args(argv)
    walls, stages = [], {}
    scenario = load_scenario(args.scenario)  # once: the YAML is not part of a trial
    cache = {} if args.reuse else None
    for obj in args.objects.split(","):
        ok = 0
        for seed in range(args.seeds):
            t = time.perf_counter()
            r = run_pick(
                scenario,
                obj,
                TrialSetup(args.noise, seed),
                PickOptions(method=args.method),
                cache=cache,
            )
            wall = time.perf_counter() - t
            walls.append(wall)
            ok += r.success
            for k, v in r.timings.items():
                stages.setdefault(k, []).append(v)
            print(
                f"{obj:8s} seed {seed}  {r.outcome:18s} lifted {r.lifted_height:+.3f} m  "
                f"d {r.distance:.2f} m  wall {wall:.2f} s  {r.reason[:90]}",
                flush=True,
            )
        print(f"{obj}: {ok}/{args.seeds} succeeded", flush=True)
    print(
        f"median wall per trial {np.median(walls):.2f} s over {len(walls)} trials; "
        "median per stage: " + ", ".join(f"{k} {np.median(v):.3f} s" for k, v in stages.items())
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
