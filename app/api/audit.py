"""The audit trail: every motion, settings and control command, who sent it, accepted or refused.

`AuditTrail` is a pure ASGI middleware in front of everything else (the body guard included), so
it sees every answer such a command gets: 401 for a missing token, 409 for mastership, 413 for
an oversized body, 422 for bad values, the route's own answer. It records the client (X-Client-Id
or "anonymous"), the remote address, the method and path, the JSON body (never the headers, so
never the token) and, for a refusal, the error's `detail` as the reason. A held jog is one entry,
not one per renewal: a renewal with the same body from the same client within JOG_COALESCE_S of
the previous one is not repeated. The WebSocket jog records through `AuditWriter` directly.

`GET /api/audit` reads it back, newest first, a page at a time.
"""

from __future__ import annotations

import json
import math
import re
import threading
import time
from typing import Any

from fastapi import APIRouter, Query, Request
from pydantic import BaseModel, Field
from starlette.requests import HTTPConnection

from ..security import AuditLog, clean_client_id
from .errors import ERROR_RESPONSES

JOG_COALESCE_S = 1.0
MAX_DETAIL_BYTES = 4096
MAX_PAGE = 500

# (method, path pattern, action name) of the commands audited.
AUDITED: tuple[tuple[str, re.Pattern, str], ...] = tuple((m, re.compile(p), a) for m, p, a in (
    ("POST", r"/api/move", "move"),
    ("POST", r"/api/joints", "joints"),
    ("POST", r"/api/jog", "jog"),
    ("POST", r"/api/stop", "stop"),
    ("POST", r"/api/estop", "estop"),
    ("POST", r"/api/reset", "reset"),
    ("POST", r"/api/encoders/zero", "encoders.zero"),
    ("POST", r"/api/encoders/initialize", "encoders.initialize"),
    ("PUT", r"/api/controller", "controller.set"),
    ("POST", r"/api/kinematics/apply", "kinematics.apply"),
    ("POST", r"/api/kinematics/revert", "kinematics.revert"),
    ("POST", r"/api/control", "control.take"),
    ("POST", r"/api/control/release", "control.release"),
    ("POST", r"/api/control/takeover", "control.takeover"),
    ("POST", r"/api/sequences/[^/]+/runs", "run.start"),
    ("DELETE", r"/api/runs/[^/]+", "run.cancel"),
))


def audited_action(method: str, path: str) -> str | None:
    path = path.rstrip("/") or "/"
    for m, pattern, action in AUDITED:
        if m == method and pattern.fullmatch(path):
            return action
    return None


class AuditWriter:
    """AuditLog.record with hold-to-run jogs coalesced. Thread-safe."""

    def __init__(self, log: AuditLog):
        self.log = log
        self._lock = threading.Lock()
        self._last_jog: dict[str, tuple[str, float]] = {}

    def record(self, client_id: str, action: str, detail: Any, accepted: bool, reason: str | None = None,
               remote: str | None = None) -> int | None:
        if action == "jog" and accepted:
            key = json.dumps(detail, sort_keys=True, default=str)
            now = time.monotonic()
            with self._lock:
                last = self._last_jog.get(client_id)
                self._last_jog[client_id] = (key, now)
            if last is not None and last[0] == key and now - last[1] < JOG_COALESCE_S:
                return None
        elif action in ("stop", "estop", "jog"):
            with self._lock:
                self._last_jog.pop(client_id, None)
        return self.log.record(client_id, action, detail, accepted, reason, remote)


def _detail_of(body: bytes, truncated: bool) -> Any:
    if not body:
        return None
    if truncated:
        return {"body_bytes_over": MAX_DETAIL_BYTES}
    try:
        # NaN, Infinity and overflowing numbers kept as the text sent (the log stays valid JSON)
        return json.loads(body, parse_constant=lambda c: c, parse_float=_finite_or_text)
    except (ValueError, RecursionError):
        return {"body_bytes": len(body), "json": False}


def _finite_or_text(text: str):
    value = float(text)
    return value if math.isfinite(value) else text


def _reason_of(body: bytes) -> str | None:
    try:
        doc = json.loads(body)
    except (ValueError, RecursionError):
        return None
    return doc.get("detail") if isinstance(doc, dict) and isinstance(doc.get("detail"), str) else None


class AuditTrail:
    """ASGI middleware writing one audit entry per audited command (see the module docstring)."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        action = audited_action(scope.get("method", ""), scope.get("path", "")) if scope["type"] == "http" else None
        writer: AuditWriter | None = getattr(scope["app"].state, "audit_writer", None) if "app" in scope else None
        if action is None or writer is None:
            await self.app(scope, receive, send)
            return
        body = bytearray()
        truncated = False
        response = bytearray()
        status = [500]

        async def tee_receive():
            nonlocal truncated
            message = await receive()
            if message["type"] == "http.request" and not truncated:
                body.extend(message.get("body", b""))
                if len(body) > MAX_DETAIL_BYTES:
                    truncated = True
                    body.clear()
            return message

        async def tee_send(message):
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            elif message["type"] == "http.response.body" and status[0] >= 400 and len(response) < MAX_DETAIL_BYTES:
                response.extend(message.get("body", b""))
            await send(message)

        try:
            await self.app(scope, tee_receive, tee_send)
        finally:
            conn = HTTPConnection(scope)
            client_id = clean_client_id(conn.headers.get("x-client-id"))
            detail = _detail_of(bytes(body), truncated)
            extra = scope.get("state", {}).get("audit_extra")
            if extra:
                detail = {"body": detail, **extra} if detail is not None else dict(extra)
            accepted = status[0] < 400
            reason = None if accepted else (_reason_of(bytes(response)) or f"HTTP {status[0]}")
            if not accepted:
                reason = f"{status[0]}: {reason}"
            try:
                writer.record(client_id, action, detail, accepted, reason,
                              remote=scope["client"][0] if scope.get("client") else None)
            except Exception:  # noqa: BLE001 -- a full disk must not turn a stop into an error
                pass


# -- GET /api/audit -------------------------------------------------------------------------------
class AuditEntry(BaseModel):
    id: int = Field(description="Entry number, increasing with time")
    t_unix: float = Field(description="When the command was answered, seconds since the Unix epoch (UTC)")
    client_id: str = Field(description="X-Client-Id of the sender, or 'anonymous'")
    remote: str | None = Field(description="Network address the command came from")
    action: str = Field(description="move, joints, jog, stop, estop, reset, encoders.zero, controller.set, "
                                    "control.take/release/takeover, run.start, run.cancel, ...")
    detail: Any = Field(description="The command's body (JSON) and, for control changes, who held control")
    accepted: bool
    reason: str | None = Field(description="Why it was refused: the HTTP status and the error's detail")


class AuditPage(BaseModel):
    entries: list[AuditEntry] = Field(description="Newest first")
    next_before_id: int | None = Field(description="Pass as before_id for the next (older) page; null at the end")


router = APIRouter(prefix="/api/audit", tags=["audit"], responses=ERROR_RESPONSES)


@router.get("", response_model=AuditPage, summary="The audit log of motion, settings and control commands")
def get_audit(conn: Request, limit: int = Query(100, ge=1, le=MAX_PAGE, description="Entries per page"),
              before_id: int | None = Query(None, ge=1, le=2**62, description="Only entries older than this id")
              ) -> AuditPage:
    entries = conn.app.state.audit.entries(limit=limit, before_id=before_id)
    next_before = entries[-1]["id"] if len(entries) == limit and entries[-1]["id"] > 1 else None
    return AuditPage(entries=[AuditEntry(**e) for e in entries], next_before_id=next_before)
