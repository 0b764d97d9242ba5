"""``egrasp report DB --out DIR``: tables and plots from a benchmark database;
``egrasp report DB --trials``: its trials, one a line, keyed for
``egrasp demo --replay DB KEY``.

Writes ``report.md`` (the paper's Table 1 layout per method and noise level,
with Wilson 95% intervals and counts, the per-stage failure breakdown, the
paper's own Gazebo numbers beside ours), ``tgsr.csv`` (one row per method,
noise, object and distance), ``failures.csv``, ``tgsr_by_object.png`` (like
the paper's Fig. 9) and ``estimation_time.png`` (like Fig. 11), with
:func:`egrasp_drake.apps.bench.report.write_report`.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

__all__ = ["ReportOptions", "add_parser", "run", "write_files"]


@dataclass(frozen=True)
class ReportOptions:
    """``egrasp report``'s options: one field per flag (``egrasp report --help``; its
    parser holds the defaults)."""

    db: str
    out: str
    grid: str | None  # None: every grid in the database
    trials: bool


Options = ReportOptions


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "report",
        help="tables (Markdown, CSV) and plots (PNG) from a benchmark database, or its list of "
        "trials",
        description="Write report.md, tgsr.csv, failures.csv, tgsr_by_object.png and "
        "estimation_time.png "
        "from an egrasp bench database; with --trials, list its trials instead (the keys "
        "egrasp demo --replay DB KEY takes).",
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
    return p


def run(options: ReportOptions) -> int:
    """Write the report files, or list the trials with ``--trials``; 0."""
    o = options
    if o.trials:
        from egrasp_drake.apps.bench.store import ResultStore, trial_lines

        store = ResultStore(o.db, readonly=True)
        try:
            rows = store.rows(o.grid)
        finally:
            store.close()
        if not rows:
            print(f"{o.db}: no trials" + (f" of grid {o.grid!r}" if o.grid else ""))
            return 0
        print("\n".join(trial_lines(rows)))
        return 0
    write_files(o.db, o.out, grid=o.grid)
    return 0


def write_files(db, out, grid: str | None = None) -> None:
    """Write the report of ``db`` into ``out`` and say which files (also ``egrasp bench --out``)."""
    from egrasp_drake.apps.bench.report import write_report

    files = write_report(db, out, grid=grid)
    print(f"wrote {', '.join(str(f) for f in files)}")
