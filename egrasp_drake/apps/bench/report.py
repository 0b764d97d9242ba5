"""Reports from a benchmark database: the paper's Table 1 layout (TGSR % per
object and distance bin; per noise level and pooled over noise; one block
per method) with Wilson 95% intervals and counts, the per-stage failure
breakdown, the paper's own Gazebo numbers beside ours, CSV files, and PNG
plots like the paper's Fig. 9 (TGSR per object per noise level, methods
side by side) and Fig. 11 (estimation time per method).

TGSR (target grasp success rate) = successes / trials; trials whose outcome
is ``error`` (an exception or a dead worker) count as failures and are
listed separately.
"""

from __future__ import annotations

import collections
import csv
import math
from pathlib import Path

from egrasp_drake.apps.bench.store import ResultStore

__all__ = [
    "wilson",
    "paired_difference",
    "write_report",
    "tgsr_table",
    "PAPER_TABLE1",
    "PAPER_MEANS",
    "PAPER_TABLE2",
    "PAPER_TABLE3",
    "clearing_table",
    "PAPER_VGN",
    "vgn_table",
]

OUTCOMES = (
    "success",
    "perception",
    "estimation",
    "no_valid_candidate",
    "execution",
    "slip",
    "error",
)

#: The paper's Table 1 (Gazebo; mean TGSR % over its three noise levels), per object, from the text.
PAPER_OBJECTS = ("pen", "banana", "apple", "bottle", "can", "gamepad", "scissors", "glasses_case")
PAPER_TABLE1 = {
    "GPD": {
        "d1": (46.2, 54.7, 72.1, 73.3, 56.9, 52.8, 63.8, 50.8),
        "d2": (52.1, 56.1, 71.2, 70.9, 60.4, 63.4, 73.5, 68.3),
        "d3": (40.2, 37.3, 36.5, 50.3, 47.2, 31.1, 34.9, 40.8),
    },
    "PointNetGPD": {
        "d1": (65.1, 66.7, 83.4, 76.9, 82.6, 77.3, 78.8, 72.7),
        "d2": (65.6, 79.5, 86.6, 82.6, 76.5, 74.8, 83.3, 87.2),
        "d3": (58.0, 52.9, 68.3, 64.3, 72.8, 68.3, 67.0, 52.6),
    },
    "paper's method": {
        "d1": (85.4, 90.3, 96.3, 94.5, 92.1, 86.1, 80.8, 86.4),
        "d2": (87.4, 90.8, 91.3, 92.6, 88.4, 86.8, 83.2, 84.2),
        "d3": (85.6, 80.8, 86.2, 80.5, 85.9, 76.1, 78.9, 79.8),
    },
}
#: The paper's Table 2 (its real experiment: Elfin5, AG-95, 20 placements an object), success % per
#: object.
PAPER_TABLE2_OBJECTS = ("box", "bottle", "glasses_case", "scissors", "pen", "tape")
PAPER_TABLE2 = {
    "paper's method": (95.0, 90.0, 100.0, 95.0, 100.0, 95.0),
    "GPD": (50.0, 45.0, 45.0, 50.0, 30.0, 55.0),
    "PointNetGPD": (60.0, 65.0, 75.0, 55.0, 50.0, 75.0),
}
#: The paper's Table 3 (its real clearing of 20 targets, Robotiq 2F-85): (attempts, success %) of
#: experiment 1 (from the front) and experiment 2 (from the back).
PAPER_TABLE3 = {
    "paper's method": ((27, 100.0), (30, 95.0)),
    "GPD": ((51, 50.0), (47, 60.0)),
    "PointNetGPD": ((45, 80.0), (41, 75.0)),
}
#: The published clutter-removal numbers (the VGN / GIGA protocol; their own object sets and a
#: free-floating hand): mode -> {method: (GSR %, DR % or None)}.  VGN (Breyer et al. 2020) and
#: GIGA (Jiang et al. 2021) from GIGA's Table 1; EdgeGraspNet (Huang et al. 2023) about 92 % GSR
#: on both; GPD as reported beside VGN.
PAPER_VGN = {
    "packed": {"VGN": (74.5, 79.2), "GIGA": (87.9, 86.0), "EdgeGraspNet": (92.0, None)}
    | {"GPD": (35.4, None)},
    "pile": {"VGN": (60.7, 44.0), "GIGA": (69.8, 51.1), "EdgeGraspNet": (92.0, None)}
    | {"GPD": (17.7, None)},
}
#: Where a clutter-removal attempt can end (the columns of vgn.csv).
VGN_STAGES = ("success", "pregrasp_contact", "execution", "slip") + OUTCOMES[1:4] + ("error",)
#: How a clutter-removal round can end (apps.vgn_clutter).
VGN_ENDS = ("cleared", "failures", "no_grasp", "empty_cloud")

#: Our methods beside the paper's rows they stand for.
PAPER_COUNTERPART = {"adaptive": "paper's method", "paper": "paper's method"}
PAPER_COUNTERPART.update(antipodal="GPD", pointnet="PointNetGPD")

