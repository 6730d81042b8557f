"""Typed dependency aliases, so route signatures read like types (FastAPI's "bigger apps" layout).

`MotionDep` sits on every route that moves the arm or changes its settings (move, joints, jog,
reset, encoder zeroing, controller settings) and the WebSocket jog; `OperatorDep` on the routes
that start or cancel runs and take or release control. Stop and e-stop have neither, on purpose:
anyone who can see the arm may stop it. Both check, in this order: the operator token (401),
mastership (409 naming the holder; a command while nobody holds control takes it); MotionDep
also refuses arm commands while a live test run drives the arm (409). What they refuse and what
the routes then accept or refuse goes into the audit log (errors.AuditTrail).
"""

from __future__ import annotations

import asyncio
from concurrent.futures import Future
from typing import Annotated, Callable, TypeVar

from fastapi import Depends, HTTPException
from starlette.requests import HTTPConnection

from ..cycle import ControlCycle
from ..live import LiveLoop
from ..security import MastershipConflict, Mastership, OperatorAuth, clean_client_id
from ..settings import ServiceSettings
from .rendering import StateRenderer

T = TypeVar("T")

# How long a request waits for the control loop to take its command. At 100 Hz the loop takes
# it within 10 ms; the margin covers this machine's scheduling stalls (10-150 ms).
COMMAND_TIMEOUT_S = 1.0


def get_settings(conn: HTTPConnection) -> ServiceSettings:
    return conn.app.state.settings


def get_loop(conn: HTTPConnection) -> LiveLoop:
    return conn.app.state.loop


def get_renderer(conn: HTTPConnection) -> StateRenderer:
    return conn.app.state.renderer


def client_id_of(conn: HTTPConnection) -> str:
    """X-Client-Id (or ?client_id= on the stream, which cannot send headers); "anonymous" if none."""
    return clean_client_id(conn.headers.get("x-client-id") or conn.query_params.get("client_id"))


def token_of(conn: HTTPConnection) -> str | None:
    """The Authorization header, or `?token=` on the WebSocket (browsers cannot set its headers)."""
    header = conn.headers.get("authorization")
    if header is None and conn.scope.get("type") == "websocket" and conn.query_params.get("token"):
        header = "Bearer " + conn.query_params["token"]
    return header


class Unauthorized(HTTPException):
    def __init__(self, detail: str):
        super().__init__(401, detail, headers={"WWW-Authenticate": "Bearer"})


def check_token(conn: HTTPConnection, header: str | None = None) -> None:
    auth: OperatorAuth = conn.app.state.auth
    header = token_of(conn) if header is None else header
    if not auth.verify(header):
        what = "no operator token was sent" if not header else "the operator token is wrong"
        raise Unauthorized(f"{what}: commands that move the arm or change settings need "
                           "'Authorization: Bearer <token>' (the token is in the console URL printed at "
                           "start, or WINGBOX_TOKEN). Stop and e-stop need none.")


def take_control(conn: HTTPConnection, client_id: str | None = None) -> str:
    """Mastership for this client (taken implicitly if free); 409 naming the holder otherwise."""
    client_id = client_id or client_id_of(conn)
    mastership: Mastership = conn.app.state.mastership
    try:
        if mastership.require(client_id):
            audit = getattr(conn.app.state, "audit_writer", None)
            if audit is not None:
                audit.record(client_id, "control.take", {"implicit": True}, True,
                             remote=conn.client.host if conn.client else None)
    except MastershipConflict as exc:
        raise HTTPException(409, str(exc)) from None
    return client_id


def live_run_id(conn: HTTPConnection) -> str | None:
    runs = getattr(conn.app.state, "runs", None)
    return runs.live_run_id() if runs is not None else None


def require_operator(conn: HTTPConnection) -> str:
    """Token and mastership: for starting and cancelling runs, taking and releasing control."""
    check_token(conn)
    return take_control(conn)


def require_motion(conn: HTTPConnection) -> str:
    """Gate for commands that move the arm or change settings (HTTP routes and the WS jog).

    401 without the right token, 409 while a live test run drives the arm or another client
    holds control. Returns the client id.
    """
    return motion_gate(conn)


def motion_gate(conn: HTTPConnection, token_header: str | None = None) -> str:
    """require_motion's checks; the WebSocket passes the token its first message carried."""
    check_token(conn, token_header)
    run_id = live_run_id(conn)
    if run_id is not None:
        raise HTTPException(409, f"a live test run ({run_id}) is driving the arm; wait for it, cancel it "
                                 f"(DELETE /api/runs/{run_id}), or stop/e-stop the arm, which cancels it")
    return take_control(conn)


SettingsDep = Annotated[ServiceSettings, Depends(get_settings)]
LoopDep = Annotated[LiveLoop, Depends(get_loop)]
MotionDep = Annotated[str, Depends(require_motion)]
OperatorDep = Annotated[str, Depends(require_operator)]
RendererDep = Annotated[StateRenderer, Depends(get_renderer)]


async def run_on_loop(loop: LiveLoop, fn: Callable[[ControlCycle], T],
                      timeout_s: float = COMMAND_TIMEOUT_S) -> T:
    """loop.call(fn) and await its result without blocking the event loop.

    Exceptions from fn (InvalidInput, CommandRefused) propagate to the error handlers (422/409).
    If the loop does not take the command in time it is cancelled, so it is never applied
    late, and the client gets 503.
    """
    future: Future[T] = loop.call(fn)
    waiter = asyncio.wrap_future(future)
    done, _ = await asyncio.wait({waiter}, timeout=timeout_s)
    if not done and future.cancel():
        raise HTTPException(503, f"the control loop did not take the command within {timeout_s:g} s; "
                                 "it was not applied")
    return await waiter  # done, or already running (then it finishes within the tick)
