"""The inverse-Jacobian controller of the thesis (equation 2.13), as pure code.

No threads, no I/O, no clock: `Controller.update(t, dt, q)` turns joint angles into joint
velocity commands and a status. The live loop and the offline runner both call it, so the
control law exists once.

Control law (2.13):  theta_dot = k * J^+ (P_desired - P_current) / dt, with P_current the forward
kinematics of the encoder angles and J^+ = J^T (J J^T)^-1 by default.

Jacobian update policy (3.4.3): every tick, or only when the tip has moved more than a spatial
interval since the last update. Between updates the controller holds either
- "velocity": the whole joint velocity command computed at the last update, or
- "inverse": only the inverse Jacobian, applied each tick to the current position error.
Holding the whole velocity command is what reproduces the thesis's bounce (Figure 3.17): the
tip keeps its last velocity through the target until it has travelled another interval, then
turns back, so it hovers around the target at an amplitude that grows with the interval.
Holding only the inverse keeps the error feedback alive every tick and converges. Verified by
simulation on the ideal arm (a 3.9 in move, gains 0.01 and 0.03, intervals 0.006 to 6 in; the
figures are in the README and tests/test_offline.py checks them): holding the velocity, the tip
still wanders 3e-3 / 4e-2 / 0.35 / 1.7 / 2.7 in from the target after 50 s at intervals of
0.006 / 0.05 / 0.5 / 2 / 6 in, while holding the inverse it settles to ~1e-4 in (the encoder
resolution) at every interval. Line tracking on the way stays within ~0.04 in up to 0.5 in,
as the thesis found. So "velocity" is what the thesis ran, and the default for the spatial
policy.

Limits: every velocity, from a Cartesian move, a joint move or a jog, goes through the same
pure helpers below: joint velocity limits scale the whole vector (so the Cartesian direction
is kept), so does the per-tick change of the command (joint_accel_limit_deg_s2; left to the
drives' own per-joint acceleration limits, the joint that must speed up most lags and the tip
leaves its line by ~2 % of a 4 in move), joints decelerate before their position limits, and
Cartesian commands slow approaching the stretched-out singularity (but never when moving away
from it, so the arm can always be jogged out; joint-level commands do not invert J and are not
slowed there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from sim.errors import InvalidInput, finite_vector
from sim.kinematics import (DEG, JOINT_COUNT, ArmParameters, condition_number, gram, tip_and_jacobian,
                            tip_position)

Vec = tuple[float, ...]


# -- status codes -------------------------------------------------------------------------------
class StatusCode(str, Enum):
    """What the controller is doing, each with one sentence for the operator (MoveIt Servo style)."""

    IDLE = "idle"
    MOVING = "moving"
    TARGET_REACHED = "target_reached"
    JOINT_MOVING = "joint_moving"
    JOINT_TARGET_REACHED = "joint_target_reached"
    JOGGING = "jogging"
    VELOCITY_LIMITED = "velocity_limited"
    DECELERATE_FOR_JOINT_LIMIT = "decelerate_for_joint_limit"
    HALT_FOR_JOINT_LIMIT = "halt_for_joint_limit"
    DECELERATE_FOR_SINGULARITY = "decelerate_for_singularity"
    HALT_FOR_SINGULARITY = "halt_for_singularity"
    TARGET_UNREACHABLE = "target_unreachable"
    STOPPING = "stopping"
    ENCODERS_NOT_ZEROED = "encoders_not_zeroed"
    ESTOPPED = "estopped"
    FAULT = "fault"
    INITIALIZING = "initializing"


STATUS_MESSAGES: dict[StatusCode, str] = {
    StatusCode.IDLE: "No motion command; the drives hold the present position.",
    StatusCode.MOVING: "Moving the tool tip toward the target under inverse-Jacobian control.",
    StatusCode.TARGET_REACHED: "The tool tip is within tolerance of the target; still servoing to hold it.",
    StatusCode.JOINT_MOVING: "Moving the joints toward the commanded joint angles.",
    StatusCode.JOINT_TARGET_REACHED: "The joints are at the commanded angles and holding.",
    StatusCode.JOGGING: "Jogging while the command is renewed; it stops by itself when renewals stop.",
    StatusCode.VELOCITY_LIMITED: "Joint velocities were scaled down to their limits; the direction is kept.",
    StatusCode.DECELERATE_FOR_JOINT_LIMIT: "Slowing down: a joint is approaching its position limit.",
    StatusCode.HALT_FOR_JOINT_LIMIT: "Halted: a joint is at its position limit; move it back the other way.",
    StatusCode.DECELERATE_FOR_SINGULARITY: "Slowing down: the arm is approaching the stretched-out singularity.",
    StatusCode.HALT_FOR_SINGULARITY: "Halted at the stretched-out singularity; jog back toward the base to continue.",
    StatusCode.TARGET_UNREACHABLE: "The target cannot be reached within the joint limits.",
    StatusCode.STOPPING: "Stopping: the drives are decelerating to zero velocity.",
    StatusCode.ENCODERS_NOT_ZEROED: "Cartesian moves need every encoder zeroed first (zero or initialize the encoders).",
    StatusCode.ESTOPPED: "Emergency stop latched: nothing moves until reset.",
    StatusCode.FAULT: "Protective stop after a fault: nothing moves until reset.",
    StatusCode.INITIALIZING: "Initializing the encoders with the tracker, one joint at a time.",
}

_JOINT_LIMIT_MESSAGES = {
    (code, j): f"{STATUS_MESSAGES[code][:-1]} (joint {j + 1})."
    for code in (StatusCode.DECELERATE_FOR_JOINT_LIMIT, StatusCode.HALT_FOR_JOINT_LIMIT)
    for j in range(JOINT_COUNT)
}


@dataclass(frozen=True, slots=True)
class Status:
    code: StatusCode
    message: str

    @classmethod
    def of(cls, code: StatusCode, joint: int | None = None) -> "Status":
        """The status for `code` (naming `joint`, 0-based, for the joint-limit codes).

        Real-time safe: returns shared immutable instances built at import.
        """
        if joint is not None:
            cached = _JOINT_STATUSES.get((code, joint))
            if cached is not None:
                return cached
        return _STATUSES[code]


_STATUSES = {code: Status(code, STATUS_MESSAGES[code]) for code in StatusCode}
_JOINT_STATUSES = {key: Status(key[0], message) for key, message in _JOINT_LIMIT_MESSAGES.items()}


# -- settings -------------------------------------------------------------------------------------
Inversion = Literal["pseudoinverse", "damped", "transpose"]
UpdatePolicy = Literal["every_tick", "spatial"]
SpatialHold = Literal["velocity", "inverse"]

HARDWARE_MAX_JOINT_SPEED_DEG_S = 30.0


class ControllerSettings(BaseModel):
    """Controller settings in force; every value checked here, with a message naming it."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    gain: float = Field(0.01, gt=0.0, le=1.0, allow_inf_nan=False, strict=True,
                        description="k in equation 2.13 (dimensionless, per tick): the error shrinks at "
                                    "k * loop_rate_hz per second")
    inversion: Inversion = Field("pseudoinverse", description="How J is inverted: least squares "
                                 "J^T (J J^T)^-1 (2.10), damped least squares, or the transpose")
    damping_in: float = Field(0.05, ge=0.0, le=5.0, allow_inf_nan=False, strict=True,
                              description="Damping lambda of damped least squares, inches")
    jacobian_update: UpdatePolicy = Field("every_tick", description="Recompute the Jacobian every "
                                          "tick, or only after the tip moves spatial_interval_in (3.4.3)")
    spatial_interval_in: float = Field(0.5, gt=0.0, le=24.0, allow_inf_nan=False, strict=True,
                                       description="Tip travel between Jacobian updates for the spatial "
                                                   "policy, inches")
    spatial_hold: SpatialHold = Field("velocity", description="What the spatial policy holds between "
                                      "updates: the whole velocity command (reproduces the thesis's "
                                      "bounce) or only the inverse Jacobian")
    joint_velocity_limits_deg_s: tuple[float, float, float, float] = Field(
        (10.0, 10.0, 10.0, 10.0), description="Joint velocity limits, degrees per second (each at most "
                                              f"{HARDWARE_MAX_JOINT_SPEED_DEG_S:g}, the drives' maximum)")
    loop_rate_hz: float = Field(100.0, ge=10.0, le=1000.0, allow_inf_nan=False, strict=True,
                                description="Control loop rate, Hz")
    joint_gain_per_s: float = Field(4.0, gt=0.0, le=20.0, allow_inf_nan=False, strict=True,
                                    description="Proportional gain of joint-level moves, 1/s")
    target_tolerance_in: float = Field(0.001, gt=0.0, le=1.0, allow_inf_nan=False, strict=True,
                                       description="Distance at which a Cartesian target counts as reached, inches")
    # 0.005 deg is ~3 counts of joint 1 and ~11 of joints 2-4: a joint holding under its drive's
    # jitter (up to ~4 counts std on joint 4) still counts as there. 0.001 deg was below one
    # count of joint 1 (0.0015 deg), so a held joint flickered in and out of "reached".
    joint_tolerance_deg: float = Field(0.005, gt=0.0, le=5.0, allow_inf_nan=False, strict=True,
                                       description="Angle at which a joint target counts as reached, degrees")
    singularity_slowdown_condition: float = Field(60.0, gt=1.0, allow_inf_nan=False, strict=True,
                                                  description="Condition number of J at which motion toward "
                                                              "the singularity starts slowing")
    singularity_halt_condition: float = Field(400.0, gt=1.0, allow_inf_nan=False, strict=True,
                                              description="Condition number of J at which motion toward the "
                                                          "singularity stops")
    joint_limit_margin_deg: float = Field(1.0, ge=0.0, le=20.0, allow_inf_nan=False, strict=True,
                                          description="Soft limit inside each hard joint limit, degrees")
    joint_decel_deg_s2: float = Field(40.0, gt=0.0, le=60.0, allow_inf_nan=False, strict=True,
                                      description="Deceleration the controller plans with before a joint "
                                                  "limit, degrees per second squared")
    joint_accel_limit_deg_s2: float = Field(40.0, gt=0.0, le=60.0, allow_inf_nan=False, strict=True,
                                            description="Largest change of a joint's velocity command, degrees "
                                                        "per second squared: the whole vector is scaled to keep "
                                                        "it, so the tip starts off along its line (at most the "
                                                        "drives' 60)")

    @field_validator("joint_velocity_limits_deg_s", mode="before")
    @classmethod
    def _limits(cls, v):
        v = finite_vector("joint_velocity_limits_deg_s", v, JOINT_COUNT)
        for i, x in enumerate(v):
            if not 0.0 < x <= HARDWARE_MAX_JOINT_SPEED_DEG_S:
                raise ValueError(f"joint {i + 1}: {x:g} deg/s is outside (0, {HARDWARE_MAX_JOINT_SPEED_DEG_S:g}]")
        return v

    @model_validator(mode="after")
    def _cross_field(self):
        if self.singularity_halt_condition <= self.singularity_slowdown_condition:
            raise ValueError(f"singularity_halt_condition ({self.singularity_halt_condition:g}) must exceed "
                             f"singularity_slowdown_condition ({self.singularity_slowdown_condition:g})")
        return self

    @property
    def period_s(self) -> float:
        return 1.0 / self.loop_rate_hz


