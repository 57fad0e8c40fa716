"""The results store of a Monte Carlo study: one SQLite file, ``results.sqlite``, a row per run.

The study's parent is the only writer. The store runs in WAL journal mode, so a reader (a progress
monitor, a notebook) holding a read transaction never blocks a commit, and every connection waits
up to ``BUSY_TIMEOUT_S`` for a lock before giving up. Whatever goes wrong with the file itself (a
lock held past that, a read-only file, a full disk, another program's tables) is a ``StoreError``:
one line naming the file, after which the rows already committed are intact and the run whose row
could not be written is simply missing, so ``--resume`` runs it again.

Paths are opened as paths (``?``, ``#``, ``%``, spaces and non-ASCII are ordinary characters);
the read-only check opens a ``file:`` URI built with ``Path.as_uri``, which percent-encodes them.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
from pathlib import Path

from exo_drake.simulation import strict_json_value

BUSY_TIMEOUT_S = 30.0
"""How long a connection waits for another one's lock before the study stops (a writer's lock;
readers never hold one that matters in WAL mode)."""

COLUMNS = {
    "study": ("key", "value"),
    "runs": ("run_index", "seed", "fault_kind", "params", "fault", "metrics", "status", "error",
             "wall_time_s"),
}
SCHEMA = """
CREATE TABLE IF NOT EXISTS study (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    run_index INTEGER PRIMARY KEY, seed INTEGER NOT NULL, fault_kind TEXT NOT NULL,
    params TEXT NOT NULL, fault TEXT NOT NULL, metrics TEXT, status TEXT NOT NULL,
    error TEXT NOT NULL, wall_time_s REAL NOT NULL);
"""
LEGACY_LOST = "worker died: %"
"""Rows older versions stored as ``failed`` for runs lost to a dead worker (they never ran):
``open_store`` drops them on ``--resume`` so that they run again."""


class StoreError(RuntimeError):
    """The results store cannot be read or written; the message is one line naming the file."""


@contextlib.contextmanager
def store_errors(db_path: Path, doing: str):
    """Turns any ``sqlite3.Error`` or ``OSError`` raised inside into a one-line ``StoreError``
    saying what was being done to ``db_path``."""
    try:
        yield
    except (sqlite3.Error, OSError) as err:
        reason = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise StoreError(f"{db_path}: cannot {doing} ({reason})") from None


def _connect(target: str | Path, uri: bool = False) -> sqlite3.Connection:
    return sqlite3.connect(target, uri=uri, timeout=BUSY_TIMEOUT_S)


def check_store(db_path: Path) -> None:
    """Raises ValueError (one line, naming the file) unless ``db_path`` is absent or a readable
    results store (both tables, with their columns); the file is opened read-only and left
    untouched."""
    if not db_path.exists():
        return
    problem = None
    if db_path.stat().st_size == 0:
        problem = "the file is empty"
    else:
        try:
            con = _connect(f"{db_path.resolve().as_uri()}?mode=ro", uri=True)
            try:
                problem = _schema_problem(con)
            finally:
                con.close()
        except sqlite3.DatabaseError as err:
            problem = str(err)
    if problem:
        raise ValueError(f"{db_path} is not a readable results store ({problem}); it was left "
                         f"untouched: move it away or choose another --out")


def _schema_problem(con: sqlite3.Connection) -> str | None:
    """Why the open database is not a results store, or None when it is one (or empty)."""
    check = con.execute("PRAGMA quick_check").fetchone()[0]
    if check != "ok":
        return f"integrity check: {check}"
    tables = {n for (n,) in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    if not tables:
        return None
    if tables != set(COLUMNS):
        return f"it holds tables {sorted(tables)}, not a study's {sorted(COLUMNS)}"
    for table, expected in COLUMNS.items():
        columns = tuple(row[1] for row in con.execute(f"PRAGMA table_info({table})"))
        if columns != expected:
            return f"its table {table!r} has columns {list(columns)}, not a study's"
    return None


def open_store(db_path: Path, identity: dict, resume: bool) -> sqlite3.Connection:
    """The study's store (already ``check_store``d), in WAL mode, its identity checked; on
    ``resume`` the legacy rows of lost runs (``LEGACY_LOST``) are dropped to run again."""
    with store_errors(db_path, "open the results store"):
        con = _connect(db_path)
        try:
            con.execute("PRAGMA journal_mode=WAL")
            con.executescript(SCHEMA)
            stored = dict(con.execute("SELECT key, value FROM study").fetchall())
            if stored:
                if not resume:
                    raise ValueError(f"{db_path} already holds a study; pass --resume to finish "
                                     f"it or choose another --out")
                mismatch = [k for k, v in identity.items() if stored.get(k) != v]
                if mismatch:
                    raise ValueError(f"--resume: {db_path} was started with different "
                                     f"{mismatch}")
            con.executemany("INSERT OR IGNORE INTO study VALUES (?, ?)", identity.items())
            con.execute("DELETE FROM runs WHERE status = 'failed' AND error LIKE ?",
                        (LEGACY_LOST,))
            con.commit()
        except BaseException:
            con.close()
            raise
    return con


def insert_row(con: sqlite3.Connection, db_path: Path, row: dict) -> None:
    """Commits one run's row; a row the store cannot take is a ``StoreError``."""
    with store_errors(db_path, f"write run {row['run_index']} to the results store"):
        con.execute("INSERT OR IGNORE INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", (
            row["run_index"], row["seed"], row["fault"].get("kind", "none"),
            json.dumps(row["params"], sort_keys=True), json.dumps(row["fault"], sort_keys=True),
            json.dumps(strict_json_value(row["metrics"]), allow_nan=False)
            if row["metrics"] is not None else None, row["status"],
            row["error"], row["wall_time_s"]))
        con.commit()


def status_counts(con: sqlite3.Connection, db_path: Path) -> dict:
    """Stored rows by status, e.g. ``{"ok": 5, "failed": 1}``."""
    with store_errors(db_path, "read the results store"):
        return dict(con.execute("SELECT status, COUNT(*) FROM runs GROUP BY status"))


def stored_indices(con: sqlite3.Connection, db_path: Path) -> set:
    """Run indices that already have a row."""
    with store_errors(db_path, "read the results store"):
        return {r for (r,) in con.execute("SELECT run_index FROM runs")}


def read_rows(db_path: str | Path) -> list[dict]:
    """All rows of a study, ordered by run index, with JSON columns decoded (``sqlite3`` errors
    pass through: wrap the call in ``store_errors`` for a one-line message)."""
    con = _connect(db_path)
    try:
        con.row_factory = sqlite3.Row
        rows = []
        for r in con.execute("SELECT * FROM runs ORDER BY run_index"):
            d = dict(r)
            for k in ("params", "fault", "metrics"):
                d[k] = json.loads(d[k]) if d[k] is not None else None
            rows.append(d)
    finally:
        con.close()
    return rows
