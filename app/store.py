"""The result store: test-sequence runs and their results in SQLite (standard library sqlite3).

One file in the data directory (`runs.sqlite3`), in WAL mode so readers never wait on the
writer. A run is one row: its id, sequence, mode, status, progress, current step, parameters,
timestamps, error and, once done, its result JSON. A finished run is written in one
transaction (status, finish time, error and result together), so a crash leaves either the
running row or the complete one, never half a result. Opening the store marks any run still
'running' or 'queued' as 'interrupted': whatever ran it died with the previous process.

Thread-safe: one connection, used under a lock (the writes are small and rare).
"""

from __future__ import annotations

import json
import sqlite3
import threading
import uuid
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, Field

from .sequences.base import series_csv

RunStatus = Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
RunMode = Literal["live", "offline"]
FINAL_STATUSES = ("done", "failed", "cancelled", "interrupted")
DB_NAME = "runs.sqlite3"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    sequence TEXT NOT NULL,
    mode TEXT NOT NULL,
    status TEXT NOT NULL,
    progress REAL NOT NULL DEFAULT 0,
    step TEXT NOT NULL DEFAULT '',
    params TEXT NOT NULL,
    seed INTEGER,
    created_at TEXT NOT NULL,
    started_at TEXT,
    finished_at TEXT,
    error TEXT,
    result TEXT
)
"""
_COLUMNS = "id, sequence, mode, status, progress, step, params, seed, created_at, started_at, finished_at, error"


def utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class Run(BaseModel):
    """A run of a test sequence, as the API shows it."""

    id: str
    sequence: str
    mode: RunMode
    status: RunStatus
    progress: float = Field(description="Fraction done, 0-1")
    step: str = Field(description="What the run is doing now, in words")
    params: dict[str, Any]
    seed: int | None = Field(None, description="Seed of the simulated lab (offline runs)")
    created_at: str = Field(description="UTC, ISO 8601")
    started_at: str | None = None
    finished_at: str | None = None
    error: str | None = None


class RunStore:
    """Runs and results in one SQLite file."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=10.0)
        with self._lock:
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.execute(_SCHEMA)
            self.interrupted_on_open = self._mark_interrupted()

    @classmethod
    def in_data_dir(cls, data_dir: str | Path) -> "RunStore":
        return cls(Path(data_dir) / DB_NAME)

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def _mark_interrupted(self) -> int:
        cur = self._db.execute(
            "UPDATE runs SET status='interrupted', finished_at=?, "
            "error=COALESCE(error, 'the server stopped while this run was ' || status) "
            "WHERE status IN ('running', 'queued')", (utc_now(),))
        return cur.rowcount

    # -- writes ---------------------------------------------------------------------------------
    def create(self, sequence: str, mode: RunMode, params: dict, seed: int | None = None,
               status: RunStatus = "queued") -> Run:
        run = Run(id=uuid.uuid4().hex[:12], sequence=sequence, mode=mode, status=status, progress=0.0,
                  step="queued" if status == "queued" else "", params=params, seed=seed, created_at=utc_now())
        with self._lock:
            self._db.execute(
                f"INSERT INTO runs ({_COLUMNS}) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (run.id, run.sequence, run.mode, run.status, run.progress, run.step, json.dumps(run.params),
                 run.seed, run.created_at, None, None, None))
        return run

    def mark_running(self, run_id: str) -> None:
        with self._lock:
            self._db.execute("UPDATE runs SET status='running', started_at=?, step='starting' "
                             "WHERE id=? AND status='queued'", (utc_now(), run_id))

    def update_progress(self, run_id: str, progress: float, step: str) -> None:
        with self._lock:
            self._db.execute("UPDATE runs SET progress=?, step=? WHERE id=? AND status='running'",
                             (float(progress), step, run_id))

    def finish(self, run_id: str, status: RunStatus, error: str | None = None, result: dict | None = None) -> None:
        """Write the end of a run, result included, in one transaction."""
        if status not in FINAL_STATUSES:
            raise ValueError(f"status: {status!r} is not a final status")
        payload = json.dumps(result, allow_nan=False) if result is not None else None
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                self._db.execute(
                    "UPDATE runs SET status=?, error=?, result=?, finished_at=?, "
                    "progress=CASE WHEN ?='done' THEN 1.0 ELSE progress END, "
                    "step=CASE WHEN ?='done' THEN 'done' ELSE step END "
                    "WHERE id=? AND status IN ('queued', 'running')",
                    (status, error, payload, utc_now(), status, status, run_id))
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise

    # -- reads ----------------------------------------------------------------------------------
    @staticmethod
    def _run(row) -> Run:
        (rid, sequence, mode, status, progress, step, params, seed, created, started, finished, error) = row
        return Run(id=rid, sequence=sequence, mode=mode, status=status, progress=progress, step=step,
                   params=json.loads(params), seed=seed, created_at=created, started_at=started,
                   finished_at=finished, error=error)

    def get(self, run_id: str) -> Run | None:
        with self._lock:
            row = self._db.execute(f"SELECT {_COLUMNS} FROM runs WHERE id=?", (run_id,)).fetchone()
        return self._run(row) if row else None

    def list(self, limit: int = 200) -> list[Run]:
        """Runs, newest first."""
        with self._lock:
            rows = self._db.execute(f"SELECT {_COLUMNS} FROM runs ORDER BY seq DESC LIMIT ?", (limit,)).fetchall()
        return [self._run(r) for r in rows]

    def result(self, run_id: str) -> dict | None:
        """The result JSON of a finished run (None if the run has none)."""
        with self._lock:
            row = self._db.execute("SELECT result FROM runs WHERE id=?", (run_id,)).fetchone()
        return json.loads(row[0]) if row and row[0] is not None else None

    def csv(self, run_id: str) -> str | None:
        """The result's series as CSV, one column per series (None if the run has no result)."""
        result = self.result(run_id)
        return series_csv(result.get("series", {})) if result is not None else None


__all__ = ["Run", "RunStore", "RunStatus", "RunMode", "FINAL_STATUSES", "utc_now", "DB_NAME"]
