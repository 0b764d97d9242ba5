"""The results database: SQLite, one row per trial, committed as each trial
finishes (WAL journal), keyed uniquely by (grid, method, cell, index), so a
re-run of the same command resumes: finished trials are skipped, none is
written twice (a duplicate result, e.g. of a retried Ray task, is ignored).

Only the driver process writes.  If the database cannot be written (locked
by another program for longer than the busy timeout, or made read-only
mid-run), finished rows that could not be stored go to ``<db>.pending.jsonl``
beside it, and the next run imports them first: no finished trial is lost.

Tables: ``trials`` (see :data:`COLUMNS`), ``grids`` (name, fingerprint,
the grid's settings as JSON), so that a database is never mixed from two
different grids of the same name, and ``runs``/``claims`` (below).

Only our own databases are opened: the file carries ``PRAGMA application_id``
:data:`APPLICATION_ID` and ``user_version`` :data:`SCHEMA_VERSION`.  A file
without the marker is taken (and migrated) only if it is an egrasp store of
before the marker (exactly our tables, ``trials`` with our columns and
unique key); anything else is refused untouched, as is a database of a newer
schema.  A damaged file is reported as corrupt, naming it.

Several runs on one database share its trials: each run registers in
``runs`` (host, pid, a heartbeat every few seconds) and takes a trial by a
row in ``claims`` inside one write transaction (:meth:`ResultStore.claim`),
so another run skips it.  A claim lapses when its run ends, when its process
is gone (same host) or when its heartbeat is older than :data:`RUN_TTL`.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sqlite3
import threading
import time
import uuid
from pathlib import Path

from egrasp_drake.estimation.errors import EgraspError

__all__ = [
    "DatabaseError",
    "ResultStore",
    "COLUMNS",
    "code_version",
    "APPLICATION_ID",
    "SCHEMA_VERSION",
]

#: ``PRAGMA application_id`` of an egrasp results database ("egrs").
APPLICATION_ID = 0x65677273
#: ``PRAGMA user_version``: 1 = the stores of before the marker (no runs and
#: claims tables), 2 = with them, 3 = this one (the trials' ``node`` column).
SCHEMA_VERSION = 3
#: A run whose heartbeat is older than this (s) has stopped; its claims lapse.
RUN_TTL = 60.0
#: How often (s) a run refreshes its heartbeat.
HEARTBEAT_PERIOD = 5.0

#: trial columns: name -> SQL type
COLUMNS = {
    "grid": "TEXT NOT NULL",
    "method": "TEXT NOT NULL",
    "cell": "TEXT NOT NULL",
    "idx": "INTEGER NOT NULL",
    "object": "TEXT NOT NULL",
    "bin": "TEXT NOT NULL",
    "bin_min": "REAL",
    "bin_max": "REAL",
    "noise": "REAL NOT NULL",
    "placement_seed": "INTEGER NOT NULL",
    "noise_seed": "INTEGER NOT NULL",
    "outcome": "TEXT NOT NULL",
    "success": "INTEGER NOT NULL",
    "failure_stage": "TEXT NOT NULL",
    "reason": "TEXT",
    "lifted_height": "REAL",
    "distance": "REAL",
    "width": "REAL",
    "t_perception": "REAL",
    "t_estimation": "REAL",
    "t_validation": "REAL",
    "t_simulation": "REAL",
    "t_build": "REAL",
    "t_total": "REAL",
    "t_cpu": "REAL",
    "code_version": "TEXT",
    "worker": "TEXT",
    "finished_at": "REAL",
    "result_json": "TEXT",
    "trial_json": "TEXT",
    "node": "TEXT",
}
#: ``worker`` is ``HOST:PID`` of the process that ran the trial; ``node`` the
#: id of the Ray node it ran on (NULL for the process pool).

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS trials (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  {", ".join(f"{k} {t}" for k, t in COLUMNS.items())},
  UNIQUE (grid, method, cell, idx)
);
CREATE TABLE IF NOT EXISTS grids (
  name TEXT PRIMARY KEY, fingerprint TEXT NOT NULL, spec_json TEXT NOT NULL, created_at REAL
);
CREATE TABLE IF NOT EXISTS runs (
  run_id TEXT PRIMARY KEY, host TEXT NOT NULL, pid INTEGER NOT NULL, started_at REAL NOT NULL,
  heartbeat REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS claims (
  grid TEXT NOT NULL, method TEXT NOT NULL, cell TEXT NOT NULL, idx INTEGER NOT NULL,
  run_id TEXT NOT NULL, claimed_at REAL NOT NULL,
  PRIMARY KEY (grid, method, cell, idx)
);
"""
#: The tables and columns of a store of before the marker (schema 1; ``t_cpu`` and ``node`` came
#: later).
_LEGACY_TABLES = {"trials", "grids", "sqlite_sequence"}
_LEGACY_TRIAL_COLUMNS = {"id"} | set(COLUMNS) - {"t_cpu", "node"}
_GRID_COLUMNS = {"name", "fingerprint", "spec_json", "created_at"}
_KEY = ("grid", "method", "cell", "idx")


