"""GET and DELETE /api/path: the traced tool-tip path, forward kinematics and tracker."""

from __future__ import annotations

from fastapi import APIRouter, Query

from ..live import PATH_CAPACITY, PATH_SPACING_IN
from .deps import LoopDep, run_on_loop
from .errors import ERROR_RESPONSES
from .models import PathOut

router = APIRouter(prefix="/api/path", tags=["path"], responses=ERROR_RESPONSES)


@router.get("", response_model=PathOut, summary="The traced tool-tip path (FK and tracker), oldest first")
def get_path(loop: LoopDep, last: int = Query(PATH_CAPACITY, ge=1, le=PATH_CAPACITY,
                                               description="Return at most this many of the newest points")) -> PathOut:
    fk = loop.fk_path.read(last)
    tracker = loop.tracker_path.read(last)
    return PathOut(fk=fk.tolist(), tracker=tracker.tolist(), capacity=PATH_CAPACITY, spacing_in=PATH_SPACING_IN)


@router.delete("", response_model=PathOut, summary="Forget the traced paths")
async def clear_path(loop: LoopDep) -> PathOut:
    await run_on_loop(loop, loop.path_clear)
    return PathOut(fk=[], tracker=[], capacity=PATH_CAPACITY, spacing_in=PATH_SPACING_IN)
