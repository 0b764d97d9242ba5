"""A trial that fails inside Drake is stored as an ``error`` and the grid goes on: a failed
internal check (``DRAKE_DEMAND``, which pydrake raises as ``SystemExit``) ended the whole run
of Table 1's seed 14 at a pen whose simulation diverged, and every resume at the same trial."""

from __future__ import annotations

import json

import pytest

from egrasp_drake.apps import pick as pick_module
from egrasp_drake.apps.bench import runner
from egrasp_drake.apps.bench.grid import load_grid

DIVERGED = (
    "Failure at bazel-out/k8-opt/bin/external/drake+/multibody/plant/multibody_plant.h:2897 in "
    "SetPositions(): condition 'AllFinite(q)' failed."
)


def _trials(n: int):
    grid = load_grid("quick")
    settings = runner.TrialSettings.from_grid(grid)
    cells = grid.cells()
    return [grid.trial("adaptive", *cells[i % len(cells)], i // len(cells)) for i in range(n)], (
        settings
    )


def test_a_failed_drake_check_is_stored_as_an_error_and_the_next_trial_runs(monkeypatch):
    (first, second), settings = _trials(2)
    real = pick_module.run_pick
    calls = []

    def run_pick(*a, **kw):
        calls.append(1)
        if len(calls) == 1:
            raise SystemExit(DIVERGED)
        return real(*a, **kw)

    monkeypatch.setattr(pick_module, "run_pick", run_pick)
    row = runner.run_trial(first, settings)
    assert row["outcome"] == "error" and row["success"] == 0
    assert "internal check failed" in row["reason"] and "diverged" in row["reason"]
    assert "SystemExit" in json.loads(row["result_json"])["traceback"]
    # the next trial runs (on a diagram built afresh) and is judged on the simulation
    after = runner.run_trial(second, settings)
    assert after["outcome"] != "error", after["reason"]
    assert after["outcome"] == "success" or after["failure_stage"]


def test_an_interrupt_is_not_stored_as_a_trials_error(monkeypatch):
    (first,), settings = _trials(1)

    def run_pick(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(pick_module, "run_pick", run_pick)
    with pytest.raises(KeyboardInterrupt):
        runner.run_trial(first, settings)


def test_other_exceptions_keep_their_type_in_the_reason():
    assert runner.error_reason(ValueError("bad")) == "ValueError: bad"
    assert runner.error_reason(SystemExit("done")) == "SystemExit: done"
    assert "diverged" in runner.error_reason(SystemExit(DIVERGED))