#: The paper's "Avg." column (as printed; docs/paper_notes.md).
PAPER_MEANS = {
    "paper's method": {"d1": 85.6, "d2": 87.1, "d3": 85.8},
    "GPD": {"d1": 46.8, "d2": 50.8, "d3": 41.1},
    "PointNetGPD": {"d1": 64.9, "d2": 65.5, "d3": 57.5},
}


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval (95% by default) of a proportion k/n."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    d = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z / d * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    # at k = 0 and k = n the bound is exactly 0 and 1; in floating point centre -/+ half can
    # miss it by an ulp and put the interval beside the rate (14/14: an upper bound < 1)
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def paired_difference(
    both: int, only_a: int, only_b: int, neither: int, z: float = 1.959963984540054
) -> tuple[float, float, float]:
    """The difference of two paired proportions, B's minus A's, with its 95 %
    interval (Newcombe 1998, method 10: from the Wilson intervals of the two
    proportions and the pairs' correlation): ``(d, lo, hi)``.  The pairs are
    counted as ``both`` (a success in A and in B), ``only_a``, ``only_b`` and
    ``neither``."""
    a, b, c, d = both, only_a, only_b, neither
    n = a + b + c + d
    if n == 0:
        return (float("nan"), float("nan"), float("nan"))
    p1, p2 = (a + b) / n, (a + c) / n
    l1, u1 = wilson(a + b, n, z)
    l2, u2 = wilson(a + c, n, z)
    den = (a + b) * (c + d) * (a + c) * (b + d)
    num = a * d - b * c
    if num > 0:  # (Newcombe's continuity correction of the correlation)
        num = max(num - n / 2, 0.0)
    phi = num / math.sqrt(den) if den > 0 else 0.0
    diff = p2 - p1
    lo = diff - math.sqrt(
        max(0.0, (p2 - l2) ** 2 - 2 * phi * (p2 - l2) * (u1 - p1) + (u1 - p1) ** 2)
    )
    hi = diff + math.sqrt(
        max(0.0, (u2 - p2) ** 2 - 2 * phi * (u2 - p2) * (p1 - l1) + (p1 - l1) ** 2)
    )
    return (diff, max(-1.0, lo), min(1.0, hi))


class Counts:
    def __init__(self):
        self.k = 0
        self.n = 0

    def add(self, success: bool):
        self.n += 1
        self.k += int(success)

    @property
    def rate(self) -> float:
        return self.k / self.n if self.n else float("nan")

    def cell(self) -> str:
        if not self.n:
            return "-"
        lo, hi = wilson(self.k, self.n)
        return f"{100 * self.rate:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] {self.k}/{self.n}"


def _ordered(values, preferred=()):
    seen = list(dict.fromkeys(values))
    first = [v for v in preferred if v in seen]
    return first + [v for v in seen if v not in first]


def _mm(noise: float) -> str:
    return f"{1e3 * noise:g} mm"


def tgsr_table(rows: list[dict]):
    """{(grid, method, noise or None, object or None, bin): Counts}; None pools over that key."""
    t: dict = collections.defaultdict(Counts)
    for r in rows:
        ok = bool(r["success"])
        for noise in (r["noise"], None):
            for obj in (r["object"], None):
                t[(r["grid"], r["method"], noise, obj, r["bin"])].add(ok)
                t[(r["grid"], r["method"], noise, obj, None)].add(ok)
    return t


def _grid_order(rows, grid, store):
    spec = store.grid_spec(grid) or {}
    g_rows = [r for r in rows if r["grid"] == grid]
    objects = _ordered([r["object"] for r in g_rows], spec.get("objects", ()))
    bins = _ordered([r["bin"] for r in g_rows], [b["name"] for b in spec.get("distances", ())])
    noises = sorted({r["noise"] for r in g_rows})
    methods = _ordered(
        [r["method"] for r in g_rows], ("adaptive", "paper", "antipodal", "pointnet")
    )
    return g_rows, objects, bins, noises, methods


def _md_table(header, body) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in body]
    return out


