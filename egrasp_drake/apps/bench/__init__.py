"""The benchmark harness (issue 5): grids of simulated picks (the paper's
Table 1), a resumable SQLite store, a process pool or Ray, and reports.

- :mod:`.grid`: grid YAML -> :class:`~.grid.Grid`, cells, trials, seeds;
- :mod:`.store`: :class:`~.store.ResultStore`, one row per trial;
- :mod:`.runner`: :func:`~.runner.run_trial`, :func:`~.runner.run_grid`;
- :mod:`.progress`: the progress bar;
- :mod:`.report`: tables (Markdown, CSV) and plots (PNG) from a database.
"""

from egrasp_drake.apps.bench.grid import DistanceBin, Grid, GridError, Trial, load_grid
from egrasp_drake.apps.bench.store import DatabaseError, ResultStore

__all__ = ["DistanceBin", "Grid", "GridError", "Trial", "load_grid", "DatabaseError", "ResultStore"]
