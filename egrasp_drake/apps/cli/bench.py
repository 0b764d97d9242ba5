"""``egrasp bench``: run a benchmark grid of simulated picks into a SQLite database.

Usage::

    egrasp bench --grid sim/benchmarks/paper_table1.yaml [--trials N]
                 [--methods adaptive,paper,...] [--workers K] [--ray auto|ADDRESS]
                 [--db results.sqlite] [--out DIR] [--physics reference|fast]

Re-running the same command resumes (finished trials are skipped); two runs
on one database share its trials (each says so).  With ``--out`` the report
(:mod:`egrasp_drake.apps.bench.report`, as ``egrasp report`` writes it) is
written at the end.  Exit status 0 when the run completed, 2 on bad input
(grid, methods, database), 130 when interrupted (finished trials are kept).
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass

from egrasp_drake.apps.cli.common import positive_int

__all__ = ["BenchOptions", "add_parser", "run"]


@dataclass(frozen=True)
class BenchOptions:
    """``egrasp bench``'s options: one field per flag (``egrasp bench --help``; its
    parser holds the defaults)."""

    grid: str
    trials: int | None  # per cell; None: the grid's
    methods: list[str] | None  # None: the grid's
    workers: int | None
    ray: str | None
    db: str
    out: str | None
    max_new: int | None
    no_reuse: bool
    busy_timeout: float
    quiet: bool
    physics: str | None = None  # None: the grid's


Options = BenchOptions


def _methods(text: str) -> list[str]:
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise argparse.ArgumentTypeError("expected a comma-separated list of grasp methods")
    return items


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "bench",
        help="run a benchmark grid of simulated picks (the paper's Table 1) into SQLite",
        description="Run every trial of a benchmark grid (objects x distance bins x noise levels "
        "x trials, "
        "for each method) as full simulated picks, one SQLite row per trial committed as it "
        "finishes.  Re-running the same command resumes where it stopped.",
        epilog="examples:\n"
        "  egrasp bench --grid quick --db quick.sqlite --out quick_report\n"
        "  egrasp bench --grid sim/benchmarks/paper_table1.yaml --methods adaptive,paper --db "
        "t1.sqlite\n"
        "  egrasp bench --grid paper_table1 --ray auto --workers 2 --db t1.sqlite\n"
        "  egrasp bench --grid paper_table1 --ray 10.0.0.5:6379 --db t1.sqlite   (an existing "
        "cluster)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--grid",
        required=True,
        metavar="FILE",
        help="grid YAML, or the name of one in sim/benchmarks/ (quick, paper_table1, "
        "paper_table1_clutter, "
        "paper_table1_kinematic)",
    )
    p.add_argument(
        "--trials",
        type=positive_int,
        metavar="N",
        help="trials per cell (default the grid's; more later extends the same run)",
    )
    p.add_argument(
        "--methods",
        type=_methods,
        metavar="M1,M2",
        help="grasp methods, comma-separated (default the grid's methods)",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        metavar="K",
        help="worker processes, or Ray CPUs with --ray auto (default all cores)",
    )
    p.add_argument(
        "--ray",
        metavar="auto|ADDRESS",
        help="run trials as Ray tasks: 'auto' starts a local Ray on 127.0.0.1, "
        "ADDRESS connects to an existing cluster",
    )
    p.add_argument(
        "--db",
        default="results.sqlite",
        metavar="FILE",
        help="results database (default results.sqlite; created if missing)",
    )
    p.add_argument("--out", metavar="DIR", help="write the report (egrasp report) here at the end")
    p.add_argument(
        "--max-new",
        type=positive_int,
        metavar="N",
        help="stop after N new trials (for measurements; the rest resume later)",
    )
    p.add_argument(
        "--no-reuse",
        action="store_true",
        help="build a new pick diagram for every trial (the outcome is the same; slower)",
    )
    p.add_argument(
        "--busy-timeout",
        type=float,
        default=10.0,
        metavar="SECONDS",
        help="how long to wait for a database locked by another program (default 10)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--physics",
        choices=("reference", "fast"),
        help="how much of a trial is simulated (default the grid's, 'reference' unless it says): "
        "'fast' moves the arm through free space kinematically, renders nothing after the last "
        "look and ends the hold once the outcome is settled (apps/pick.py, PickOptions); the grid "
        "becomes another one (its fingerprint changes), so a database holds one or the other",
    )
    return p


def run(options: BenchOptions) -> int:
    """Run the grid's missing trials into the database (and write the report with
    ``--out``); prints what ran, how fast, and what the database holds; 0."""
    from egrasp_drake.apps.bench.grid import check_methods, load_grid
    from egrasp_drake.apps.bench.progress import Progress
    from egrasp_drake.apps.bench.runner import run_grid
    from egrasp_drake.apps.bench.store import ResultStore

    o = options
    grid = load_grid(o.grid)
    if o.physics is not None:
        grid = dataclasses.replace(grid, physics=o.physics)
    methods = o.methods or grid.methods
    check_methods(methods)
    store = ResultStore(o.db, busy_timeout=o.busy_timeout)
    try:
        summary = run_grid(
            grid,
            store,
            methods=methods,
            trials=o.trials,
            workers=o.workers,
            ray=o.ray,
            progress=None if o.quiet else Progress(),
            reuse=not o.no_reuse,
            max_trials=o.max_new,
        )
        stored = store.count(grid.name)
    finally:
        store.close()
    cores = summary.workers
    print(
        f"{summary.ran} trials run in {summary.wall:.1f} s ({summary.rate_per_min:.1f}/min with "
        f"{cores} "
        f"{summary.backend} workers, {summary.rate_per_min / cores:.1f}/min per worker); "
        f"{summary.successes} succeeded; {stored} trials of grid {grid.name!r} in {o.db}"
        + (f"; {summary.duplicates} duplicate results ignored" if summary.duplicates else "")
        + (f"; {summary.taken} left to another run on the same database" if summary.taken else "")
    )
    if o.out:
        from egrasp_drake.apps.cli.report import write_files

        write_files(o.db, o.out)
    return 0