def write_report(db, out, grid: str | None = None) -> list[Path]:
    """Write report.md, tgsr.csv, failures.csv and the two PNGs to ``out``; returns their paths."""
    out = Path(out)
    store = ResultStore(db, readonly=True)
    try:
        rows = store.rows(grid)
        grids = _ordered([r["grid"] for r in rows])
        orders = {g: _grid_order(rows, g, store) for g in grids}
        specs = {g: store.grid_spec(g) or {} for g in grids}
    finally:
        store.close()
    out.mkdir(parents=True, exist_ok=True)
    table = tgsr_table(rows)
    md = [
        "# Benchmark report",
        "",
        f"Database `{db}`: {len(rows)} trials" + (f" of grid {grid!r}" if grid else "") + ".",
        "",
    ]
    if not rows:
        md.append("No trials stored yet.")
    versions = collections.Counter(r["code_version"] for r in rows)
    if versions:
        md += [
            "Code versions: " + ", ".join(f"`{v}` ({n} trials)" for v, n in versions.most_common()),
            "",
        ]
    md += [
        "TGSR (target grasp success rate, %) with its Wilson 95% interval and successes/trials. "
        "A trial succeeds when the target ends lifted over the grid's success height "
        "(the paper: 0.20 m, lifted at 4 m/s^2) and is still between the fingers after the hold. "
        "Trials with outcome `error` count as failures.",
        "",
    ]
    csv_rows, fail_rows, clearing_rows, attempt_rows, vgn_rows = [], [], [], [], []
    for g in grids:
        g_rows, objects, bins, noises, methods = orders[g]
        spec = specs[g]
        md += [f"## Grid `{g}`", ""]
        if spec.get("clearing"):
            md += _clearing_section(g, g_rows, objects, methods, spec, clearing_rows, attempt_rows)
            continue
        if spec.get("vgn"):
            md += _vgn_section(g, g_rows, methods, spec, vgn_rows)
            _attempt_rows(g, g_rows, attempt_rows)
            continue
        if spec:
            md += [
                f"Scenario `{Path(spec.get('scenario', '?')).name}`, success height "
                f"{spec.get('success_height')} m, lift {spec.get('lift_height')} m at "
                f"{spec.get('lift_peak_acceleration')} m/s^2, hold {spec.get('hold_time')} s; "
                "distance bins "
                + ", ".join(
                    f"{b['name']} {b['min']}-{b['max']} m" for b in spec.get("distances", ())
                )
                + ".",
                "",
            ]
        header = ["Dist."] + [o.replace("_", " ") for o in objects] + ["All objects"]
        for m in methods:
            md += [f"### Method `{m}`", ""]
            for noise in [None] + noises:
                title = (
                    "Pooled over the noise levels (the paper's Table 1 layout)"
                    if noise is None
                    else f"Noise sigma {_mm(noise)}"
                )
                body = [
                    [b]
                    + [table[(g, m, noise, o, b)].cell() for o in objects]
                    + [table[(g, m, noise, None, b)].cell()]
                    for b in bins
                ]
                body.append(
                    ["all"]
                    + [table[(g, m, noise, o, None)].cell() for o in objects]
                    + [table[(g, m, noise, None, None)].cell()]
                )
                md += [f"#### {title}", ""] + _md_table(header, body) + [""]
            for noise in noises + [None]:
                for o in objects + [None]:
                    for b in bins + [None]:
                        c = table[(g, m, noise, o, b)]
                        if c.n:
                            lo, hi = wilson(c.k, c.n)
                            csv_rows.append(
                                {
                                    "grid": g,
                                    "method": m,
                                    "noise_mm": "all" if noise is None else f"{1e3 * noise:g}",
                                    "object": o or "all",
                                    "bin": b or "all",
                                    "successes": c.k,
                                    "trials": c.n,
                                    "tgsr_pct": round(100 * c.rate, 2),
                                    "wilson_lo_pct": round(100 * lo, 2),
                                    "wilson_hi_pct": round(100 * hi, 2),
                                }
                            )
        md += _paper_comparison(g, methods, bins, objects, table)
        md += _failures(g, g_rows, methods, bins, fail_rows)
        md += _timings(g_rows, methods)
    files = []
    p = out / "report.md"
    p.write_text("\n".join(md) + "\n")
    files.append(p)
    p = out / "tgsr.csv"
    _write_csv(
        p,
        csv_rows,
        [
            "grid",
            "method",
            "noise_mm",
            "object",
            "bin",
            "successes",
            "trials",
            "tgsr_pct",
            "wilson_lo_pct",
            "wilson_hi_pct",
        ],
    )
    files.append(p)
    p = out / "failures.csv"
    _write_csv(
        p, fail_rows, ["grid", "method", "bin", "noise_mm", "object"] + list(OUTCOMES) + ["trials"]
    )
    files.append(p)
    if clearing_rows:
        p = out / "clearing.csv"
        _write_csv(p, clearing_rows, list(clearing_rows[0]))
        files.append(p)
    if attempt_rows:
        p = out / "attempts.csv"
        _write_csv(p, attempt_rows, list(attempt_rows[0]))
        files.append(p)
    if vgn_rows:
        p = out / "vgn.csv"
        _write_csv(p, vgn_rows, list(vgn_rows[0]))
        files.append(p)
    picked = [g for g in grids if not specs[g].get("clearing") and not specs[g].get("vgn")]
    if picked:
        g_rows = [r for r in rows if r["grid"] in picked]
        files += plot_tgsr(out / "tgsr_by_object.png", picked, orders, table)
        files += plot_times(out / "estimation_time.png", g_rows, picked, orders)
    return files


