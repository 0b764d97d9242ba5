"""``egrasp report DB --out DIR``: tables and plots from a benchmark database.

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
        help="tables (Markdown, CSV) and plots (PNG) from a benchmark database",
        description="Write report.md, tgsr.csv, failures.csv, tgsr_by_object.png and estimation_time.png "
                    "from an egrasp bench database.",
    )
    p.add_argument("db", metavar="DB", help="results database written by egrasp bench")
    p.add_argument("--out", default="report", metavar="DIR", help="output folder (default report)")
    p.add_argument("--grid", metavar="NAME", help="only this grid (default every grid in the database)")
    p.set_defaults(func=cmd_report)


def cmd_report(args) -> int:
    from .bench.report import write_report

    files = write_report(args.db, args.out, grid=args.grid)
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0
