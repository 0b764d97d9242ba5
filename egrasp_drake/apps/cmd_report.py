"""``egrasp report DB --out DIR``: tables and plots from a benchmark database;
``egrasp report DB --trials``: its trials, one a line, keyed for
``egrasp demo --replay DB KEY``.

Writes ``report.md`` (the paper's Table 1 layout per method and noise level,
with Wilson 95% intervals and counts, the per-stage failure breakdown, the
paper's own Gazebo numbers beside ours), ``tgsr.csv`` (one row per method,
noise, object and distance), ``failures.csv``, ``tgsr_by_object.png`` (like
the paper's Fig. 9) and ``estimation_time.png`` (like Fig. 11).
"""

from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser(
        "report",
        help="tables (Markdown, CSV) and plots (PNG) from a benchmark database, or its list of "
        "trials",
        description="Write report.md, tgsr.csv, failures.csv, tgsr_by_object.png and "
        "estimation_time.png from an egrasp bench database; with --trials, list its trials "
        "instead (the keys egrasp demo --replay DB KEY takes).",
    )
    p.add_argument("db", metavar="DB", help="results database written by egrasp bench")
    p.add_argument("--out", default="report", metavar="DIR", help="output folder (default report)")
    p.add_argument(
        "--grid", metavar="NAME", help="only this grid (default every grid in the database)"
    )
    p.add_argument(
        "--trials",
        action="store_true",
        help="list the stored trials (key, outcome, lifted height, reason) instead of writing "
        "files",
    )
    p.set_defaults(func=cmd_report)


def trial_key(row: dict, with_grid: bool = False) -> str:
    """A stored trial's key, ``METHOD/OBJECT/BIN/NOISE/INDEX`` (``adaptive/can/d2/5mm/0``),
    prefixed ``GRID:`` when asked (a database holding several grids)."""
    key = f"{row['method']}/{row['cell']}/{row['idx']}"
    return f"{row['grid']}:{key}" if with_grid else key


def trial_lines(rows: list[dict]) -> list[str]:
    """One line a trial: key, outcome, lifted height (m), and the failure's reason."""
    several = len({r["grid"] for r in rows}) > 1
    keys = [trial_key(r, several) for r in rows]
    width = max([len("key")] + [len(k) for k in keys])
    lines = [f"{'key':<{width}}  {'outcome':<18}  lifted  reason"]
    for k, r in zip(keys, rows, strict=True):
        lifted = "-" if r["lifted_height"] is None else f"{r['lifted_height']:.3f}"
        lines.append(
            f"{k:<{width}}  {r['outcome']:<18}  {lifted:>6}  {(r['reason'] or '')[:100]}".rstrip()
        )
    return lines


def cmd_report(args) -> int:
    if args.trials:
        from egrasp_drake.apps.bench.store import ResultStore

        store = ResultStore(args.db, readonly=True)
        try:
            rows = store.rows(args.grid)
        finally:
            store.close()
        if not rows:
            print(f"{args.db}: no trials" + (f" of grid {args.grid!r}" if args.grid else ""))
            return 0
        print("\n".join(trial_lines(rows)))
        return 0
    from egrasp_drake.apps.bench.report import write_report

    files = write_report(args.db, args.out, grid=args.grid)
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0