def clearing_table(g_rows: list[dict]) -> dict:
    """A clearing grid's counts: {(method, experiment or None): {runs, targets, cleared,
    attempts, stages (Counter of the attempts' outcomes), cpu, wall (lists, s a run)}}
    from its trials' stored attempts (``result_json``); None pools the experiments."""
    import json

    t: dict = {}
    for r in g_rows:
        res = json.loads(r["result_json"] or "{}")
        for key in ((r["method"], r["object"]), (r["method"], None)):
            c = t.setdefault(
                key,
                dict(
                    runs=0,
                    targets=0,
                    cleared=0,
                    attempts=0,
                    stages=collections.Counter(),
                    models=collections.defaultdict(lambda: [0, 0]),
                    fell_off=0,
                    displaced=0,
                    cpu=[],
                    wall=[],
                    errors=0,
                ),
            )
            c["runs"] += 1
            if r["outcome"] == "error":  # (a run that raised: its targets are unknown)
                c["errors"] += 1
                continue
            c["targets"] += res["n_targets"]
            c["cleared"] += res["n_cleared"]
            c["attempts"] += res["n_attempts"]
            c["stages"].update(a["outcome"] for a in res["attempts"])
            c["fell_off"] += len(res["fell_off"])
            c["displaced"] += sum(len(a["displaced"]) for a in res["attempts"])
            models = {a["target"]: a["model"] for a in res["attempts"]}
            for n in res["targets"]:
                m = models.get(n, n.rsplit("_", 1)[0])
                c["models"][m][0] += int(n in res["cleared"])
                c["models"][m][1] += 1
            c["cpu"].append(r["t_cpu"])
            c["wall"].append(r["t_total"])
    return t


def vgn_table(g_rows: list[dict]) -> dict:
    """A clutter-removal grid's counts per method: {method: {rounds, errors, placed, attempts,
    successes, stages (Counter of the attempts' outcomes), ends (Counter), left (objects that
    left the workspace), skips (the planner's no-grasp targets), tries (placement), cpu (s a
    round)}} from the rounds' stored ``result_json``."""
    import json

    t: dict = {}
    for r in g_rows:
        c = t.setdefault(
            r["method"],
            dict(
                rounds=0,
                errors=0,
                placed=0,
                attempts=0,
                successes=0,
                stages=collections.Counter(),
                ends=collections.Counter(),
                left=0,
                skips=0,
                tries=0,
                cpu=[],
            ),
        )
        c["rounds"] += 1
        if r["outcome"] == "error":
            c["errors"] += 1
            continue
        res = json.loads(r["result_json"] or "{}")
        c["placed"] += res["n_placed"]
        c["attempts"] += res["n_attempts"]
        c["successes"] += res["n_cleared"]
        c["stages"].update(a["outcome"] for a in res["attempts"])
        c["ends"][res["end"]] += 1
        c["left"] += len(res["left_workspace"])
        c["skips"] += res["planner_skips"]
        c["tries"] += res["tries"]
        c["cpu"].append(r["t_cpu"])
    return t


def _rate(k: int, n: int) -> str:
    """``k/n = p % [lo-hi]`` (Wilson 95 %), or ``-`` for n = 0."""
    if not n:
        return "-"
    lo, hi = wilson(k, n)
    return f"{k}/{n} = {100 * k / n:.1f} % [{100 * lo:.1f}-{100 * hi:.1f}]"


