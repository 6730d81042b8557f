"""Mastership: one controlling client at a time (ABB Robot Web Services' word for it).

GET /api/control shows who holds control (open, like every read). Taking, releasing and taking
over need the operator token. Clients are told apart by X-Client-Id; requests without one are
the one client "anonymous", so a plain script works unchanged: its first motion command takes
control implicitly. Observers are unlimited; stop and e-stop are never refused.
"""

from __future__ import annotations

import time

from fastapi import APIRouter, HTTPException, Request
from pydantic import BaseModel, Field

from ..security import Holder, Mastership
from .deps import OperatorDep, check_token, client_id_of
from .errors import ERROR_RESPONSES

router = APIRouter(prefix="/api/control", tags=["control"], responses=ERROR_RESPONSES)


class ControlOut(BaseModel):
    holder: str | None = Field(description="X-Client-Id of the client holding control, or null if free")
    you: str = Field(description="Your client id as the server sees it (X-Client-Id, or 'anonymous')")
    you_hold_control: bool
    held_for_s: float | None = Field(description="How long the holder has held control, seconds")
    quiet_for_s: float | None = Field(description="Time since the holder's last command, seconds")
    timeout_s: float = Field(description="Control is released after this long without a command, seconds")
    previous_holder: str | None = Field(None, description="On takeover: who held control before, or null")


def _out(request: Request, holder: Holder | None, previous: Holder | None = None) -> ControlOut:
    mastership: Mastership = request.app.state.mastership
    now = time.time()
    you = client_id_of(request)
    return ControlOut(holder=holder.client_id if holder else None, you=you,
                      you_hold_control=holder is not None and holder.client_id == you,
                      held_for_s=now - holder.since_unix if holder else None,
                      quiet_for_s=now - holder.last_seen_unix if holder else None,
                      timeout_s=mastership.timeout_s,
                      previous_holder=previous.client_id if previous else None)


@router.get("", response_model=ControlOut, summary="Who holds control of the arm")
async def get_control(request: Request) -> ControlOut:
    return _out(request, request.app.state.mastership.holder())


@router.post("", response_model=ControlOut, summary="Take control (409 naming the holder if another client has it)")
async def take_control(request: Request, client: OperatorDep) -> ControlOut:
    """Also renews your hold. Motion commands take control implicitly when it is free."""
    return _out(request, request.app.state.mastership.holder())


@router.post("/release", response_model=ControlOut, summary="Give control back")
async def release_control(request: Request) -> ControlOut:
    """409 if you do not hold control (nothing changes then)."""
    check_token(request)
    client = client_id_of(request)
    mastership: Mastership = request.app.state.mastership
    if not mastership.release(client):
        holder = mastership.holder()
        raise HTTPException(409, f"client {client!r} does not hold control; "
                                 + (f"{holder.client_id!r} does" if holder else "nobody does"))
    return _out(request, None)


@router.post("/takeover", response_model=ControlOut, summary="Take control from whoever holds it (logged)")
async def takeover_control(request: Request) -> ControlOut:
    """For when the holder walked away: the takeover and who held control go in the audit log."""
    check_token(request)
    client = client_id_of(request)
    mastership: Mastership = request.app.state.mastership
    previous = mastership.takeover(client)
    request.state.audit_extra = {"previous_holder": previous.client_id if previous else None}
    return _out(request, mastership.holder(), previous)
