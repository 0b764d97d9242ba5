"""Shared fixtures: one small pool run of the quick grid (1 trial a cell, two
methods: 8 trials) reused by the end-to-end, Ray and replay tests."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "sim" / "benchmarks" / "quick.yaml"


def egrasp(*args, timeout=300, **kw) -> subprocess.CompletedProcess:
    """``egrasp ARGS`` in a subprocess (the real command line)."""
    return subprocess.run(
        [sys.executable, "-m", "egrasp_drake.apps.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        **kw,
    )


def bench_short_grid(tmp_path_factory, name: str, text: str):
    """Writes the grid ``text`` as ``name``.yaml in a fresh folder and runs it through
    ``egrasp bench`` with one worker; returns (the grid file, the database)."""
    d = tmp_path_factory.mktemp(name)
    grid = d / f"{name}.yaml"
    grid.write_text(text)
    db = d / f"{name}.sqlite"
    r = egrasp("bench", "--grid", grid, "--workers", 1, "--db", db, "--quiet")
    assert r.returncode == 0, r.stderr + r.stdout
    return grid, db


def db_rows(path) -> list[dict]:
    import sqlite3

    conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    conn.row_factory = sqlite3.Row
    try:
        return [dict(r) for r in conn.execute("SELECT * FROM trials ORDER BY id")]
    finally:
        conn.close()


@pytest.fixture(scope="session")
def quick_pool_db(tmp_path_factory) -> Path:
    db = tmp_path_factory.mktemp("bench") / "quick_pool.sqlite"
    r = egrasp("bench", "--grid", QUICK, "--trials", 1, "--workers", 2, "--db", db)
    assert r.returncode == 0, r.stderr + r.stdout
    return db