def settings_from(values, base: ControllerSettings | None = None) -> ControllerSettings:
    """Settings from a mapping of changes over `base` (defaults if None), refusing bad values as
    InvalidInput naming the first offending field and its value.

    Constructing ControllerSettings directly raises pydantic's ValidationError (a ValueError
    too, which FastAPI turns into a 422 naming the field); everything else in the controller and
    the cycle speaks InvalidInput, and this is the bridge between the two.
    """
    from pydantic import ValidationError

    if isinstance(values, ControllerSettings):
        return values
    try:
        merged = {**(base.model_dump() if base is not None else {}), **dict(values)}
        return ControllerSettings(**merged)
    except ValidationError as exc:
        first = exc.errors()[0]
        message = first["msg"].removeprefix("Value error, ")
        if first["loc"]:
            field = ".".join(str(part) for part in first["loc"])
            message = f"{message} (got {first.get('input')!r})"
        else:  # a rule across fields: its message starts with the field it blames, and the values
            field = message.split(" ", 1)[0] if message.split(" ", 1)[0] in ControllerSettings.model_fields \
                else "settings"
        raise InvalidInput(field, message) from None
    except TypeError as exc:
        raise InvalidInput("settings", f"expected a mapping of setting names to values ({exc})") from None


# -- pure helpers: one job each, each returns its result and what it did ----------------------------
def _gram_solve_direction(J, e, lam2: float, singular_below: float) -> Vec:
    """J^T (J J^T + lam2 I)^-1 e by the 3x3 adjugate; zeros when the determinant is below
    `singular_below` times the cube of the trace (a singular J J^T)."""
    m00, m01, m02, m11, m12, m22 = gram(J)
    m00, m11, m22 = m00 + lam2, m11 + lam2, m22 + lam2
    c00 = m11 * m22 - m12 * m12
    c01 = m02 * m12 - m01 * m22
    c02 = m01 * m12 - m02 * m11
    det = m00 * c00 + m01 * c01 + m02 * c02
    if det <= singular_below * (m00 + m11 + m22) ** 3:
        return (0.0, 0.0, 0.0, 0.0)
    c11 = m00 * m22 - m02 * m02
    c12 = m01 * m02 - m00 * m12
    c22 = m00 * m11 - m01 * m01
    e0, e1, e2 = e
    u0 = (c00 * e0 + c01 * e1 + c02 * e2) / det
    u1 = (c01 * e0 + c11 * e1 + c12 * e2) / det
    u2 = (c02 * e0 + c12 * e1 + c22 * e2) / det
    r0, r1, r2 = J
    return (r0[0] * u0 + r1[0] * u1 + r2[0] * u2, r0[1] * u0 + r1[1] * u1 + r2[1] * u2,
            r0[2] * u0 + r1[2] * u1 + r2[2] * u2, r0[3] * u0 + r1[3] * u1 + r2[3] * u2)


