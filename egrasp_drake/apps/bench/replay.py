"""Re-running one stored benchmark trial (``egrasp demo --replay DB TRIAL_ID``)."""

from __future__ import annotations

import json

from egrasp_drake.apps.bench.grid import DistanceBin, Trial
from egrasp_drake.apps.bench.runner import TrialSettings, trial_pick, trial_scenario
from egrasp_drake.apps.bench.store import DatabaseError, ResultStore


def stored_trial(db, trial_id: str) -> tuple[Trial, TrialSettings, dict]:
    """A stored trial's :class:`Trial`, its :class:`TrialSettings` and its row."""
    store = ResultStore(db, readonly=True)
    try:
        row = store.row(trial_id)
    finally:
        store.close()
    try:
        spec = json.loads(row["trial_json"])
        t = dict(spec["trial"])
        t["bin"] = DistanceBin(**t["bin"])
        trial = Trial(**t)
        # rows from before the "observe" setting existed used the fixed pose
        settings = TrialSettings(**{"observe": "fixed", **spec["settings"]})
    except (TypeError, KeyError, ValueError) as exc:
        raise DatabaseError(
            f"trial {trial_id!r} in {db}: its stored description cannot be read ({exc})"
        ) from None
    return trial, settings, row


def replay_arguments(db, trial_id: str) -> tuple[dict, dict]:
    """(keyword arguments of :func:`~egrasp_drake.apps.demo.run_demo` that re-run the
    trial exactly, its stored row)."""
    trial, settings, row = stored_trial(db, trial_id)
    if settings.clearing or settings.vgn:
        raise DatabaseError(
            f"trial {trial_id!r} in {db} is a whole clearing run (grid {row['grid']!r}), which "
            "egrasp demo does not replay; re-run it with pictures of every attempt: "
            f"python benchmarks/clearing_pictures.py {db} {trial_id} --out DIR"
        )
    setup, options = trial_pick(trial, settings)
    kwargs = dict(
        scenario=trial_scenario(settings, trial),
        obj=None,
        trial=setup,
        options=options,
        extra={
            "replay": {
                "db": str(db),
                "trial_id": str(trial_id),
                "row_id": row["id"],
                "grid": row["grid"],
                "cell": row["cell"],
                "index": row["idx"],
                "stored_outcome": row["outcome"],
                "stored_lifted_height": row["lifted_height"],
                "stored_code_version": row["code_version"],
            }
        },
    )
    return kwargs, row
