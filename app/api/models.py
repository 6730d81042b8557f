"""Request and response bodies of the API. Inches and degrees, the unit in every field name.

Numbers are strict: a string or a boolean where a number belongs is refused (422), never
coerced; non-finite values never get this far (errors.BodyGuard).
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, field_validator

from ..controller import ControllerSettings

Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Point3 = Annotated[list[Number], Field(min_length=3, max_length=3, description="x, y, z in inches")]
Joints4 = Annotated[list[Number], Field(min_length=4, max_length=4,
                                        description="joints 1-4 in degrees")]
JointNumber = Annotated[int, Field(strict=True, ge=1, le=4, description="joint 1-4, as in the thesis")]
Direction = Annotated[int, Field(strict=True, description="+1 or -1")]

MAX_CARTESIAN_JOG_IN_S = 2.0
DEFAULT_JOG_TIMEOUT_MS = 250


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


# -- requests -------------------------------------------------------------------------------------
class MoveRequest(Strict):
    target_in: Point3 = Field(description="Target of the tool tip, x, y, z in inches (base frame)")


class JointMoveRequest(Strict):
    joints_deg: Joints4 = Field(description="Target angles of joints 1-4, degrees (encoder angles)")


class _JogBase(Strict):
    direction: Direction
    timeout_ms: int = Field(DEFAULT_JOG_TIMEOUT_MS, strict=True, ge=20, le=2000,
                            description="Hold-to-run: the jog stops by itself this long after the last "
                                        "renewal, milliseconds")

    @field_validator("direction")
    @classmethod
    def _unit_direction(cls, v: int) -> int:
        if v not in (-1, 1):
            raise ValueError("must be +1 or -1")
        return v


class CartesianJog(_JogBase):
    mode: Literal["cartesian"]
    axis: Literal["x", "y", "z"] = Field(description="Base-frame axis to jog the tool tip along")
    speed_in_s: Number = Field(gt=0.0, le=MAX_CARTESIAN_JOG_IN_S,
                               description=f"Tool-tip speed, inches per second (at most {MAX_CARTESIAN_JOG_IN_S:g})")


class JointJog(_JogBase):
    mode: Literal["joint"]
    joint: JointNumber
    speed_deg_s: Number = Field(gt=0.0, description="Joint speed, degrees per second (at most the joint's "
                                                    "velocity limit in the controller settings)")


JogRequest = Annotated[Union[CartesianJog, JointJog], Field(discriminator="mode")]


class ZeroRequest(Strict):
    joints: list[JointNumber] = Field(default_factory=lambda: [1, 2, 3, 4], max_length=4,
                                      description="Joints whose counts become 0 at the present pose; "
                                                  "empty or absent means all four")


# The PUT /api/controller body: any subset of the settings; the rest keep their values.
_SETTINGS_FIELDS = ControllerSettings.model_fields


class ControllerUpdate(Strict):
    """Settings to change; fields left out keep their present values (checked as a whole)."""

    gain: Number | None = Field(None, description=_SETTINGS_FIELDS["gain"].description)
    inversion: Literal["pseudoinverse", "damped", "transpose"] | None = Field(
        None, description=_SETTINGS_FIELDS["inversion"].description)
    damping_in: Number | None = Field(None, description=_SETTINGS_FIELDS["damping_in"].description)
    jacobian_update: Literal["every_tick", "spatial"] | None = Field(
        None, description=_SETTINGS_FIELDS["jacobian_update"].description)
    spatial_interval_in: Number | None = Field(None, description=_SETTINGS_FIELDS["spatial_interval_in"].description)
    spatial_hold: Literal["velocity", "inverse"] | None = Field(
        None, description=_SETTINGS_FIELDS["spatial_hold"].description)
    joint_velocity_limits_deg_s: Joints4 | None = Field(
        None, description=_SETTINGS_FIELDS["joint_velocity_limits_deg_s"].description)
    loop_rate_hz: Number | None = Field(None, description=_SETTINGS_FIELDS["loop_rate_hz"].description)
    joint_gain_per_s: Number | None = Field(None, description=_SETTINGS_FIELDS["joint_gain_per_s"].description)
    target_tolerance_in: Number | None = Field(None, description=_SETTINGS_FIELDS["target_tolerance_in"].description)
    joint_tolerance_deg: Number | None = Field(None, description=_SETTINGS_FIELDS["joint_tolerance_deg"].description)
    singularity_slowdown_condition: Number | None = Field(
        None, description=_SETTINGS_FIELDS["singularity_slowdown_condition"].description)
    singularity_halt_condition: Number | None = Field(
        None, description=_SETTINGS_FIELDS["singularity_halt_condition"].description)
    joint_limit_margin_deg: Number | None = Field(
        None, description=_SETTINGS_FIELDS["joint_limit_margin_deg"].description)
    joint_decel_deg_s2: Number | None = Field(None, description=_SETTINGS_FIELDS["joint_decel_deg_s2"].description)
    joint_accel_limit_deg_s2: Number | None = Field(
        None, description=_SETTINGS_FIELDS["joint_accel_limit_deg_s2"].description)


# -- responses ------------------------------------------------------------------------------------
class StatusOut(BaseModel):
    code: str = Field(description="Status code, one of app.controller.StatusCode")
    message: str


class TimingOut(BaseModel):
    """Control-loop timing, milliseconds, over the window given by `samples`."""

    samples: int
    rate_hz: float
    period_ms_p50: float
    period_ms_p99: float
    period_ms_max: float
    lateness_ms_p50: float = Field(description="How late ticks started after their deadline, median")
    lateness_ms_p90: float
    lateness_ms_p99: float
    lateness_ms_max: float
    compute_ms_p50: float = Field(description="Work per tick (lab step, commands, read-update-write)")
    compute_ms_p99: float
    compute_ms_max: float
    compute_ms_mean: float
    cpu_ms_p50: float = Field(description="CPU time of the control thread per tick (compute less time spent "
                                          "waiting for the GIL or the scheduler)")
    cpu_ms_p99: float
    cpu_ms_max: float
    overruns: int = Field(description="Ticks whose work ended after the next deadline")
    skipped_deadlines: int = Field(description="Deadlines dropped after a stall longer than a period")


class StateOut(BaseModel):
    tick: int = Field(description="The control loop's tick counter")
    t_s: float = Field(description="Loop time of that tick, seconds since the loop started")
    mode: str = Field(description="idle, moving, joint_moving, jogging, stopping, estopped or fault")
    status: StatusOut
    fault_message: str | None
    fault_kind: str | None = Field(None, description="While in fault, what caused it: tick_exception, "
                                   "loop_exception, encoder_non_finite, velocity_non_finite or watchdog")
    joints_deg: list[float] = Field(description="Encoder angles of joints 1-4, degrees (full precision); "
                                                "tool_fk_in is their forward kinematics")
    encoder_counts: list[int] = Field(description="Encoder counts of joints 1-4")
    encoders_zeroed: list[bool] = Field(description="Whether each joint's counts were zeroed since power-on")
    tool_fk_in: list[float] = Field(description="Tool tip from forward kinematics of the encoder angles, inches")
    tool_tracker_in: list[float] | None = Field(description="Tool tip measured by the laser tracker, inches; "
                                                            "null unless the SMR is in the tip nest")
    tracker_age_s: float | None = Field(description="Age of that measurement relative to this tick, seconds")
    smr_nest: str = Field(description="Where the tracker's SMR sits: tip, link1-3 or base1-4")
    target_in: list[float] | None = Field(description="Cartesian target, inches, or null")
    joint_target_deg: list[float] | None = Field(description="Joint-move target, degrees, or null")
    error_in: float | None = Field(description="Distance from tool_fk_in to the target, inches, or null")
    velocity_deg_s: list[float] = Field(description="Joint velocity command written this tick, degrees per second")
    condition_number: float | None = Field(description="Condition number of the Jacobian at the encoder angles")
    jog_remaining_s: float | None = Field(description="Time until the held jog stops unless renewed, seconds")
    controller: ControllerSettings = Field(description="Controller settings in force")
    timing: TimingOut = Field(description="Loop timing over the last ~1000 ticks")


class CommandOut(BaseModel):
    accepted: bool = True
    mode: str = Field(description="Loop mode right after the command")
    tick: int = Field(description="Tick in which the command took effect")
    cancelled_run_id: str | None = Field(None, description="Stop and e-stop: the live test run they cancelled")


class EstopOut(CommandOut):
    ticks_after_request: int = Field(description="Ticks started between receiving the request and the one "
                                                 "that applied it (1: the first tick after the request)")


class ZeroOut(CommandOut):
    encoders_zeroed: list[bool]
    encoder_counts: list[int]


class PathOut(BaseModel):
    """The traced tool-tip path, oldest point first; each point [t_s, x_in, y_in, z_in]."""

    fk: list[list[float]] = Field(description="Forward kinematics of the encoder angles: [t_s, x_in, y_in, z_in]")
    tracker: list[list[float]] = Field(description="Laser tracker measurements: [t_s, x_in, y_in, z_in]")
    capacity: int = Field(description="Most points kept per path; older ones are dropped")
    spacing_in: float = Field(description="A new point is recorded once the tip has moved this far, inches")


class HealthOut(BaseModel):
    status: Literal["ok", "degraded"]
    loop_running: bool
    tick: int
    mode: str


class ConfigOut(BaseModel):
    viewer_port: int | None = Field(description="Port of the viser 3D view on this host, or null if off")
    viewer_url: str | None
    loop_rate_hz: float
    seed: int
    version: str
    units: dict[str, str]