def _vgn_section(g, g_rows, methods, spec, vgn_rows):
    """The VGN / GIGA clutter-removal layout (GSR and DR per method, beside the published
    numbers), the attempts' stages, how the rounds ended, the cost of a round."""
    import numpy as np

    t = vgn_table(g_rows)
    v = spec["vgn"]
    mode = v["mode"]
    md = [
        f"Scenario `{Path(spec.get('scenario', '?')).name}`: clutter removal by the VGN / GIGA "
        f"protocol, **{mode}** scenes of up to {v['objects_per_round']} objects in a "
        f"{100 * v['workspace_size']:.0f} cm workspace, the hand: `{v['hand']}` "
        + (
            "(the gripper on the arm, not the papers' free-floating hand)"
            if v["hand"] == "arm"
            else "(the papers' free-floating hand: the gripper moved by a pose controller, no arm)"
        )
        + f"; a round ends after {v['max_failures']} consecutive failures, when the planner "
        "returns no grasp or the view is empty.  GSR = successes / attempts, DR = successes / "
        "objects placed, pooled over the rounds (Wilson 95 % intervals); one seed, so no "
        "spread over seeds (the papers: 5 seeds of 100 rounds, the mean).",
        "",
        "| Method | rounds | objects placed | attempts | GSR | DR |",
        "|---|---|---|---|---|---|",
    ]
    for m in methods:
        x = t.get(m)
        if not x:
            continue
        n_ok = max(1, x["rounds"] - x["errors"])
        md.append(
            f"| ours: `{m}` | {x['rounds']} | {x['placed']} ({x['placed'] / n_ok:.1f} a round) "
            f"| {x['attempts']} | {_rate(x['successes'], x['attempts'])} "
            f"| {_rate(x['successes'], x['placed'])} |"
        )
        lo, hi = wilson(x["successes"], x["attempts"]) if x["attempts"] else (0.0, 0.0)
        dlo, dhi = wilson(x["successes"], x["placed"]) if x["placed"] else (0.0, 0.0)
        vgn_rows.append(
            {
                "grid": g,
                "mode": mode,
                "hand": v["hand"],
                "method": m,
                "rounds": x["rounds"],
                "errors": x["errors"],
                "placed": x["placed"],
                "attempts": x["attempts"],
                "successes": x["successes"],
                "gsr_pct": round(100 * x["successes"] / x["attempts"], 2) if x["attempts"] else "",
                "gsr_lo_pct": round(100 * lo, 2),
                "gsr_hi_pct": round(100 * hi, 2),
                "dr_pct": round(100 * x["successes"] / x["placed"], 2) if x["placed"] else "",
                "dr_lo_pct": round(100 * dlo, 2),
                "dr_hi_pct": round(100 * dhi, 2),
                **{f"attempts_{k}": x["stages"][k] for k in VGN_STAGES},
                **{f"end_{k}": x["ends"][k] for k in VGN_ENDS},
                "cpu_s_per_round": round(float(np.mean(x["cpu"])), 1) if x["cpu"] else "",
            }
        )
    for k, (gsr, dr) in PAPER_VGN[mode].items():
        md.append(
            f"| published: {k} | 100 x 5 seeds | (5 a round) | - | {gsr:.1f} % | "
            + (f"{dr:.1f} % |" if dr is not None else "- |")
        )
    md += [
        "",
        "The published rows are the papers' own simulations (PyBullet, their object sets, a "
        "free-floating hand): not strictly comparable with ours (our objects, "
        + ("our arm and gripper" if v["hand"] == "arm" else "our gripper")
        + ", Drake).",
        "",
        "### Attempts per stage and how the rounds ended",
        "",
    ]
    stages = [s for s in VGN_STAGES if any(x["stages"][s] for x in t.values())]
    header = ["Method"] + stages + ["attempts"] + [f"end: {e}" for e in VGN_ENDS]
    header += ["left workspace", "planner skips", "placement tries"]
    body = [
        [m]
        + [t[m]["stages"][s] for s in stages]
        + [t[m]["attempts"]]
        + [t[m]["ends"][e] for e in VGN_ENDS]
        + [t[m]["left"], t[m]["skips"], t[m]["tries"]]
        for m in methods
        if m in t
    ]
    md += _md_table(header, body) + [""]
    md += [
        "(`pregrasp_contact`: the robot touched something at the pregrasp; `execution`: the "
        "fingers closed on nothing or the object did not come up; `slip`: lost after the "
        "retreat.  `planner skips`: targets the method or the validator found no grasp for, "
        "before the one executed; `left workspace`: objects pushed out, not cleared.)",
        "",
        "CPU a round (s, the worker's): "
        + ", ".join(
            f"`{m}` {np.mean(t[m]['cpu']):.0f} over {len(t[m]['cpu'])} rounds"
            for m in methods
            if m in t and t[m]["cpu"]
        ),
        "",
    ]
    errors = [r for r in g_rows if r["outcome"] == "error"]
    if errors:
        md += [f"{len(errors)} round(s) ended in `error`; first ones:", ""]
        md += [f"- `{r['method']}/{r['cell']}/{r['idx']}`: {r['reason']}" for r in errors[:5]]
        md += [""]
    return md


def _attempt_rows(g, g_rows, attempt_rows) -> None:
    """Every stored attempt of a clearing or clutter-removal grid's runs, as rows of
    ``attempts.csv`` (appended to ``attempt_rows``)."""
    import json

    for r in g_rows:
        for a in json.loads(r["result_json"] or "{}").get("attempts", ()):
            attempt_rows.append(
                {
                    "grid": g,
                    "method": r["method"],
                    "experiment": r["object"],
                    "run": r["idx"],
                    "number": a["number"],
                    "target": a["target"],
                    "model": a["model"],
                    "attempt": a["attempt"],
                    "outcome": a["outcome"],
                    "failure_stage": a["failure_stage"],
                    "distance_m": round(a["distance"], 3),
                    "lifted_m": round(a["lifted_height"], 3),
                    "displaced": " ".join(a["displaced"]),
                    "fell_off": " ".join(a["fell_off"]),
                    "cpu_s": round(a["t_cpu"], 2),
                    "reason": a["reason"],
                }
            )