class DatabaseError(EgraspError):
    """The results database cannot be opened, read or written; the message says why and what to
    do."""


def code_version() -> str:
    """``git describe --always --dirty`` of the source tree, else the package version."""
    import subprocess

    from egrasp_drake import __version__

    root = Path(__file__).resolve().parents[3]
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=5,
        )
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
        self.run_id: str | None = None
        self._heart: tuple[threading.Thread, threading.Event] | None = None
        if readonly:
            self._open_readonly()
            return
        if self.path.parent and not self.path.parent.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)
        # (a file without write permission bits counts as read-only even for root, who could write
        # it)
        if self.path.exists() and (
            not os.access(self.path, os.W_OK) or not self.path.stat().st_mode & 0o222
        ):
            raise DatabaseError(
                f"results database {str(self.path)!r} is read-only; make it writable "
                "(chmod u+w) or pass another --db (its finished trials are untouched)"
            )
        with self._opening("cannot be opened for writing"):
            self.conn = sqlite3.connect(str(self.path), timeout=busy_timeout, isolation_level=None)
            self.conn.row_factory = sqlite3.Row
            # one write transaction: fails now, before any trial runs, if another program holds the
            # write lock; nothing is written to a file that is not ours
            self.conn.execute("BEGIN IMMEDIATE")
            self._create_or_migrate(self._schema_of_file())
            self.conn.execute("COMMIT")
            mode = self.conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if mode.lower() != "wal":
                raise sqlite3.OperationalError(f"cannot switch to WAL journal (got {mode})")
            self.conn.execute("PRAGMA synchronous=NORMAL")
        self.import_pending()

    def _open_readonly(self) -> None:
        if not self.path.exists():
            raise DatabaseError(f"results database {str(self.path)!r}: file not found")
        uri = f"file:{self.path.resolve()}?mode=ro"
        with self._opening("cannot be read"):
            self.conn = sqlite3.connect(uri, uri=True, timeout=self.busy_timeout)
            self.conn.row_factory = sqlite3.Row
            if self._schema_of_file() == 0:
                raise DatabaseError(
                    f"results database {str(self.path)!r} is empty: no trials (is it the "
                    "database egrasp bench wrote?)"
                )
            self.conn.execute("SELECT count(*) FROM trials").fetchone()

    @contextlib.contextmanager
    def _opening(self, what: str):
        """If opening fails, the connection is rolled back and closed, and a database error
        explained."""
        try:
            yield
        except BaseException as exc:
            conn = getattr(self, "conn", None)
            if conn is not None:
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                conn.close()
            if isinstance(exc, sqlite3.DatabaseError):
                raise self._explain(exc, what) from None
            raise

    def _schema_of_file(self) -> int:
        """The schema version of the open file: 0 for a new (empty) one, 1 for
        an egrasp store of before the marker, else our ``user_version``.
        Raises :class:`DatabaseError` for a database that is not ours, or is newer."""
        app_id = self.conn.execute("PRAGMA application_id").fetchone()[0]
        version = self.conn.execute("PRAGMA user_version").fetchone()[0]
        tables = {
            r[0] for r in self.conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
        }
        if app_id == APPLICATION_ID:
            if version > SCHEMA_VERSION:
                raise DatabaseError(
                    f"results database {str(self.path)!r} has schema {version}, newer than "
                    f"this egrasp's {SCHEMA_VERSION}; use the newer egrasp, or pass another --db"
                )
            return version
        if app_id == 0 and version == 0 and not tables:
            return 0
        if app_id == 0 and version == 0 and self._is_legacy_store(tables):
            return 1
        what = (
            f"application_id {app_id:#x}"
            if app_id
            else f"tables {', '.join(sorted(tables)) or 'none'}"
            + (f", user_version {version}" if version else "")
        )
        raise DatabaseError(
            f"results database {str(self.path)!r} is not an egrasp results database ({what}); "
            "it was left untouched. Pass another --db (a new file is created)"
        )

    def _is_legacy_store(self, tables: set[str]) -> bool:
        """Exactly the tables, columns and unique key an egrasp store had before the marker."""
        if not {"trials", "grids"} <= tables <= _LEGACY_TABLES:
            return False
        columns = {r[1] for r in self.conn.execute("PRAGMA table_info(trials)")}
        grid_columns = {r[1] for r in self.conn.execute("PRAGMA table_info(grids)")}
        if not (
            _LEGACY_TRIAL_COLUMNS <= columns <= _LEGACY_TRIAL_COLUMNS | set(COLUMNS)
            and grid_columns == _GRID_COLUMNS
        ):
            return False
        for index in self.conn.execute("PRAGMA index_list(trials)").fetchall():
            if index[2]:  # unique
                keyed = tuple(r[2] for r in self.conn.execute(f"PRAGMA index_info('{index[1]}')"))
                if keyed == _KEY:
                    return True
        return False

    def _create_or_migrate(self, version: int) -> None:
        """Bring the file (schema ``version``, inside the open transaction) to
        :data:`SCHEMA_VERSION`."""
        if version == SCHEMA_VERSION:
            return
        for statement in _SCHEMA.split(";")[
            :-1
        ]:  # (executescript would commit the transaction first)
            self.conn.execute(statement)  # (IF NOT EXISTS: a schema-1 store keeps its tables)
        have = {r[1] for r in self.conn.execute("PRAGMA table_info(trials)")}
        for c, t in COLUMNS.items():  # a store of an older version gains the new columns
            if c not in have:
                self.conn.execute(f"ALTER TABLE trials ADD COLUMN {c} {t.replace(' NOT NULL', '')}")
        self.conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
        self.conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    def _explain(self, exc: Exception, what: str) -> DatabaseError:
        msg = str(exc)
        other = "use another database" if self.readonly else "pass another --db"
        if "locked" in msg or "busy" in msg:
            hint = (
                f"another program holds its write lock (waited {self.busy_timeout:g} s); "
                f"stop it, or {other}"
            )
        elif "readonly" in msg or "read-only" in msg or "permission" in msg.lower():
            hint = (
                "it (or its folder, for the -wal/-shm files) is read-only; make it writable or "
                f"{other}"
            )
        elif "malformed" in msg or "corrupt" in msg:
            hint = (
                f"the database is corrupt (a damaged page); {other}, or try "
                f"`sqlite3 {self.path} .recover | sqlite3 recovered.sqlite`"
            )
        elif "not a database" in msg:
            hint = f"it is not an SQLite database; {other}"
        else:
            hint = other
        return DatabaseError(f"results database {str(self.path)!r} {what}: {msg}; {hint}")

    def _query(self, sql: str, params=()) -> list:
        """All rows of a read, with a damaged or unreadable file reported as such."""
        try:
            return self.conn.execute(sql, params).fetchall()
        except sqlite3.DatabaseError as exc:
            raise self._explain(exc, "cannot be read") from None

    def close(self) -> None:
        try:
            self.end_run()
        finally:
            self.conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- grids --------------------------------------------------------------------
    def register_grid(self, name: str, fingerprint: str, spec: dict) -> None:
        found = self._query("SELECT fingerprint FROM grids WHERE name = ?", (name,))
        if not found:
            try:
                self._write(
                    "INSERT OR IGNORE INTO grids VALUES (?, ?, ?, ?)",
                    (name, fingerprint, json.dumps(spec, sort_keys=True), time.time()),
                )
            except sqlite3.DatabaseError as exc:
                raise self._explain(exc, "cannot be written") from None
        elif found[0][0] != fingerprint:
            raise DatabaseError(
                f"results database {str(self.path)!r} already holds grid {name!r} with different "
                f"settings (fingerprint {found[0][0]}, this grid {fingerprint}): its rows would "
                "not be comparable. Pass another --db, or give the changed grid another name"
            )

    def grid_spec(self, name: str) -> dict | None:
        found = self._query("SELECT spec_json FROM grids WHERE name = ?", (name,))
        return json.loads(found[0][0]) if found else None

    # -- trials -------------------------------------------------------------------
    def done_keys(self, grid: str) -> set[tuple[str, str, int]]:
        """(method, cell, index) of every stored trial of ``grid``."""
        rows = self._query("SELECT method, cell, idx FROM trials WHERE grid = ?", (grid,))
        return {(r[0], r[1], r[2]) for r in rows}

    def add(self, row: dict) -> bool:
        """Insert one trial row and commit; False if that trial was already stored.

        On a write failure the row is appended to the pending file and
        :class:`DatabaseError` is raised."""
        cols = list(COLUMNS)
        sql = (
            f"INSERT OR IGNORE INTO trials ({', '.join(cols)}) "
            f"VALUES ({', '.join('?' * len(cols))})"
        )
        try:
            cur = self._write(sql, tuple(row.get(c) for c in cols))
        except sqlite3.DatabaseError as exc:
            self._save_pending([row])
            raise DatabaseError(
                f"{self._explain(exc, 'cannot be written')}. The finished trial was saved to "
                f"{str(self.pending_path)!r}; the next run imports it"
            ) from None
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
        """Store the rows of a previous run's pending file, then remove it; returns how many were
        new."""
        if not self.pending_path.exists():
            return 0
        rows = [
            json.loads(line) for line in self.pending_path.read_text().splitlines() if line.strip()
        ]
        cols = list(COLUMNS)
        sql = (
            f"INSERT OR IGNORE INTO trials ({', '.join(cols)}) "
            f"VALUES ({', '.join('?' * len(cols))})"
        )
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
        return [dict(r) for r in self._query(sql, (grid,) if grid else ())]

    def row(self, trial_id: str) -> dict:
        """A trial by its row id (``17``) or by ``method/object/bin/noise/index``
        (``adaptive/can/d2/10mm/3``), optionally prefixed ``grid:``."""
        grid = None
        text = str(trial_id)
        if ":" in text:
            grid, text = text.split(":", 1)
        if text.isdigit():
            r = next(iter(self._query("SELECT * FROM trials WHERE id = ?", (int(text),))), None)
        else:
            parts = text.split("/")
            if len(parts) != 5 or not parts[4].isdigit():
                raise DatabaseError(
                    f"trial id {trial_id!r}: expected a row id (an integer) or "
                    "METHOD/OBJECT/BIN/NOISE/INDEX such as adaptive/can/d2/10mm/3"
                )
            sql = "SELECT * FROM trials WHERE method = ? AND cell = ? AND idx = ?"
            params = [parts[0], "/".join(parts[1:4]), int(parts[4])]
            if grid:
                sql += " AND grid = ?"
                params.append(grid)
            found = self._query(sql, params)
            if len(found) > 1:
                raise DatabaseError(
                    f"trial id {trial_id!r} is in several grids "
                    f"({', '.join(x['grid'] for x in found)}); "
                    "prefix it with GRID:"
                )
            r = found[0] if found else None
        if r is None:
            raise DatabaseError(f"results database {str(self.path)!r} has no trial {trial_id!r}")
        return dict(r)

    def count(self, grid: str | None = None) -> int:
        sql = "SELECT count(*) FROM trials" + (" WHERE grid = ?" if grid else "")
        return self._query(sql, (grid,) if grid else ())[0][0]

    def successes(self, grid: str, methods: list[str]) -> int:
        q = ", ".join("?" * len(methods))
        sql = f"SELECT count(*) FROM trials WHERE grid = ? AND success = 1 AND method IN ({q})"
        return self._query(sql, (grid, *methods))[0][0]

    # -- runs and claims (several runs on one database share its trials) ----------------
    def start_run(self) -> list[dict]:
        """Register this process as a run (a thread refreshes its heartbeat
        every :data:`HEARTBEAT_PERIOD` s until :meth:`end_run`); returns the
        other live runs (host, pid, started_at), after dropping lapsed runs and claims."""
        now = time.time()
        self.run_id = f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
        with self._transaction("cannot register the run"):
            runs = self.conn.execute("SELECT * FROM runs").fetchall()
            dead = [r["run_id"] for r in runs if not self._alive(r, now)]
            self.conn.executemany("DELETE FROM runs WHERE run_id = ?", [(d,) for d in dead])
            self.conn.execute("DELETE FROM claims WHERE run_id NOT IN (SELECT run_id FROM runs)")
            self.conn.execute(
                "INSERT INTO runs VALUES (?, ?, ?, ?, ?)",
                (self.run_id, socket.gethostname(), os.getpid(), now, now),
            )
        stop = threading.Event()
        beat = threading.Thread(
            target=self._beat_until, args=(stop,), daemon=True, name="egrasp-run-heartbeat"
        )
        beat.start()
        self._heart = (beat, stop)
        return [dict(r) for r in runs if r["run_id"] not in dead]

    def _beat_until(self, stop: threading.Event) -> None:
        # its own connection: a connection belongs to the thread that made it
        conn = sqlite3.connect(str(self.path), timeout=self.busy_timeout, isolation_level=None)
        try:
            while not stop.wait(HEARTBEAT_PERIOD):
                try:
                    conn.execute(
                        "UPDATE runs SET heartbeat = ? WHERE run_id = ?", (time.time(), self.run_id)
                    )
                except sqlite3.DatabaseError:
                    # (locked for longer than the busy timeout: the next beat, or the claims lapse)
                    pass
        finally:
            conn.close()

    def claim(self, grid: str, method: str, cell: str, idx: int) -> bool:
        """Take one trial for this run: False if it is stored, or taken by another live run."""
        key = (grid, method, cell, idx)
        where = "grid = ? AND method = ? AND cell = ? AND idx = ?"
        with self._transaction("cannot be written"):
            if self.conn.execute(f"SELECT 1 FROM trials WHERE {where}", key).fetchone():
                return False
            holder = self.conn.execute(
                f"SELECT runs.* FROM claims JOIN runs USING (run_id) WHERE "
                f"{where.replace('grid', 'claims.grid')}",
                key,
            ).fetchone()
            if (
                holder is not None
                and holder["run_id"] != self.run_id
                and self._alive(holder, time.time())
            ):
                return False
            self.conn.execute(
                "INSERT OR REPLACE INTO claims VALUES (?, ?, ?, ?, ?, ?)",
                (*key, self.run_id, time.time()),
            )
        return True

    def end_run(self) -> None:
        """Drop this run and its claims (its unfinished trials are free again)."""
        if self._heart is not None:
            beat, stop = self._heart
            stop.set()
            beat.join()
            self._heart = None
        if self.run_id is None:
            return
        run_id, self.run_id = self.run_id, None
        with self._transaction("cannot be written"):
            self.conn.execute("DELETE FROM claims WHERE run_id = ?", (run_id,))
            self.conn.execute("DELETE FROM runs WHERE run_id = ?", (run_id,))

    @staticmethod
    def _alive(run, now: float) -> bool:
        if now - run["heartbeat"] > RUN_TTL:
            return False
        if run["host"] == socket.gethostname():  # (kill -9 leaves a run row: is its process there?)
            try:
                os.kill(run["pid"], 0)
            except ProcessLookupError:
                return False
            except PermissionError:
                pass
        return True

    @contextlib.contextmanager
    def _transaction(self, what: str):
        """One write transaction; a database error is explained (and rolled back)."""
        try:
            self.conn.execute("BEGIN IMMEDIATE")
            yield
            self.conn.execute("COMMIT")
        except BaseException as exc:
            if self.conn.in_transaction:
                self.conn.execute("ROLLBACK")
            if isinstance(exc, sqlite3.DatabaseError):
                raise self._explain(exc, what) from None
            raise
