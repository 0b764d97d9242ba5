"""The results database: SQLite, one row per trial, committed as each trial
finishes (WAL journal), keyed uniquely by (grid, method, cell, index), so a
re-run of the same command resumes: finished trials are skipped, none is
written twice (a duplicate result, e.g. of a retried Ray task, is ignored).

Only the driver process writes.  If the database cannot be written (locked
by another program for longer than the busy timeout, or made read-only
mid-run), finished rows that could not be stored go to ``<db>.pending.jsonl``
beside it, and the next run imports them first: no finished trial is lost.

Tables: ``trials`` (see :data:`COLUMNS`) and ``grids`` (name, fingerprint,
the grid's settings as JSON), so that a database is never mixed from two
different grids of the same name.
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
from pathlib import Path

from ...estimation.errors import EgraspError

__all__ = ["DatabaseError", "ResultStore", "COLUMNS", "code_version"]

#: trial columns: name -> SQL type
COLUMNS = {
    "grid": "TEXT NOT NULL", "method": "TEXT NOT NULL", "cell": "TEXT NOT NULL", "idx": "INTEGER NOT NULL",
    "object": "TEXT NOT NULL", "bin": "TEXT NOT NULL", "bin_min": "REAL", "bin_max": "REAL",
    "noise": "REAL NOT NULL", "placement_seed": "INTEGER NOT NULL", "noise_seed": "INTEGER NOT NULL",
    "outcome": "TEXT NOT NULL", "success": "INTEGER NOT NULL", "failure_stage": "TEXT NOT NULL",
    "reason": "TEXT", "lifted_height": "REAL", "distance": "REAL", "width": "REAL",
    "t_perception": "REAL", "t_estimation": "REAL", "t_validation": "REAL", "t_simulation": "REAL",
    "t_build": "REAL", "t_total": "REAL", "t_cpu": "REAL", "code_version": "TEXT", "worker": "TEXT",
    "finished_at": "REAL", "result_json": "TEXT", "trial_json": "TEXT",
}

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS trials (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  {', '.join(f'{k} {t}' for k, t in COLUMNS.items())},
  UNIQUE (grid, method, cell, idx)
);
CREATE TABLE IF NOT EXISTS grids (
  name TEXT PRIMARY KEY, fingerprint TEXT NOT NULL, spec_json TEXT NOT NULL, created_at REAL
);
"""


class DatabaseError(EgraspError):
    """The results database cannot be opened, read or written; the message says why and what to do."""


def code_version() -> str:
    """``git describe --always --dirty`` of the source tree, else the package version."""
    import subprocess

    from ... import __version__

    root = Path(__file__).resolve().parents[3]
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--tags"], cwd=root, capture_output=True,
                             text=True, timeout=5)
        if out.returncode == 0 and out.stdout.strip():
            return f"{__version__}+{out.stdout.strip()}"
    except (OSError, subprocess.SubprocessError):
        pass
    return __version__


