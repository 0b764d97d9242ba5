"""Paired validation of a faster trial against the reference: the same trials
(same cells, indices and seeds) run both ways, compared trial by trial.

``python benchmarks/paired_validation.py REF.sqlite NEW.sqlite [--ref-grid paper_table1]
[--new-grid paper_table1_kinematic] [--method adaptive]``

The two databases are ``egrasp bench`` results of two grids that differ only
in how a trial is run (e.g. ``paper_table1`` and ``paper_table1_kinematic``,
whose seeds are the same, or one grid run with ``--physics reference`` and
``--physics fast``), for example, 7 trials a cell (504 pairs), both runs at
once so that they share the machine's load alike::

    egrasp bench --grid paper_table1 --trials 7 --methods adaptive --workers 1 --db ref.sqlite &
    egrasp bench --grid paper_table1 --physics fast --trials 7 --methods adaptive --workers 1 \\
        --db fast.sqlite &

It prints the pairs (trials stored in both, matched by method, cell and index,
with the same seeds), each TGSR with its Wilson 95 % interval, the
difference NEW - REF with its paired 95 % interval (Newcombe's method 10),
the flipped outcomes (success in one, failure in the other) with their
Wilson interval, by object, distance bin and noise, the outcome changes,
the lifted height's change where both succeeded, and the CPU per trial
(median ``t_cpu`` of each, and the median of the paired ratios).
"""

from __future__ import annotations

import argparse
import collections

import numpy as np

from egrasp_drake.apps.bench.report import paired_difference, wilson
from egrasp_drake.apps.bench.store import ResultStore


def _rows(db: str, grid: str | None, method: str) -> dict:
    with ResultStore(db, readonly=True) as s:
        rows = s.rows(grid)
    return {(r["cell"], r["idx"]): r for r in rows if r["method"] == method}


def _rate(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k}/{n} = {100 * k / n:.1f} % [{100 * lo:.1f}-{100 * hi:.1f}]" if n else "0/0"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ref", help="the reference's database")
    ap.add_argument("new", help="the faster trial's database")
    ap.add_argument("--ref-grid", default=None, help="grid name in REF (default: all its rows)")
    ap.add_argument("--new-grid", default=None, help="grid name in NEW (default: all its rows)")
    ap.add_argument("--method", default="adaptive")
    args = ap.parse_args(argv)

    ref, new = (
        _rows(args.ref, args.ref_grid, args.method),
        _rows(args.new, args.new_grid, args.method),
    )
    keys = sorted(ref.keys() & new.keys())
    for k in keys:
        a, b = ref[k], new[k]
        if (a["placement_seed"], a["noise_seed"]) != (b["placement_seed"], b["noise_seed"]):
            raise SystemExit(
                f"trial {k}: the seeds differ ({a['placement_seed']}, {a['noise_seed']} vs "
                f"{b['placement_seed']}, {b['noise_seed']}): the grids do not pair"
            )
    n = len(keys)
    if n == 0:
        raise SystemExit(
            f"no trial of method {args.method!r} is stored in both {args.ref} and {args.new}"
        )
    table = collections.Counter((ref[k]["success"], new[k]["success"]) for k in keys)
    both, only_ref, only_new, neither = table[1, 1], table[1, 0], table[0, 1], table[0, 0]
    d, lo, hi = paired_difference(both, only_ref, only_new, neither)
    flips = only_ref + only_new
    print(f"{n} paired trials ({args.method}; {len(ref)} in {args.ref}, {len(new)} in {args.new})")
    print(f"TGSR reference: {_rate(both + only_ref, n)}")
    print(f"TGSR new:       {_rate(both + only_new, n)}")
    print(
        f"difference new - reference: {100 * d:+.1f} points [{100 * lo:+.1f}, {100 * hi:+.1f}] "
        "(paired, 95 %)"
    )
    print(
        f"flipped outcomes: {_rate(flips, n)} ({only_ref} succeeded only in the reference, "
        f"{only_new} only in the new)"
    )
    for title, field in (("object", "object"), ("bin", "bin"), ("noise", "noise")):
        groups = collections.defaultdict(lambda: [0, 0])
        for k in keys:
            g = groups[ref[k][field]]
            g[0] += ref[k]["success"] != new[k]["success"]
            g[1] += 1
        label = (lambda v: f"{1e3 * v:g} mm") if field == "noise" else str
        print(
            f"  flipped by {title}: "
            + ", ".join(f"{label(v)} {f}/{m}" for v, (f, m) in sorted(groups.items()))
        )
    changes = collections.Counter(
        (ref[k]["outcome"], new[k]["outcome"])
        for k in keys
        if ref[k]["outcome"] != new[k]["outcome"]
    )
    print(
        "outcome changes (reference -> new): "
        + (", ".join(f"{a} -> {b} {c}" for (a, b), c in changes.most_common()) or "none")
    )
    dl = [
        abs(new[k]["lifted_height"] - ref[k]["lifted_height"])
        for k in keys
        if ref[k]["success"] and new[k]["success"]
    ]
    if dl:
        print(
            f"lifted height where both succeeded: median |change| {1e3 * np.median(dl):.2f} mm, "
            f"max {1e3 * np.max(dl):.2f} mm ({len(dl)} trials)"
        )
    cpu = [(ref[k]["t_cpu"], new[k]["t_cpu"]) for k in keys if ref[k]["t_cpu"] and new[k]["t_cpu"]]
    if cpu:
        a, b = np.array(cpu).T
        print(
            f"CPU per trial: reference median {np.median(a):.3f} s (mean {np.mean(a):.3f}), "
            f"new median {np.median(b):.3f} s (mean {np.mean(b):.3f}); paired ratio "
            f"new/reference median {np.median(b / a):.3f} ({len(cpu)} pairs)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