def least_squares_direction(J, e) -> Vec:
    """J^T (J J^T)^-1 e (2.10); zeros if J J^T is singular."""
    return _gram_solve_direction(J, e, 0.0, 1e-18)


def damped_least_squares_direction(J, e, damping: float) -> Vec:
    """J^T (J J^T + lambda^2 I)^-1 e: bounded joint speeds near a singularity (Buss 2004)."""
    return _gram_solve_direction(J, e, damping * damping, 0.0)


def transpose_direction(J, e) -> Vec:
    """alpha J^T e with Buss's step alpha = <e, J J^T e> / |J J^T e|^2 (exact along e's image)."""
    r0, r1, r2 = J
    g = tuple(r0[i] * e[0] + r1[i] * e[1] + r2[i] * e[2] for i in range(4))
    jg = (sum(r0[i] * g[i] for i in range(4)), sum(r1[i] * g[i] for i in range(4)),
          sum(r2[i] * g[i] for i in range(4)))
    den = jg[0] * jg[0] + jg[1] * jg[1] + jg[2] * jg[2]
    if den <= 0.0:
        return (0.0, 0.0, 0.0, 0.0)
    alpha = (e[0] * jg[0] + e[1] * jg[1] + e[2] * jg[2]) / den
    return tuple(alpha * gi for gi in g)