class ResultStore:
    """The results database at ``path`` (created if missing, unless ``readonly``)."""

    def __init__(self, path: str | Path, readonly: bool = False, busy_timeout: float = 10.0):
        self.path = Path(path)
        self.pending_path = self.path.with_name(self.path.name + ".pending.jsonl")
        self.readonly = readonly
        self.busy_timeout = busy_timeout
        if readonly:
            if not self.path.exists():
                raise DatabaseError(f"results database {str(self.path)!r}: file not found")
            uri = f"file:{self.path.resolve()}?mode=ro"
            try:
                self.conn = sqlite3.connect(uri, uri=True, timeout=busy_timeout)
                self.conn.execute("SELECT count(*) FROM trials").fetchone()
            except sqlite3.DatabaseError as exc:
                raise DatabaseError(f"results database {str(self.path)!r} cannot be read: {exc} "
                                    "(is it an egrasp bench database?)") from None
            self.conn.row_factory = sqlite3.Row
            return
        if self.path.parent and not self.path.parent.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)
        # (a file without write permission bits counts as read-only even for root, who could write it)
        if self.path.exists() and (not os.access(self.path, os.W_OK) or not self.path.stat().st_mode & 0o222):
            raise DatabaseError(f"results database {str(self.path)!r} is read-only; make it writable "
                                "(chmod u+w) or pass another --db (its finished trials are untouched)")
        try:
            self.conn = sqlite3.connect(str(self.path), timeout=busy_timeout, isolation_level=None)
            self.conn.row_factory = sqlite3.Row
            mode = self.conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if mode.lower() != "wal":
                raise sqlite3.OperationalError(f"cannot switch to WAL journal (got {mode})")
            self.conn.execute("PRAGMA synchronous=NORMAL")
            self.conn.executescript(_SCHEMA)
            have = {r[1] for r in self.conn.execute("PRAGMA table_info(trials)")}
            for c, t in COLUMNS.items():   # a database of an older version gains the new columns
                if c not in have:
                    self.conn.execute(f"ALTER TABLE trials ADD COLUMN {c} {t.replace(' NOT NULL', '')}")
            # fail now, before any trial runs, if another program holds the write lock
            self.conn.execute("BEGIN IMMEDIATE")
            self.conn.execute("COMMIT")
        except sqlite3.DatabaseError as exc:
            raise self._explain(exc, "cannot be opened for writing") from None
        self.import_pending()

    def _explain(self, exc: Exception, what: str) -> DatabaseError:
        msg = str(exc)
        if "locked" in msg or "busy" in msg:
            hint = (f"another program holds its write lock (waited {self.busy_timeout:g} s); "
                    "stop it, or pass another --db")
        elif "readonly" in msg or "read-only" in msg or "permission" in msg.lower():
            hint = "it (or its folder, for the -wal/-shm files) is read-only; make it writable or pass another --db"
        elif "not a database" in msg or "malformed" in msg:
            hint = "it is not an SQLite database (or is damaged); pass another --db"
        else:
            hint = "pass another --db"
        return DatabaseError(f"results database {str(self.path)!r} {what}: {msg}; {hint}")

    def close(self) -> None:
        self.conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- grids --------------------------------------------------------------------
    def register_grid(self, name: str, fingerprint: str, spec: dict) -> None:
        row = self.conn.execute("SELECT fingerprint FROM grids WHERE name = ?", (name,)).fetchone()
        if row is None:
            self._write("INSERT OR IGNORE INTO grids VALUES (?, ?, ?, ?)",
                        (name, fingerprint, json.dumps(spec, sort_keys=True), time.time()))
        elif row[0] != fingerprint:
            raise DatabaseError(
                f"results database {str(self.path)!r} already holds grid {name!r} with different settings "
                f"(fingerprint {row[0]}, this grid {fingerprint}): its rows would not be comparable. "
                "Pass another --db, or give the changed grid another name")

    def grid_spec(self, name: str) -> dict | None:
        row = self.conn.execute("SELECT spec_json FROM grids WHERE name = ?", (name,)).fetchone()
        return None if row is None else json.loads(row[0])

    # -- trials -------------------------------------------------------------------
    def done_keys(self, grid: str) -> set[tuple[str, str, int]]:
        """(method, cell, index) of every stored trial of ``grid``."""
        rows = self.conn.execute("SELECT method, cell, idx FROM trials WHERE grid = ?", (grid,))
        return {(r[0], r[1], r[2]) for r in rows}

    def add(self, row: dict) -> bool:
        """Insert one trial row and commit; False if that trial was already stored.

        On a write failure the row is appended to the pending file and
        :class:`DatabaseError` is raised."""
        cols = list(COLUMNS)
        sql = f"INSERT OR IGNORE INTO trials ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})"
        try:
            cur = self._write(sql, tuple(row.get(c) for c in cols))
        except sqlite3.DatabaseError as exc:
            self._save_pending([row])
            raise DatabaseError(
                f"{self._explain(exc, 'cannot be written')}. The finished trial was saved to "
                f"{str(self.pending_path)!r}; the next run imports it") from None
        return cur.rowcount == 1

    def _write(self, sql, params):
        # autocommit mode: each statement is its own transaction, committed on return
        return self.conn.execute(sql, params)

    def _save_pending(self, rows: list[dict]) -> None:
        with open(self.pending_path, "a") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def save_pending(self, rows: list[dict]) -> None:
        """Rows finished but not stored (e.g. after a write failure) go to the pending file."""
        if rows:
            self._save_pending(rows)

    def import_pending(self) -> int:
        """Store the rows of a previous run's pending file, then remove it; returns how many were new."""
        if not self.pending_path.exists():
            return 0
        rows = [json.loads(line) for line in self.pending_path.read_text().splitlines() if line.strip()]
        cols = list(COLUMNS)
        sql = f"INSERT OR IGNORE INTO trials ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})"
        try:
            self.conn.execute("BEGIN IMMEDIATE")
            n = sum(self.conn.execute(sql, tuple(r.get(c) for c in cols)).rowcount for r in rows)
            self.conn.execute("COMMIT")
        except sqlite3.DatabaseError as exc:
            if self.conn.in_transaction:
                self.conn.execute("ROLLBACK")
            raise self._explain(exc, "cannot take the pending trials") from None
        self.pending_path.unlink()
        return n

    def rows(self, grid: str | None = None) -> list[dict]:
        sql = "SELECT * FROM trials" + (" WHERE grid = ?" if grid else "") + " ORDER BY id"
        try:
            return [dict(r) for r in self.conn.execute(sql, (grid,) if grid else ())]
        except sqlite3.DatabaseError as exc:
            raise self._explain(exc, "cannot be read") from None

    def row(self, trial_id: str) -> dict:
        """A trial by its row id (``17``) or by ``method/object/bin/noise/index``
        (``adaptive/can/d2/10mm/3``), optionally prefixed ``grid:``."""
        grid = None
        text = str(trial_id)
        if ":" in text:
            grid, text = text.split(":", 1)
        if text.isdigit():
            r = self.conn.execute("SELECT * FROM trials WHERE id = ?", (int(text),)).fetchone()
        else:
            parts = text.split("/")
            if len(parts) != 5 or not parts[4].isdigit():
                raise DatabaseError(f"trial id {trial_id!r}: expected a row id (an integer) or "
                                    "METHOD/OBJECT/BIN/NOISE/INDEX such as adaptive/can/d2/10mm/3")
            sql = "SELECT * FROM trials WHERE method = ? AND cell = ? AND idx = ?"
            params = [parts[0], "/".join(parts[1:4]), int(parts[4])]
            if grid:
                sql += " AND grid = ?"
                params.append(grid)
            found = self.conn.execute(sql, params).fetchall()
            if len(found) > 1:
                raise DatabaseError(f"trial id {trial_id!r} is in several grids "
                                    f"({', '.join(x['grid'] for x in found)}); "
                                    "prefix it with GRID:")
            r = found[0] if found else None
        if r is None:
            raise DatabaseError(f"results database {str(self.path)!r} has no trial {trial_id!r}")
        return dict(r)

    def count(self, grid: str | None = None) -> int:
        sql = "SELECT count(*) FROM trials" + (" WHERE grid = ?" if grid else "")
        return self.conn.execute(sql, (grid,) if grid else ()).fetchone()[0]

    def successes(self, grid: str, methods: list[str]) -> int:
        q = ", ".join("?" * len(methods))
        sql = f"SELECT count(*) FROM trials WHERE grid = ? AND success = 1 AND method IN ({q})"
        return self.conn.execute(sql, (grid, *methods)).fetchone()[0]
