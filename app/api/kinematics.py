"""The kinematic parameters the controller uses: see them, apply a calibration run's, revert.

A `kinematic_calibration` run identifies the arm's geometry from tracker points; applying its
result makes the controller's forward kinematics (and so every Cartesian move) use it.
Reverting goes back to the nominal parameters. Both need the arm still, so a move in progress
never jumps when its kinematics change under it.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from fastapi import APIRouter, Depends
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, ConfigDict, Field

from sim.errors import InvalidInput
from sim.kinematics import DEG, ArmParameters

from ..cycle import CommandRefused, ControlCycle
from ..runs import RunManager
from .deps import LoopDep, MotionDep, run_on_loop
from .errors import ERROR_RESPONSES, error_json
from starlette.requests import HTTPConnection

router = APIRouter(prefix="/api/kinematics", tags=["kinematics"], responses=ERROR_RESPONSES)

MOVING_MODES = ("moving", "joint_moving", "jogging")


def _get_runs(conn: HTTPConnection) -> RunManager:
    return conn.app.state.runs


RunsDep = Annotated[RunManager, Depends(_get_runs)]


class KinematicParameters(BaseModel):
    L1_in: float
    L2_in: float
    L3_in: float
    L4_in: float = Field(description="Joint 4 axis to the tool tip, inches")
    tool_height_in: float
    tool_offset_in: float
    offset1_deg: float = Field(description="Joint zero offsets: kinematic angle = encoder angle + offset")
    offset2_deg: float
    offset3_deg: float
    offset4_deg: float


class KinematicsOut(BaseModel):
    in_force: KinematicParameters
    nominal: KinematicParameters
    source: str = Field(description="'nominal', or the id of the calibration run applied")


class ApplyRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    run_id: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$",
                                 description="A finished kinematic_calibration run")]


def describe(params: ArmParameters) -> KinematicParameters:
    v = params.calibration_vector()
    return KinematicParameters(L1_in=v[0], L2_in=v[1], L3_in=v[2], L4_in=v[3], tool_height_in=v[4],
                               tool_offset_in=v[5], offset1_deg=v[6] / DEG, offset2_deg=v[7] / DEG,
                               offset3_deg=v[8] / DEG, offset4_deg=v[9] / DEG)


def _out(cycle: ControlCycle, source: str) -> KinematicsOut:
    return KinematicsOut(in_force=describe(cycle.controller.params), nominal=describe(cycle.arm.config.nominal),
                         source=source)


def _set(params: ArmParameters, source: str):
    def fn(c: ControlCycle) -> KinematicsOut:
        if c.mode in MOVING_MODES:
            raise CommandRefused("mode", f"the arm is {c.mode.replace('_', ' ')}; stop it before changing "
                                         "the kinematic parameters")
        c.set_parameters(params, source)
        return _out(c, source)
    return fn


@router.get("", response_model=KinematicsOut, summary="The kinematic parameters in force and the nominal ones")
async def get_kinematics(loop: LoopDep) -> KinematicsOut:
    return await run_on_loop(loop, lambda c: _out(c, c.kinematics_source))


@router.post("/apply", response_model=KinematicsOut,
             summary="Make the controller use the parameters a kinematic_calibration run identified")
async def apply_calibration(body: ApplyRequest, loop: LoopDep, runs: RunsDep, _motion: MotionDep) -> Any:
    def load():
        run = runs.get(body.run_id)
        if run.sequence != "kinematic_calibration":
            raise InvalidInput("run_id", f"run {body.run_id} is a {run.sequence} run, not kinematic_calibration")
        result = runs.result(body.run_id)
        if result is None:
            raise CommandRefused("run_id", f"run {body.run_id} has no result: it is {run.status}")
        ident = result["summary"].get("identified_parameters") or {}
        vector = ident.get("calibration_vector")
        if ident.get("names") != list(ArmParameters.CALIBRATION_NAMES) or not vector or \
                not all(isinstance(x, (int, float)) and math.isfinite(x) for x in vector):
            raise InvalidInput("run_id", f"run {body.run_id} holds no usable identified parameters")
        return loop.cycle.arm.config.nominal.from_calibration_vector(vector)

    try:
        params = await run_in_threadpool(load)
    except LookupError as exc:
        return error_json(404, str(exc), field="run_id")
    return await run_on_loop(loop, _set(params, body.run_id))


@router.post("/revert", response_model=KinematicsOut, summary="Go back to the nominal kinematic parameters")
async def revert_calibration(loop: LoopDep, _motion: MotionDep) -> KinematicsOut:
    return await run_on_loop(loop, lambda c: _set(c.arm.config.nominal, "nominal")(c))