def invert(settings: ControllerSettings, J, e) -> Vec:
    if settings.inversion == "pseudoinverse":
        return least_squares_direction(J, e)
    if settings.inversion == "damped":
        return damped_least_squares_direction(J, e, settings.damping_in)
    return transpose_direction(J, e)


def scale_to_velocity_limits(v: Vec, limits_rad_s: Vec) -> tuple[Vec, float]:
    """Scale the whole vector so no joint exceeds its limit; returns (v, scale <= 1)."""
    worst = 0.0
    for i in range(4):
        r = abs(v[i]) / limits_rad_s[i]
        if r > worst:
            worst = r
    if worst <= 1.0:
        return v, 1.0
    s = 1.0 / worst
    return (v[0] * s, v[1] * s, v[2] * s, v[3] * s), s


def scale_for_joint_limits(q: Vec, v: Vec, lower: Vec, upper: Vec, decel_rad_s2: float,
                           ) -> tuple[Vec, float, int | None]:
    """Slow the whole vector so every joint moving toward a limit can stop before it.

    The allowed speed toward a limit at distance d is sqrt(2 a d); at or past the soft limit
    it is zero. Joints moving away from their limits are never restricted. Returns (v, scale,
    index of the joint that set the scale or None).
    """
    scale, joint = 1.0, None
    for i in range(4):
        vi = v[i]
        if vi > 0.0:
            d = upper[i] - q[i]
        elif vi < 0.0:
            d = q[i] - lower[i]
        else:
            continue
        allowed = math.sqrt(2.0 * decel_rad_s2 * d) if d > 0.0 else 0.0
        if allowed < abs(vi):
            s = allowed / abs(vi)
            if s < scale:
                scale, joint = s, i
    if scale >= 1.0:
        return v, 1.0, None
    return (v[0] * scale, v[1] * scale, v[2] * scale, v[3] * scale), scale, joint