def _clearing_section(g, g_rows, experiments, methods, spec, clearing_rows, attempt_rows):
    """The paper's Table 3 layout for a clearing grid, beside the paper's numbers; the attempts'
    stages and the cost of a run."""

    import numpy as np

    t = clearing_table(g_rows)
    c = spec["clearing"]
    bases = {e["name"]: e for e in c["experiments"]}
    md = [
        f"Scenario `{Path(spec.get('scenario', '?')).name}`: clearing runs of "
        f"{c['targets'] or 'all the'} targets, up to {c['attempts']} attempts a target; "
        "experiments "
        + ", ".join(
            f"`{n}` (arm base at {bases[n]['base_xyz']} m, yaw {bases[n]['base_yaw_deg']:g} deg)"
            for n in experiments
        )
        + ".  A target succeeds when an attempt lifts it over the success height "
        f"({spec.get('success_height')} m, judged on the simulated object); the success rate is "
        "successes / targets (Wilson 95 % interval), the attempts are summed over the runs (per "
        "run in brackets).",
        "",
        "### Beside the paper's Table 3 (the paper's real robot, not ours)",
        "",
    ]
    header = ["Method"]
    for e in experiments:
        header += [f"{e}: attempts", f"{e}: success rate"]
    body = []
    for m in methods:
        row = [f"ours: `{m}`"]
        for e in experiments:
            x = t.get((m, e))
            if not x or not x["targets"]:
                row += ["-", "-"]
                continue
            lo, hi = wilson(x["cleared"], x["targets"])
            per = x["attempts"] / max(1, x["runs"] - x["errors"])
            row += [
                f"{x['attempts']} ({per:.1f} a run of {x['targets'] // max(1, x['runs'])})",
                f"{x['cleared']}/{x['targets']} = {100 * x['cleared'] / x['targets']:.0f} % "
                f"[{100 * lo:.0f}-{100 * hi:.0f}]",
            ]
        body.append(row)
    for k, values in PAPER_TABLE3.items():
        row = [f"paper (real): {k}"]
        for i, _ in enumerate(experiments):
            row += [f"{values[i][0]}", f"{values[i][1]:.0f} %"] if i < 2 else ["-", "-"]
        body.append(row)
    md += _md_table(header, body) + [""]
    md += [
        "Our `adaptive` and `paper` rows stand beside the paper's method, `antipodal` beside GPD "
        "and `pointnet` beside PointNetGPD (re-implementations, docs/baselines.md).",
        "",
        "### Attempts per stage",
        "",
        "Where each attempt ended (counts of attempts): `success`, or the stage that failed "
        "(as in the pick: `perception`, `estimation`, `no_valid_candidate`, `execution`, `slip`).",
        "",
    ]
    stages = list(OUTCOMES[:-1])
    header = ["Method", "Experiment"] + stages + ["attempts", "runs", "displaced", "fell off"]
    body = []
    for m in methods:
        for e in experiments + [None]:
            x = t.get((m, e))
            if not x:
                continue
            body.append(
                [m, e or "all"]
                + [x["stages"][s] for s in stages]
                + [x["attempts"], x["runs"], x["displaced"], x["fell_off"]]
            )
            lo, hi = wilson(x["cleared"], x["targets"]) if x["targets"] else (0.0, 0.0)
            clearing_rows.append(
                {
                    "grid": g,
                    "method": m,
                    "experiment": e or "all",
                    "runs": x["runs"],
                    "errors": x["errors"],
                    "targets": x["targets"],
                    "cleared": x["cleared"],
                    "attempts": x["attempts"],
                    "success_pct": round(100 * x["cleared"] / x["targets"], 2)
                    if x["targets"]
                    else "",
                    "wilson_lo_pct": round(100 * lo, 2),
                    "wilson_hi_pct": round(100 * hi, 2),
                    **{f"attempts_{s}": x["stages"][s] for s in stages},
                    "cpu_s_per_run": round(float(np.mean(x["cpu"])), 2) if x["cpu"] else "",
                    "wall_s_per_run": round(float(np.mean(x["wall"])), 2) if x["wall"] else "",
                }
            )
    md += _md_table(header, body) + [""]
    md += [
        "(`displaced`: other objects moved more than 1 cm by an attempt, summed; `fell off`: "
        "objects that left the table.)",
        "",
        "### Targets cleared per object model (both experiments)",
        "",
    ]
    shown = sorted({k for m in methods for k in t.get((m, None), {}).get("models", {})})
    body = [
        [m] + [f"{t[(m, None)]['models'][k][0]}/{t[(m, None)]['models'][k][1]}" for k in shown]
        for m in methods
        if (m, None) in t
    ]
    md += _md_table(["Method"] + shown, body) + [""]
    md += ["### Cost of a run (seconds: the worker's CPU, and wall)", ""]
    body = []
    for m in methods:
        for e in experiments:
            x = t.get((m, e))
            if x and x["cpu"]:
                body.append(
                    [
                        m,
                        e,
                        f"{np.mean(x['cpu']):.0f}",
                        f"{np.mean(x['wall']):.0f}",
                        f"{np.sum(x['cpu']) / max(1, x['attempts']):.2f}",
                        len(x["cpu"]),
                    ]
                )
    md += _md_table(
        ["Method", "Experiment", "CPU a run", "wall a run", "CPU an attempt", "runs"], body
    ) + [""]
    errors = [r for r in g_rows if r["outcome"] == "error"]
    if errors:
        md += [f"{len(errors)} run(s) ended in `error`; first ones:", ""]
        md += [f"- `{r['method']}/{r['cell']}/{r['idx']}`: {r['reason']}" for r in errors[:5]]
        md += [""]
    _attempt_rows(g, g_rows, attempt_rows)
    return md


