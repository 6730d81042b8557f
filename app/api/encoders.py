"""Encoder zeroing. (POST /api/encoders/initialize, the thesis's 3.2.3 routine, is wired by the
lead once the encoder_initialization sequence exists.)"""

from __future__ import annotations

from fastapi import APIRouter

from ..cycle import ControlCycle
from .deps import LoopDep, MotionDep, run_on_loop
from .errors import ERROR_RESPONSES
from .models import ZeroOut, ZeroRequest

router = APIRouter(prefix="/api/encoders", tags=["encoders"], responses=ERROR_RESPONSES)


@router.post("/zero", response_model=ZeroOut, summary="Zero the encoder counts of some joints at the present pose")
async def zero_encoders(loop: LoopDep, _motion: MotionDep, body: ZeroRequest | None = None) -> ZeroOut:
    """`{"joints": [1, 2, 3, 4]}`; an empty body (or an empty list) means all four. Refused (409)
    while the arm is moving."""
    joints = tuple(body.joints) if body is not None and body.joints else (1, 2, 3, 4)

    def fn(c: ControlCycle) -> ZeroOut:
        c.zero_encoders(joints)
        return ZeroOut(mode=c.mode, tick=loop.ticks_started, encoders_zeroed=list(c.zeroed),
                       encoder_counts=list(c.counts))
    return await run_on_loop(loop, fn)