def scale_for_acceleration(v: Vec, previous: Vec, max_change: float) -> tuple[Vec, float]:
    """Scale the whole vector so no joint's command changes by more than `max_change` per tick.

    Each drive limits its own acceleration; left to them, a joint that must speed up more than
    the others lags, and the tip leaves the line it was sent along. Scaling the whole vector by
    the largest s in [0, 1] with |s v_i - previous_i| <= max_change for every joint keeps the
    direction. Only speeding up is restricted: if no such s exists (a slow-down or reversal the
    limits below asked for), v is returned unscaled and the drives' own limits apply.
    """
    lo, hi = 0.0, 1.0
    for i in range(4):
        vi, pi = v[i], previous[i]
        if vi > 0.0:
            a, b = (pi - max_change) / vi, (pi + max_change) / vi
        elif vi < 0.0:
            a, b = (pi + max_change) / vi, (pi - max_change) / vi
        elif abs(pi) <= max_change:
            continue
        else:
            return v, 1.0
        if a > lo:
            lo = a
        if b < hi:
            hi = b
    if hi >= 1.0 or lo > hi:
        return v, 1.0
    s = hi
    return (v[0] * s, v[1] * s, v[2] * s, v[3] * s), s


def scale_for_singularity(params: ArmParameters, q: Vec, v: Vec, condition: float, slowdown: float,
                          halt: float, probe_s: float = 0.02) -> tuple[Vec, float]:
    """Slow motion toward the stretched-out singularity, never motion away from it.

    Like MoveIt Servo's check: between the slowdown and halt condition numbers the speed falls
    linearly to zero, but only if a short probe step along v raises the condition number.
    """
    if condition < slowdown:
        return v, 1.0
    probe = (q[0] + v[0] * probe_s, q[1] + v[1] * probe_s, q[2] + v[2] * probe_s, q[3] + v[3] * probe_s)
    _, Jp = tip_and_jacobian(params, probe)
    if condition_number(Jp) <= condition:
        return v, 1.0  # leaving the singularity
    if condition >= halt:
        return (0.0, 0.0, 0.0, 0.0), 0.0
    s = (halt - condition) / (halt - slowdown)
    return (v[0] * s, v[1] * s, v[2] * s, v[3] * s), s


# -- commands the controller follows --------------------------------------------------------------
Mode = Literal["idle", "cartesian", "joint", "jog_cartesian", "jog_joint"]


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """One tick's result: the velocity command, the status and what it was computed from."""

    velocity_rad_s: Vec
    status: Status
    tip_in: Vec  # FK of the joint angles
    condition: float  # condition number of J at q
    error_in: float | None  # distance to the Cartesian target, if any
    jacobian_updated: bool


ZERO4 = (0.0, 0.0, 0.0, 0.0)