def _write_csv(path, rows, fields):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


def _paper_comparison(g, methods, bins, objects, table) -> list[str]:
    if g.startswith("paper_table2"):
        return _paper_table2(g, methods, objects, table)
    md = [
        "### Beside the paper's Table 1 (the paper's Gazebo results, not ours)",
        "",
        "Mean TGSR % pooled over objects and noise levels per distance bin.  The paper's rows are "
        "its Gazebo simulation (different arm, gripper, objects' models and physics), printed for "
        "orientation; its `Avg.` column is as printed (it is not the mean of its own per-object "
        "entries).",
        "",
    ]
    header = (
        ["Dist."]
        + [f"ours: `{m}`" for m in methods]
        + [f"paper (Gazebo): {k}" for k in PAPER_MEANS]
    )
    body = []
    for b in bins:
        body.append(
            [b]
            + [table[(g, m, None, None, b)].cell() for m in methods]
            + [f"{PAPER_MEANS[k][b]:.1f}" if b in PAPER_MEANS[k] else "-" for k in PAPER_MEANS]
        )
    md += _md_table(header, body) + [""]
    shown = [o for o in PAPER_OBJECTS if o in objects]
    if shown:
        md += ["Per object (the paper's Gazebo Table 1, as printed):", ""]
        header = ["Dist.", "Method"] + [o.replace("_", " ") for o in PAPER_OBJECTS]
        body = [
            [b, k] + [f"{v:.1f}" for v in PAPER_TABLE1[k][b]]
            for b in ("d1", "d2", "d3")
            for k in PAPER_TABLE1
        ]
        md += _md_table(header, body) + [""]
    return md


def _paper_table2(g, methods, objects, table) -> list[str]:
    """The paper's Table 2 layout: success per object, ours (simulated) beside the paper's
    (real)."""
    shown = list(PAPER_TABLE2_OBJECTS) + [o for o in objects if o not in PAPER_TABLE2_OBJECTS]
    md = [
        "### Beside the paper's Table 2 (the paper's real robot, not ours)",
        "",
        "Success per object over all placements, with Wilson 95 % intervals; the paper's rows are "
        "its real Elfin5 + AG-95 experiment (20 placements an object, as printed; its `tape` "
        "column is headed "
        '"glue"), printed for orientation: ours are simulated.',
        "",
    ]
    header = ["Method"] + [o.replace("_", " ") for o in shown] + ["all"]
    body = [
        [f"ours: `{m}`"]
        + [table[(g, m, None, o, None)].cell() for o in shown]
        + [table[(g, m, None, None, None)].cell()]
        for m in methods
    ]
    for k, values in PAPER_TABLE2.items():
        row = dict(zip(PAPER_TABLE2_OBJECTS, values, strict=True))
        body.append(
            [f"paper (real): {k}"]
            + [f"{row[o]:.0f} %" if o in row else "-" for o in shown]
            + [f"{sum(values) / len(values):.1f} %"]
        )
    return md + _md_table(header, body) + [""]


def _failures(g, g_rows, methods, bins, fail_rows) -> list[str]:
    md = [
        "### Outcomes per stage",
        "",
        "Where the trials ended: `success`, or the stage that failed (`perception`: the target "
        "not seen; `estimation`: no grasp; `no_valid_candidate`: no candidate passed IK/collision "
        "validation; `execution`: the hand closed on nothing or the object did not come up; "
        "`slip`: lost during the hold; `error`: an exception or a dead worker).  Counts, with % "
        "of the row's trials.",
        "",
    ]
    header = ["Method", "Dist."] + list(OUTCOMES) + ["trials"]
    body = []
    groups = collections.defaultdict(collections.Counter)
    for r in g_rows:
        for b in (r["bin"], "all"):
            groups[(r["method"], b)][r["outcome"]] += 1
        groups[(r["method"], r["bin"], r["noise"], r["object"])][r["outcome"]] += 1
    for m in methods:
        for b in bins + ["all"]:
            c = groups.get((m, b))
            if not c:
                continue
            n = sum(c.values())
            body.append(
                [m, b]
                + [f"{c[o]} ({100 * c[o] / n:.0f}%)" if c[o] else "0" for o in OUTCOMES]
                + [n]
            )
    for key, c in groups.items():
        if len(key) == 4:
            m, b, noise, o = key
            fail_rows.append(
                {
                    "grid": g,
                    "method": m,
                    "bin": b,
                    "noise_mm": f"{1e3 * noise:g}",
                    "object": o,
                    **{k: c[k] for k in OUTCOMES},
                    "trials": sum(c.values()),
                }
            )
    md += _md_table(header, body) + [""]
    errors = [r for r in g_rows if r["outcome"] == "error"]
    if errors:
        md += [f"{len(errors)} trial(s) ended in `error`; first ones:", ""]
        md += [
            f"- id {r['id']} `{r['method']}/{r['cell']}/{r['idx']}`: {r['reason']}"
            for r in errors[:5]
        ] + [""]
    return md


