"""Who may move the arm: operator token, one controlling client at a time, and an audit log.

Pure Python, no FastAPI: the API's dependencies call into these. Nothing here is touched by
the control thread.

- OperatorAuth: the Jupyter way. A bearer token from WINGBOX_TOKEN or generated at start; every
  request that can move the arm, change a setting, reset an e-stop or start a run must carry
  it. Compared in constant time. Stop and e-stop never need it.
- Mastership (ABB Robot Web Services' word): one client holds control; others get a conflict
  naming the holder. Released explicitly, when the holder has been quiet for `timeout_s`, or
  taken over explicitly. A motion command while nobody holds control takes it implicitly, so
  simple scripts work unchanged. Clients are told apart by X-Client-Id (none: "anonymous").
- AuditLog: every motion and settings command, accepted or refused, in the SQLite store.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import secrets
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path

ANONYMOUS = "anonymous"
MAX_CLIENT_ID_LENGTH = 64


def is_loopback(host: str) -> bool:
    if host in ("localhost", "localhost.localdomain"):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class UnsafeBinding(ValueError):
    """Refusal to serve without auth on an address other machines can reach."""


def check_bind_policy(host: str, auth_enabled: bool, allow_remote_no_auth: bool) -> None:
    """--no-auth is for loopback only, unless --allow-remote-no-auth says otherwise."""
    if not auth_enabled and not is_loopback(host) and not allow_remote_no_auth:
        raise UnsafeBinding(
            f"refusing to serve on {host} without operator auth: anyone on the network could move "
            "the arm. Drop --no-auth, bind to 127.0.0.1, or add --allow-remote-no-auth if you "
            "really mean it.")


class OperatorAuth:
    """Bearer-token check for commands that move the arm or change its settings."""

    def __init__(self, token: str | None = None, enabled: bool = True):
        self.enabled = enabled
        self.token = (token or secrets.token_urlsafe(24)) if enabled else None
        self._token_bytes = self.token.encode() if self.token else b""

    def verify(self, authorization: str | None) -> bool:
        """True if auth is off or the header is `Bearer <token>` with the right token."""
        if not self.enabled:
            return True
        if not authorization:
            return False
        scheme, _, value = authorization.partition(" ")
        if scheme.lower() != "bearer":
            return False
        return hmac.compare_digest(value.strip().encode(), self._token_bytes)

    def console_url(self, base: str) -> str:
        return f"{base}/?token={self.token}" if self.enabled else f"{base}/"


def clean_client_id(raw: str | None) -> str:
    """The X-Client-Id header as a safe, bounded label (anonymous when absent)."""
    if not raw:
        return ANONYMOUS
    kept = "".join(c for c in raw.strip() if c.isalnum() or c in "-_.:@")
    return kept[:MAX_CLIENT_ID_LENGTH] or ANONYMOUS


@dataclass(frozen=True)
class Holder:
    client_id: str
    since_unix: float
    last_seen_unix: float


class MastershipConflict(Exception):
    def __init__(self, holder: Holder, quiet_s: float, timeout_s: float):
        self.holder = holder
        super().__init__(
            f"control is held by client {holder.client_id!r} (active {quiet_s:.1f} s ago; released "
            f"after {timeout_s:g} s of quiet). Wait, ask them to release it, or take over with "
            "POST /api/control/takeover.")


class Mastership:
    """One controlling client at a time. Thread-safe; called from request handlers only."""

    def __init__(self, timeout_s: float = 30.0, clock=time.time):
        self.timeout_s = timeout_s
        self._clock = clock
        self._lock = threading.Lock()
        self._holder: Holder | None = None

    def _current(self, now: float) -> Holder | None:
        h = self._holder
        if h is not None and now - h.last_seen_unix > self.timeout_s:
            self._holder = h = None
        return h

    def holder(self) -> Holder | None:
        with self._lock:
            return self._current(self._clock())

    def require(self, client_id: str) -> bool:
        """Let `client_id` command the arm, taking control implicitly if nobody holds it.

        Returns True if control was taken just now; raises MastershipConflict otherwise.
        """
        now = self._clock()
        with self._lock:
            h = self._current(now)
            if h is None:
                self._holder = Holder(client_id, now, now)
                return True
            if h.client_id != client_id:
                raise MastershipConflict(h, now - h.last_seen_unix, self.timeout_s)
            self._holder = Holder(h.client_id, h.since_unix, now)
            return False

    def acquire(self, client_id: str) -> Holder:
        self.require(client_id)
        return self.holder()

    def release(self, client_id: str) -> bool:
        """Give control back; False if `client_id` did not hold it."""
        with self._lock:
            h = self._current(self._clock())
            if h is None or h.client_id != client_id:
                return False
            self._holder = None
            return True

    def takeover(self, client_id: str) -> Holder | None:
        """Take control whoever holds it; returns the previous holder (for the audit log)."""
        now = self._clock()
        with self._lock:
            previous = self._current(now)
            self._holder = Holder(client_id, now, now)
            return previous


class AuditLog:
    """Motion and settings commands, who sent them and whether they were accepted."""

    def __init__(self, path: str | Path):
        self.path = str(path)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.execute(
            "CREATE TABLE IF NOT EXISTS audit (id INTEGER PRIMARY KEY AUTOINCREMENT, t_unix REAL NOT NULL, "
            "client_id TEXT NOT NULL, remote TEXT, action TEXT NOT NULL, detail TEXT, "
            "accepted INTEGER NOT NULL, reason TEXT)")

    def record(self, client_id: str, action: str, detail: dict | None, accepted: bool,
               reason: str | None = None, remote: str | None = None) -> int:
        with self._lock:
            cur = self._db.execute(
                "INSERT INTO audit (t_unix, client_id, remote, action, detail, accepted, reason) "
                "VALUES (?, ?, ?, ?, ?, ?, ?)",
                (time.time(), client_id, remote, action, json.dumps(detail, allow_nan=False, default=str),
                 int(accepted), reason))
            return int(cur.lastrowid)

    def entries(self, limit: int = 100, before_id: int | None = None) -> list[dict]:
        """Newest first."""
        sql = "SELECT id, t_unix, client_id, remote, action, detail, accepted, reason FROM audit"
        args: tuple = ()
        if before_id is not None:
            sql += " WHERE id < ?"
            args = (before_id,)
        sql += " ORDER BY id DESC LIMIT ?"
        with self._lock:
            rows = self._db.execute(sql, (*args, limit)).fetchall()
        return [{"id": r[0], "t_unix": r[1], "client_id": r[2], "remote": r[3], "action": r[4],
                 "detail": json.loads(r[5]) if r[5] else None, "accepted": bool(r[6]), "reason": r[7]}
                for r in rows]

    def close(self) -> None:
        with self._lock:
            self._db.close()