class Controller:
    """The control law with its few pieces of state (the target, the held Jacobian)."""

    def __init__(self, params: ArmParameters, settings: ControllerSettings | None = None):
        self.params = params
        self.settings = settings or ControllerSettings()
        self._prepare()
        self.mode: Mode = "idle"
        self.target_in: Vec | None = None
        self.joint_target_rad: Vec | None = None
        self.jog_velocity: Vec = ZERO4  # in/s for cartesian jog, rad/s for joint jog
        self._held_J = None
        self._held_velocity: Vec = ZERO4
        self._p_at_update: Vec | None = None
        self.jacobian_updates = 0
        self.last_velocity: Vec = ZERO4  # the previous update's command, for the acceleration limit

    def _prepare(self) -> None:
        s, p = self.settings, self.params
        self._vlimits = tuple(v * DEG for v in s.joint_velocity_limits_deg_s)
        self._soft_lower, self._soft_upper = soft_limits_rad(p, s)
        self._decel = s.joint_decel_deg_s2 * DEG
        self._rate_factor = s.gain * s.loop_rate_hz  # k / dt with dt the nominal period
        self._joint_tol = s.joint_tolerance_deg * DEG
        self._max_change = s.joint_accel_limit_deg_s2 * DEG * s.period_s

    # -- configuration (between ticks) --
    def configure(self, settings: ControllerSettings) -> None:
        self.settings = settings
        self._prepare()
        self._forget_jacobian()

    def set_parameters(self, params: ArmParameters) -> None:
        """Use other kinematic parameters (after a calibration, or to revert one)."""
        self.params = params
        self._prepare()
        self._forget_jacobian()

    def _forget_jacobian(self) -> None:
        self._held_J = None
        self._p_at_update = None
        self._held_velocity = ZERO4

    # -- commands --
    def move_to(self, target_in) -> None:
        """Cartesian target; the caller has checked it is reachable (sim.kinematics.check_reachable)."""
        self.target_in = finite_vector("target_in", target_in, 3)
        self.mode = "cartesian"
        self._forget_jacobian()

    def move_joints(self, q_rad) -> None:
        q = finite_vector("joints_rad", q_rad, JOINT_COUNT)
        check_joint_target(self.params, self.settings, q)
        self.joint_target_rad = q
        self.target_in = None
        self.mode = "joint"

    def jog_cartesian(self, velocity_in_s) -> None:
        self.jog_velocity = finite_vector("velocity_in_s", velocity_in_s, 3)
        self.target_in = None
        self.mode = "jog_cartesian"

    def jog_joint(self, velocity_rad_s) -> None:
        self.jog_velocity = finite_vector("velocity_rad_s", velocity_rad_s, JOINT_COUNT)
        self.target_in = None
        self.mode = "jog_joint"

    def stop(self) -> None:
        """Drop the target and any jog; the next update commands zero velocity."""
        self.last_velocity = ZERO4
        self.mode = "idle"
        self.target_in = None
        self.joint_target_rad = None
        self.jog_velocity = ZERO4
        self._forget_jacobian()

    # -- the control law --
    def update(self, t: float, dt: float, q) -> ControlOutput:
        """One tick: joint angles (rad, from the encoders) in, joint velocity command out.

        Real-time safe: no allocation beyond small tuples, no I/O. `dt` is the nominal period
        the gain is defined against; `t` is unused by the law and kept for the loop contract.
        """
        p = self.params
        tip, J = tip_and_jacobian(p, q)
        condition = condition_number(J)
        mode = self.mode
        error = None
        updated = False
        if mode == "idle":
            self.last_velocity = ZERO4
            return ControlOutput(ZERO4, Status.of(StatusCode.IDLE), tip, condition, None, False)
        if mode == "cartesian":
            target = self.target_in
            e = (target[0] - tip[0], target[1] - tip[1], target[2] - tip[2])
            error = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            v, updated = self._cartesian_command(tip, J, e)
            nominal = StatusCode.TARGET_REACHED if error <= self.settings.target_tolerance_in else StatusCode.MOVING
        elif mode == "joint":
            g = self.settings.joint_gain_per_s
            qt = self.joint_target_rad
            dq = (qt[0] - q[0], qt[1] - q[1], qt[2] - q[2], qt[3] - q[3])
            v = (g * dq[0], g * dq[1], g * dq[2], g * dq[3])
            reached = max(abs(x) for x in dq) <= self._joint_tol
            nominal = StatusCode.JOINT_TARGET_REACHED if reached else StatusCode.JOINT_MOVING
        elif mode == "jog_cartesian":
            v = invert(self.settings, J, self.jog_velocity)
            nominal = StatusCode.JOGGING
        else:
            v = self.jog_velocity
            nominal = StatusCode.JOGGING
        # Only Cartesian commands invert J; joint-level moves and joint jogs are as safe at the
        # stretched-out pose as anywhere (the thesis's baseline test starts there), so only
        # velocity and joint position limits apply to them.
        v, status = self.limit(q, v, condition, nominal,
                               check_singularity=mode in ("cartesian", "jog_cartesian"))
        self.last_velocity = v
        return ControlOutput(v, status, tip, condition, error, updated)

    def _cartesian_command(self, tip, J, e) -> tuple[Vec, bool]:
        s = self.settings
        k = self._rate_factor
        if s.jacobian_update == "every_tick":
            d = invert(s, J, e)
            return (k * d[0], k * d[1], k * d[2], k * d[3]), True
        p0 = self._p_at_update
        moved = (math.sqrt((tip[0] - p0[0]) ** 2 + (tip[1] - p0[1]) ** 2 + (tip[2] - p0[2]) ** 2)
                 if p0 is not None else math.inf)
        updated = moved > s.spatial_interval_in or self._held_J is None
        if updated:
            self._held_J = J
            self._p_at_update = tip
            self.jacobian_updates += 1
            if s.spatial_hold == "velocity":
                d = invert(s, J, e)
                self._held_velocity = (k * d[0], k * d[1], k * d[2], k * d[3])
        if s.spatial_hold == "velocity":
            return self._held_velocity, updated
        d = invert(s, self._held_J, e)
        return (k * d[0], k * d[1], k * d[2], k * d[3]), updated

    def limit(self, q, v, condition: float, nominal: StatusCode, check_singularity: bool = True,
              ) -> tuple[Vec, Status]:
        """The one limit pipeline for every command: velocity, joint position, singularity."""
        status = Status.of(nominal)
        v, s_vel = scale_to_velocity_limits(v, self._vlimits)
        if s_vel < 1.0 and nominal in (StatusCode.MOVING, StatusCode.JOINT_MOVING):
            status = Status.of(StatusCode.VELOCITY_LIMITED)
        if check_singularity:
            st = self.settings
            v, s_sing = scale_for_singularity(self.params, q, v, condition, st.singularity_slowdown_condition,
                                              st.singularity_halt_condition)
            if s_sing < 1.0:
                status = Status.of(StatusCode.HALT_FOR_SINGULARITY if s_sing == 0.0
                                   else StatusCode.DECELERATE_FOR_SINGULARITY)
        v, _ = scale_for_acceleration(v, self.last_velocity, self._max_change)
        v, s_lim, joint = scale_for_joint_limits(q, v, self._soft_lower, self._soft_upper, self._decel)
        if joint is not None:
            status = Status.of(StatusCode.HALT_FOR_JOINT_LIMIT if s_lim == 0.0
                               else StatusCode.DECELERATE_FOR_JOINT_LIMIT, joint)
        return v, status