def _timings(g_rows, methods) -> list[str]:
    import numpy as np

    md = [
        "### Time per trial (median, seconds; wall per stage, `cpu` the worker's CPU time for the "
        "whole trial)",
        "",
    ]
    keys = (
        "t_perception",
        "t_estimation",
        "t_validation",
        "t_simulation",
        "t_build",
        "t_total",
        "t_cpu",
    )
    header = ["Method"] + [k[2:] for k in keys] + ["trials"]
    body = []
    for m in methods:
        rs = [r for r in g_rows if r["method"] == m]
        cells = []
        for k in keys:
            v = [r[k] for r in rs if r[k] is not None]
            cells.append(f"{np.median(v):.3f}" if v else "-")
        body.append([m] + cells + [len(rs)])
    return md + _md_table(header, body) + [""]


# ---------------------------------------------------------------------------
# plots


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_tgsr(path: Path, grids, orders, table) -> list[Path]:
    """Fig. 9: TGSR per object, one panel per noise level, methods side by side (Wilson 95% error
    bars)."""
    import numpy as np

    plt = _plt()
    written = []
    for gi, g in enumerate(grids):
        _, objects, _, noises, methods = orders[g]
        fig, axes = plt.subplots(
            len(noises),
            1,
            figsize=(max(7.0, 1.1 * len(objects) + 2), 2.8 * len(noises) + 0.6),
            sharex=True,
            squeeze=False,
        )
        width = 0.8 / max(1, len(methods))
        x = np.arange(len(objects))
        colors = plt.get_cmap("tab10").colors
        for ax, noise in zip(axes[:, 0], noises, strict=True):
            for j, m in enumerate(methods):
                cs = [table[(g, m, noise, o, None)] for o in objects]
                rate = np.array([100 * c.rate if c.n else np.nan for c in cs])
                ci = np.array([wilson(c.k, c.n) if c.n else (np.nan, np.nan) for c in cs]) * 100
                err = np.vstack([rate - ci[:, 0], ci[:, 1] - rate])
                pos = x - 0.4 + width * (j + 0.5)
                ax.bar(
                    pos,
                    rate,
                    width * 0.92,
                    yerr=err,
                    capsize=2,
                    color=colors[j % 10],
                    label=m,
                    error_kw={"elinewidth": 0.8, "ecolor": "0.25"},
                )
                for px, c, top in zip(pos, cs, ci[:, 1], strict=True):
                    if c.n:
                        ax.text(
                            px,
                            top + 1.5,
                            f"{c.k}/{c.n}",
                            ha="center",
                            va="bottom",
                            fontsize=6,
                            color="0.2",
                            rotation=90 if len(methods) * len(objects) > 12 else 0,
                        )
            ax.set_ylim(0, 118)
            ax.set_yticks(range(0, 101, 20))
            ax.set_ylabel("TGSR (%)")
            ax.set_title(f"noise sigma {_mm(noise)}", fontsize=10)
            ax.grid(axis="y", alpha=0.3)
            ax.set_axisbelow(True)
        axes[-1, 0].set_xticks(x, [o.replace("_", " ") for o in objects])
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.suptitle(
            f"Target grasp success rate per object, grid {g} (error bars: Wilson 95%; "
            "labels: successes/trials)",
            fontsize=10,
        )
        fig.legend(
            handles,
            labels,
            ncol=len(methods),
            fontsize=8,
            loc="upper center",
            bbox_to_anchor=(0.5, 0.965),
            frameon=False,
        )
        fig.tight_layout(rect=(0, 0, 1, 0.94))
        p = path if gi == 0 else path.with_name(f"{path.stem}_{g}{path.suffix}")
        fig.savefig(p, dpi=120)
        plt.close(fig)
        written.append(p)
    return written


def plot_times(path: Path, rows, grids, orders) -> list[Path]:
    """Fig. 11: box plot of the grasp estimation time per method (ms, all grids)."""
    plt = _plt()
    methods = _ordered([m for g in grids for m in orders[g][4]])
    data = [
        [
            1e3 * r["t_estimation"]
            for r in rows
            if r["method"] == m and r["t_estimation"] is not None
        ]
        for m in methods
    ]
    fig, ax = plt.subplots(figsize=(max(4.5, 1.4 * len(methods) + 2), 3.6))
    keep = [(m, d) for m, d in zip(methods, data, strict=True) if d]
    if keep:
        ax.boxplot([d for _, d in keep], showfliers=True, flierprops={"markersize": 2})
        ax.set_xticks(range(1, len(keep) + 1), [f"{m}\n(n={len(d)})" for m, d in keep])
        lo = min(min(d) for _, d in keep)
        hi = max(max(d) for _, d in keep)
        log = lo > 0 and hi / lo > 50
        if log:
            ax.set_yscale("log")
        ax.set_ylabel("grasp estimation time (ms" + (", log scale)" if log else ")"))
    ax.set_title("Grasp estimation time per trial (one CPU core)", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]
