"""WS /api/stream: state snapshots at the client's rate, and hold-to-run jogs over the socket.

Server -> client: each state as a StateOut JSON object (as GET /api/state), `hz` times a second
(`?hz=`, 1-100, default 30). Replies to client messages carry a "type" field: {"type": "ack",
"mode": ..., "tick": ...} or {"type": "error", "status": 409|422|503, ...ErrorResponse}.
Client -> server: {"type": "jog", ...the POST /api/jog body} (renew it within timeout_ms to keep
moving) and {"type": "stop"}. A jog held over this socket stops the moment the socket closes.

The state frames are open to anyone; a jog needs the operator token, given as `?token=` on the
socket's URL (a browser cannot set a WebSocket's headers) or in a first message
{"type": "auth", "token": "..."} (answered {"type": "ack", "auth": true} or a 401 error), and is
subject to mastership like POST /api/jog (the client id from `?client_id=` or X-Client-Id). A
stop needs neither.
"""

from __future__ import annotations

import asyncio
import json
import time

from fastapi import APIRouter, HTTPException, Query, WebSocket, WebSocketDisconnect
from pydantic import TypeAdapter, ValidationError

from sim.errors import InvalidInput

from ..cycle import CommandRefused, ControlCycle
from ..live import LiveLoop
from .deps import client_id_of, motion_gate
from .errors import error_body, find_non_finite, items_from_pydantic
from .models import JogRequest
from .motion import jog_command

router = APIRouter(tags=["stream"])

_jog_adapter: TypeAdapter = TypeAdapter(JogRequest)
MAX_MESSAGE_BYTES = 64_000


def _stop_if_jogging(c: ControlCycle) -> None:
    if c.mode == "jogging":
        c.stop()


def _error(detail: str, field: str | None = None, items=None, status: int = 422) -> str:
    """An ErrorResponse with "type": "error" and the HTTP status the same request would get."""
    return json.dumps({"type": "error", "status": status, **error_body(detail, field, items)})


class _Session:
    """Per-socket: the token its auth message carried, if any."""

    def __init__(self):
        self.token_header: str | None = None


def _audit(websocket: WebSocket, action: str, detail, accepted: bool, reason: str | None = None) -> None:
    writer = getattr(websocket.app.state, "audit_writer", None)
    if writer is not None:
        try:
            writer.record(client_id_of(websocket), action, {"via": "stream", **(detail or {})}, accepted, reason,
                          remote=websocket.client.host if websocket.client else None)
        except Exception:  # noqa: BLE001 -- never let the log break a stop
            pass


async def _handle(message: str, loop: LiveLoop, websocket: WebSocket,
                  session: _Session | None = None) -> tuple[str, bool]:
    """One client message -> (reply, whether it started or renewed a jog)."""
    session = session or _Session()
    if len(message) > MAX_MESSAGE_BYTES:
        return _error(f"message is over {MAX_MESSAGE_BYTES} bytes", "message"), False
    bad = find_non_finite(message.encode())
    if bad is not None:
        return _error(f"{bad}: must be a finite number", bad), False
    try:
        doc = json.loads(message)
    except ValueError:
        return _error("message is not JSON", "message"), False
    if not isinstance(doc, dict) or doc.get("type") not in ("jog", "stop", "auth"):
        return _error('expected {"type": "jog", ...}, {"type": "stop"} or {"type": "auth", "token": ...}',
                      "type"), False
    kind = doc.pop("type")
    if kind == "auth":
        token = doc.get("token")
        header = f"Bearer {token}" if isinstance(token, str) else ""
        if not websocket.app.state.auth.verify(header):
            return _error("the operator token is wrong or missing", "token", status=401), False
        session.token_header = header
        return json.dumps({"type": "ack", "auth": True}), False
    future = None
    try:
        if kind == "stop":
            fn, jogged = ControlCycle.stop, False
        else:
            body = _jog_adapter.validate_python(doc)
            motion_gate(websocket, session.token_header)
            fn, jogged = jog_command(body, loop.snapshot), True
        future = loop.call(lambda c: (fn(c), (c.mode, loop.ticks_started))[1])
        mode, tick = await asyncio.wait_for(asyncio.wrap_future(future), 1.0)
    except ValidationError as exc:
        items = items_from_pydantic(exc.errors(include_input=False))
        detail = f"{items[0].field}: {items[0].message}" if items[0].field else items[0].message
        _audit(websocket, kind, None, False, f"422: {detail}")
        return _error(detail, items[0].field, items), False
    except HTTPException as exc:  # 401 token, 409 mastership or live run
        _audit(websocket, kind, doc, False, f"{exc.status_code}: {exc.detail}")
        return _error(str(exc.detail), status=exc.status_code), False
    except InvalidInput as exc:
        status = 409 if isinstance(exc, CommandRefused) else 422
        _audit(websocket, kind, doc, False, f"{status}: {exc}")
        return _error(str(exc), exc.field, status=status), False
    except asyncio.TimeoutError:
        if future is not None:
            future.cancel()
        return _error("the control loop did not take the command in time", status=503), False
    _audit(websocket, kind, doc, True)
    return json.dumps({"type": "ack", "mode": mode, "tick": tick}), jogged


@router.websocket("/api/stream")
async def stream(websocket: WebSocket, hz: float = Query(30.0, ge=1.0, le=100.0, allow_inf_nan=False,
                                                         description="States per second")) -> None:
    loop: LiveLoop = websocket.app.state.loop
    renderer = websocket.app.state.renderer
    await websocket.accept()
    jogged = False
    session = _Session()

    async def send_states() -> None:
        period = 1.0 / hz
        next_at = time.monotonic()
        last = None
        while True:
            data = renderer.render()
            if data is not last:  # a new snapshot; at hz above the loop rate, never send one twice
                await websocket.send_text(data.decode())
                last = data
            next_at += period
            delay = next_at - time.monotonic()
            if delay < -period:
                next_at = time.monotonic()  # fell behind (a slow client): do not burst
            await asyncio.sleep(max(delay, 0.0))

    async def receive_commands() -> None:
        nonlocal jogged
        while True:
            message = await websocket.receive_text()
            reply, did_jog = await _handle(message, loop, websocket, session)
            jogged = jogged or did_jog
            await websocket.send_text(reply)

    tasks = [asyncio.ensure_future(send_states()), asyncio.ensure_future(receive_commands())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        for task in tasks:
            task.cancel()
        for task in tasks:
            try:
                await task
            except (asyncio.CancelledError, WebSocketDisconnect, RuntimeError, OSError):
                pass
            except Exception:  # noqa: BLE001 -- a closed socket can fail in many ways
                pass
        if jogged:
            loop.call(_stop_if_jogging)  # the operator let go: stop now, not at the timeout
        try:
            await websocket.close()
        except Exception:  # noqa: BLE001 -- the client already left (ClientDisconnected, WebSocketDisconnect...)
            pass
