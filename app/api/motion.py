"""Motion commands: Cartesian and joint moves, hold-to-run jogs, stop, e-stop, reset.

Every route that can move the arm carries MotionDep; stop and e-stop carry nothing, so they
always get through. Slow checks (the IK search of check_reachable) run in a worker thread
before the command is queued; the control loop only applies it.
"""

from __future__ import annotations

from fastapi import APIRouter, Request
from starlette.concurrency import run_in_threadpool

from sim.errors import InvalidInput
from sim.kinematics import DEG, check_reachable

from ..controller import check_joint_target
from ..cycle import ControlCycle
from ..live import LiveLoop
from .deps import LoopDep, MotionDep, run_on_loop
from .errors import ERROR_RESPONSES
from .models import CartesianJog, CommandOut, EstopOut, JogRequest, JointJog, JointMoveRequest, MoveRequest

router = APIRouter(prefix="/api", tags=["motion"], responses=ERROR_RESPONSES)

AXES = {"x": 0, "y": 1, "z": 2}


async def _apply(loop: LiveLoop, command) -> CommandOut:
    def fn(c: ControlCycle) -> CommandOut:
        command(c)
        return CommandOut(mode=c.mode, tick=loop.ticks_started)
    return await run_on_loop(loop, fn)


@router.post("/move", response_model=CommandOut, summary="Cartesian move of the tool tip (inverse-Jacobian control)")
async def move(body: MoveRequest, loop: LoopDep, _motion: MotionDep) -> CommandOut:
    """Servo the tool tip to `target_in` (inches). Refused (409) until every encoder is zeroed,
    (422) for a target outside the reach or the joint limits."""
    params = loop.snapshot.params
    target = await run_in_threadpool(check_reachable, params, body.target_in, "target_in")
    return await _apply(loop, lambda c: c.move_to(target, checked=True))


@router.post("/joints", response_model=CommandOut, summary="Joint-level move to angles in degrees")
async def move_joints(body: JointMoveRequest, loop: LoopDep, _motion: MotionDep) -> CommandOut:
    snap = loop.snapshot
    q = check_joint_target(snap.params, snap.settings, [v * DEG for v in body.joints_deg])
    return await _apply(loop, lambda c: c.move_joints(q))


def jog_command(body: CartesianJog | JointJog, snapshot):
    """The cycle command for one jog request (or renewal); raises InvalidInput for bad speeds."""
    timeout_s = body.timeout_ms / 1000.0
    if isinstance(body, CartesianJog):
        v = [0.0, 0.0, 0.0]
        v[AXES[body.axis]] = body.direction * body.speed_in_s
        return lambda c: c.jog_cartesian(v, timeout_s)
    limit = snapshot.settings.joint_velocity_limits_deg_s[body.joint - 1]
    if body.speed_deg_s > limit:
        raise InvalidInput("speed_deg_s", f"{body.speed_deg_s:g} deg/s is above joint {body.joint}'s velocity "
                                          f"limit of {limit:g} deg/s (controller settings)")
    w = [0.0, 0.0, 0.0, 0.0]
    w[body.joint - 1] = body.direction * body.speed_deg_s * DEG
    return lambda c: c.jog_joint(w, timeout_s)


@router.post("/jog", response_model=CommandOut, summary="Hold-to-run jog: renew within timeout_ms to keep moving")
async def jog(body: JogRequest, loop: LoopDep, _motion: MotionDep) -> CommandOut:
    """Each request keeps the jog alive for `timeout_ms` (250 ms by default); the arm stops by
    itself when renewals stop. Cartesian jogs need every encoder zeroed."""
    return await _apply(loop, jog_command(body, loop.snapshot))


def _live_run(request: Request) -> str | None:
    runs = getattr(request.app.state, "runs", None)
    return runs.live_run_id() if runs is not None else None


def _cancel_live_run(request: Request, run_id: str | None) -> str | None:
    """Stop and e-stop also cancel the live test run that was in progress when they arrived, so it
    cannot command the arm again (cancelling a run that ended meanwhile changes nothing)."""
    if run_id is not None:
        try:
            request.app.state.runs.cancel(run_id)
        except LookupError:
            return None
    return run_id


@router.post("/stop", response_model=CommandOut, summary="Controlled stop; drops the target and any jog")
async def stop(request: Request, loop: LoopDep) -> CommandOut:
    """Needs no token and is never refused for mastership: anyone who can see the arm may stop
    it. Also cancels a live test run in progress."""
    cancelled = _cancel_live_run(request, _live_run(request))
    out = await _apply(loop, ControlCycle.stop)
    out.cancelled_run_id = cancelled
    return out


@router.post("/estop", response_model=EstopOut, summary="Emergency stop, latched until POST /api/reset")
async def estop(request: Request, loop: LoopDep) -> EstopOut:
    """Zero velocity from the first tick after the request; the target and any jog are dropped,
    so nothing resumes after the reset. Needs no token, never refused for mastership; cancels a
    live test run in progress."""
    received = loop.ticks_started
    run_id = _live_run(request)

    def fn(c: ControlCycle) -> EstopOut:
        c.estop()
        tick = loop.ticks_started
        return EstopOut(mode=c.mode, tick=tick, ticks_after_request=tick - received)
    out = await run_on_loop(loop, fn)
    out.cancelled_run_id = _cancel_live_run(request, run_id)
    return out


@router.post("/reset", response_model=CommandOut, summary="Clear an e-stop or a fault; nothing resumes")
async def reset(loop: LoopDep, _motion: MotionDep) -> CommandOut:
    return await _apply(loop, ControlCycle.reset)
