"""Two clutter-removal runs on the same rounds compared: GSR and DR of each (Wilson 95 %) and
their difference with a 95 % bootstrap interval over the rounds.

``python benchmarks/vgn_paired.py BEFORE.sqlite AFTER.sqlite [--before-grid vgn_packed]
[--after-grid vgn_packed_tared] [--method adaptive] [--resamples 4000]``

The rounds (placements and noise draws) of a VGN grid come from its seed and the round's
index, not from the code, the grid's name or its hand, so two codes, or a grid and its
``_tared`` or ``_floating`` twin, play the same rounds; the attempts are not paired (a round
goes on while objects are cleared), so the interval resamples whole rounds: the pooled rates
of a resample of the rounds, with replacement, for both runs at once (seeded: the same inputs
print the same).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from egrasp_drake.apps.bench.report import wilson
from egrasp_drake.apps.bench.store import ResultStore


def rounds(db: str, grid: str | None, method: str) -> dict[int, tuple[int, int, int]]:
    """Round index -> (successes, attempts, objects placed) of ``method``'s rounds."""
    with ResultStore(db, readonly=True) as s:
        rows = s.rows(grid)
    out = {}
    for r in rows:
        if r["method"] != method:
            continue
        res = json.loads(r["result_json"] or "{}")
        if "attempts" not in res:
            raise SystemExit(f"{db}: trial {r['cell']}/{r['idx']} is not a clutter-removal round")
        att = res["attempts"]
        out[int(r["idx"])] = (
            sum(a["outcome"] == "success" for a in att),
            len(att),
            int(res["n_placed"]),
        )
    return out


def _rate(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k}/{n} = {100 * k / n:.1f} % [{100 * lo:.0f}-{100 * hi:.0f}]" if n else "-"


def compare(a: dict, b: dict, resamples: int = 4000, seed: int = 0) -> dict:
    """The pooled rates of the rounds in both ``a`` and ``b`` and the differences b - a
    (points) with their bootstrap 95 % intervals."""
    keys = sorted(set(a) & set(b))
    if not keys:
        raise SystemExit("the two runs share no round")
    A, B = np.array([a[k] for k in keys], float), np.array([b[k] for k in keys], float)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(keys), size=(resamples, len(keys)))

    def pooled(X, i, den):  # successes over attempts (GSR, den 1) or objects placed (DR, 2)
        return X[i, 0].sum(axis=-1) / np.maximum(X[i, den].sum(axis=-1), 1)

    out = {"rounds": len(keys), "a": A.sum(axis=0).astype(int), "b": B.sum(axis=0).astype(int)}
    for name, den in (("gsr", 1), ("dr", 2)):
        d = 100 * (pooled(B, idx, den) - pooled(A, idx, den))
        whole = np.arange(len(keys))
        out[name] = (
            100 * (pooled(B, whole, den) - pooled(A, whole, den)),
            float(np.percentile(d, 2.5)),
            float(np.percentile(d, 97.5)),
        )
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("before")
    p.add_argument("after")
    p.add_argument("--before-grid")
    p.add_argument("--after-grid")
    p.add_argument("--method", default="adaptive")
    p.add_argument("--resamples", type=int, default=4000)
    a = p.parse_args(argv)
    r = compare(
        rounds(a.before, a.before_grid, a.method),
        rounds(a.after, a.after_grid, a.method),
        a.resamples,
    )
    print(f"{r['rounds']} rounds in both")
    for name in ("a", "b"):
        s, n, placed = r[name]
        label = "before" if name == "a" else "after"
        print(f"{label}: GSR {_rate(s, n)}  DR {_rate(s, placed)}")
    for name in ("gsr", "dr"):
        d, lo, hi = r[name]
        print(f"{name.upper()} after - before: {d:+.1f} points [{lo:+.1f}, {hi:+.1f}]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