def soft_limits_rad(params: ArmParameters, settings: ControllerSettings) -> tuple[Vec, Vec]:
    """The limits the controller keeps to: each hard limit less the margin."""
    m = settings.joint_limit_margin_deg * DEG
    return (tuple(v + m for v in params.joint_lower_rad), tuple(v - m for v in params.joint_upper_rad))


def check_joint_target(params: ArmParameters, settings: ControllerSettings, q_rad, field: str = "joints_deg"):
    """Refuse a joint target outside the soft limits, naming the joint and the limits in degrees."""
    q = finite_vector(field, q_rad, JOINT_COUNT)
    lower, upper = soft_limits_rad(params, settings)
    for i in range(JOINT_COUNT):
        if not lower[i] - 1e-12 <= q[i] <= upper[i] + 1e-12:
            raise InvalidInput(f"{field}[{i}]", f"joint {i + 1} target {q[i] / DEG:.4f} deg is outside its "
                                                f"limits {lower[i] / DEG:.1f} to {upper[i] / DEG:.1f} deg")
    return q


def kinematic_step(params: ArmParameters, q0, target) -> tuple[Vec, Vec]:
    """One inverse-Jacobian calculation (3.4.2, eq. 3.2): theta_0 + J^+(theta_0)(P_d - P_0).

    Returns (theta_calculated, FK of theta_calculated).
    """
    p0, J = tip_and_jacobian(params, q0)
    d = least_squares_direction(J, (target[0] - p0[0], target[1] - p0[1], target[2] - p0[2]))
    q = tuple(q0[i] + d[i] for i in range(4))
    return q, tip_position(params, q)
