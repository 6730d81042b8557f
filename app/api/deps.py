"""Typed dependency aliases, so route signatures read like types (FastAPI's "bigger apps" layout).

`MotionDep` sits on every route that moves the arm or changes its settings (move, joints, jog,
reset, encoder zeroing, controller settings); stop and e-stop have none, on purpose. It is the
one place where operator auth and mastership (issue 7, app/security.py) will plug in.
"""

from __future__ import annotations

import asyncio
from concurrent.futures import Future
from typing import Annotated, Callable, TypeVar

from fastapi import Depends, HTTPException
from starlette.requests import HTTPConnection

from ..cycle import ControlCycle
from ..live import LiveLoop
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


def require_motion(conn: HTTPConnection) -> None:
    """Gate for commands that move the arm or change settings (HTTP routes and the WS jog).

    Open for now; issue 7 adds the bearer token and mastership checks here, raising
    HTTPException(401/409), so every motion route gets them at once.
    """
    return None


SettingsDep = Annotated[ServiceSettings, Depends(get_settings)]
LoopDep = Annotated[LiveLoop, Depends(get_loop)]
MotionDep = Annotated[None, Depends(require_motion)]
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
