"""GET and PUT /api/controller: the controller settings in force (gain, inversion, Jacobian
update policy, velocity limits, loop rate, ...)."""

from __future__ import annotations

from fastapi import APIRouter

from ..controller import ControllerSettings
from ..cycle import ControlCycle
from .deps import LoopDep, MotionDep, run_on_loop
from .errors import ERROR_RESPONSES
from .models import ControllerUpdate

router = APIRouter(prefix="/api/controller", tags=["controller"], responses=ERROR_RESPONSES)


@router.get("", response_model=ControllerSettings, summary="Controller settings in force")
async def get_controller(loop: LoopDep) -> ControllerSettings:
    return loop.snapshot.settings


@router.put("", response_model=ControllerSettings, summary="Change controller settings (any subset)")
async def put_controller(body: ControllerUpdate, loop: LoopDep, _motion: MotionDep) -> ControllerSettings:
    """Fields left out keep their present values; the result is checked as a whole (422 naming
    the field). A new loop_rate_hz changes the control loop's rate from the next tick on."""
    changes = body.model_dump(exclude_unset=True)

    def fn(c: ControlCycle) -> ControllerSettings:
        # merged on the loop thread, so two concurrent PUTs cannot undo each other's fields
        merged = ControllerSettings.model_validate({**c.controller.settings.model_dump(), **changes})
        c.configure(merged)
        return merged
    return await run_on_loop(loop, fn)
