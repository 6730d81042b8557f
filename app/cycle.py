"""One control cycle, ros2_control style: read the encoders, update the controller, write.

`ControlCycle` owns what the live loop and the offline runner share: the controller, the
encoder-zeroed flags, the loop-level mode (e-stop latch, fault, jog timeout) and the commands
that change them. The live loop calls `tick` from its real-time thread with wall-clock time;
the offline runner calls it with simulated time. Neither has its own copy of the control law.

Commands are plain method calls; the live loop makes them on its own thread from a queue, so
nothing here is locked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from sim.errors import InvalidInput, finite_vector
from sim.kinematics import DEG, JOINT_COUNT, ArmParameters, check_reachable
from sim.lab import SimulatedLab

from .controller import (ZERO4, ControlOutput, Controller, ControllerSettings, Status, StatusCode,
                         check_joint_target, settings_from)

LoopMode = Literal["idle", "moving", "joint_moving", "jogging", "stopping", "estopped", "fault"]
STOPPED_SPEED_RAD_S = 0.01 * DEG  # below this on every joint the arm counts as still
STILL_WINDOW_S = 0.1  # ... over this window, allowing the drives' hold jitter
HOLD_JITTER_ALLOWANCE_COUNTS = 20


# Why the arm is in "fault" (every one a protective stop: zero velocity, drives powered, holding).
FAULT_KINDS = {
    "tick_exception": "an exception inside the control tick",
    "loop_exception": "an exception in the live loop around the tick",
    "encoder_non_finite": "an encoder reading that was not a finite number",
    "velocity_non_finite": "a non-finite velocity computed by the controller",
    "watchdog": "a control tick whose compute took longer than the watchdog limit",
}


def _finite4(v) -> bool:
    """All four values finite (x - x is NaN exactly for NaN and the infinities); cheap per tick."""
    return v[0] - v[0] == 0.0 and v[1] - v[1] == 0.0 and v[2] - v[2] == 0.0 and v[3] - v[3] == 0.0


class CommandRefused(InvalidInput):
    """A command that is well formed but not allowed now (e-stop latched, encoders not zeroed...)."""


@dataclass(frozen=True, slots=True)
class TickResult:
    t: float
    q_rad: tuple[float, ...]
    counts: tuple[int, ...]
    velocity_rad_s: tuple[float, ...]
    output: ControlOutput | None
    status: Status
    mode: str


class ControlCycle:
    """The shared read-update-write cycle over the simulated lab's arm."""

    def __init__(self, lab: SimulatedLab, params: ArmParameters | None = None,
                 settings: ControllerSettings | None = None):
        self.lab = lab
        self.arm = lab.arm
        self.controller = Controller(params or lab.arm.config.nominal, settings)
        cpr = self.arm.config.true.encoder_counts_per_rev
        self._rad_per_count = tuple(2.0 * math.pi / c for c in cpr)
        self.zeroed = [False] * JOINT_COUNT
        self.kinematics_source = "nominal"  # or the id of the calibration run whose parameters are in force
        self.mode: LoopMode = "idle"
        self.fault_message: str | None = None
        self.fault_kind: str | None = None  # what caused the fault: see FAULT_KINDS
        self.jog_deadline: float | None = None
        self.t = 0.0
        self.counts = self.arm.read_encoders()
        self.q_rad = self._angles(self.counts)
        self._prev_q = self.q_rad
        self._speed_ok_dt = 0.0
        self._still_anchor: tuple[float, ...] | None = None
        self._still_band_rad = tuple(STOPPED_SPEED_RAD_S * STILL_WINDOW_S + HOLD_JITTER_ALLOWANCE_COUNTS * r
                                     for r in self._rad_per_count)
        self.last: TickResult | None = None
        self.injected_fault: str | None = None  # test hook: "exception" or "nan_encoder"

    # -- the cycle ------------------------------------------------------------------------------
    def _angles(self, counts) -> tuple[float, ...]:
        r = self._rad_per_count
        return (counts[0] * r[0], counts[1] * r[1], counts[2] * r[2], counts[3] * r[3])

    def read(self) -> tuple[float, ...]:
        counts = self.arm.read_encoders()
        q = self._angles(counts)
        if self.injected_fault == "nan_encoder":
            self.injected_fault = None
            q = (math.nan, q[1], q[2], q[3])
        self.counts = counts
        return q

    def update(self, t: float, dt: float, q) -> tuple[tuple[float, ...], ControlOutput | None, Status]:
        if self.mode in ("estopped", "fault"):
            code = StatusCode.ESTOPPED if self.mode == "estopped" else StatusCode.FAULT
            return ZERO4, None, Status(code, self.fault_message or Status.of(code).message)
        if not _finite4(q):
            self.protective_stop(f"Encoder reading was not finite ({q!r}); the sensor or its wiring "
                                 "is suspect. Check the encoders, then reset.", "encoder_non_finite")
            return ZERO4, None, Status(StatusCode.FAULT, self.fault_message)
        if self.mode == "jogging" and self.jog_deadline is not None and t > self.jog_deadline:
            self.stop()
        if self.injected_fault == "exception":
            self.injected_fault = None
            raise RuntimeError("injected fault: exception inside the control tick")
        out = self.controller.update(t, dt, q)
        v = out.velocity_rad_s
        if not _finite4(v):
            self.protective_stop(f"The controller produced a non-finite velocity ({v!r}); nothing was "
                                 "sent to the drives. Reset to continue.", "velocity_non_finite")
            return ZERO4, out, Status(StatusCode.FAULT, self.fault_message)
        status = out.status
        if self.mode == "stopping":
            status = Status.of(StatusCode.STOPPING)
        return v, out, status

    def write(self, v) -> None:
        self.arm.write_velocity(v)

    def tick(self, t: float, dt: float) -> TickResult:
        """read(), update(), write() for one tick. An exception in update is a protective stop."""
        self.t = t
        q = self.read()
        try:
            v, out, status = self.update(t, dt, q)
        except Exception as exc:  # the loop must survive anything the control law does
            self.protective_stop(f"Exception in the control tick: {type(exc).__name__}: {exc}. "
                                 "The arm was stopped; reset to continue.", "tick_exception")
            v, out, status = ZERO4, None, Status(StatusCode.FAULT, self.fault_message)
        self.write(v)
        if math.isfinite(q[0]):
            self._track_stopping(q, dt)
        result = TickResult(t, q, self.counts, v, out, status, self.mode)
        self.last = result
        return result

    def _track_stopping(self, q, dt: float) -> None:
        """Leave "stopping" once every joint has stayed within a small band for a window.

        A displacement band over a window, not a per-tick speed, because the drives' position
        hold jitters by a few counts (joint 4 by about 4): a per-tick test would never see the
        arm as still.
        """
        self._prev_q = self.q_rad = q
        if self.mode != "stopping" or dt <= 0:
            return
        anchor = self._still_anchor
        band = self._still_band_rad
        if anchor is None or any(abs(q[i] - anchor[i]) > band[i] for i in range(JOINT_COUNT)):
            self._still_anchor = q
            self._speed_ok_dt = 0.0
            return
        self._speed_ok_dt += dt
        if self._speed_ok_dt >= STILL_WINDOW_S:
            self.mode = "idle"
            self._still_anchor = None

    # -- commands (between ticks, on the loop's thread) ---------------------------------------------
    def _require_motion_allowed(self) -> None:
        if self.mode == "estopped":
            raise CommandRefused("mode", "the emergency stop is latched; reset it first (POST /api/reset)")
        if self.mode == "fault":
            raise CommandRefused("mode", f"the arm is in a fault state: {self.fault_message} Reset first.")

    def move_to(self, target_in, checked: bool = False) -> None:
        self._require_motion_allowed()
        if not all(self.zeroed):
            missing = [j + 1 for j in range(JOINT_COUNT) if not self.zeroed[j]]
            raise CommandRefused("target_in", "Cartesian moves need every encoder zeroed; joint(s) "
                                              f"{missing} are not (zero or initialize the encoders)")
        target = tuple(target_in) if checked else check_reachable(self.controller.params, target_in)
        self.controller.move_to(target)
        self.mode = "moving"
        self.jog_deadline = None

    def move_joints(self, q_rad) -> None:
        self._require_motion_allowed()
        q = check_joint_target(self.controller.params, self.controller.settings, q_rad)
        self.controller.move_joints(q)
        self.mode = "joint_moving"
        self.jog_deadline = None

    def jog_cartesian(self, velocity_in_s, timeout_s: float) -> None:
        self._require_motion_allowed()
        if not all(self.zeroed):
            raise CommandRefused("mode", "Cartesian jogging needs every encoder zeroed; use joint jogging "
                                         "or zero the encoders first")
        self.controller.jog_cartesian(velocity_in_s)
        self.mode = "jogging"
        self.jog_deadline = self.t + timeout_s

    def jog_joint(self, velocity_rad_s, timeout_s: float) -> None:
        self._require_motion_allowed()
        self.controller.jog_joint(velocity_rad_s)
        self.mode = "jogging"
        self.jog_deadline = self.t + timeout_s

    def stop(self) -> None:
        """Controlled stop: drop the target and any jog, decelerate, keep the drives powered."""
        self.controller.stop()
        self.jog_deadline = None
        if self.mode not in ("estopped", "fault"):
            self.mode = "stopping"
            self._speed_ok_dt = 0.0
            self._still_anchor = None

    def estop(self) -> None:
        """Latched emergency stop: zero velocity from this tick on, until reset()."""
        self.controller.stop()
        self.jog_deadline = None
        if self.mode != "fault":
            self.mode = "estopped"
            self.fault_message = None
            self.fault_kind = None

    def protective_stop(self, message: str, kind: str = "tick_exception") -> None:
        """Fault: drop the target and any jog, zero velocity from this tick on, until reset()."""
        self.controller.stop()
        self.jog_deadline = None
        self.mode = "fault"
        self.fault_message = message
        self.fault_kind = kind

    @staticmethod
    def watchdog_message(compute_s: float, limit_s: float) -> str:
        return (f"Watchdog: a control tick took {compute_s * 1e3:.0f} ms, over the {limit_s * 1e3:.0f} ms "
                "limit, so its velocity command may have been in force too long. The arm was stopped; "
                "reset to continue.")

    def reset(self) -> None:
        """Clear an e-stop or a fault. Nothing resumes: the target and jog were dropped."""
        self.controller.stop()
        self.mode = "idle"
        self.fault_message = None
        self.fault_kind = None

    def zero_encoders(self, joints=(1, 2, 3, 4)) -> None:
        joints = tuple(joints) or (1, 2, 3, 4)
        for j in joints:
            if isinstance(j, bool) or j not in (1, 2, 3, 4):
                raise InvalidInput("joints", f"joint {j!r} does not exist; joints are numbered 1-4")
        if self.mode in ("moving", "joint_moving", "jogging"):
            raise CommandRefused("joints", "zeroing needs the arm still; stop it first")
        self.arm.zero_encoders(joints)
        for j in joints:
            self.zeroed[j - 1] = True
        self.counts = self.arm.read_encoders()
        self.q_rad = self._prev_q = self._angles(self.counts)
        self.controller.stop()

    def configure(self, settings) -> None:
        """New controller settings: a ControllerSettings, or a mapping of changes to the current
        ones (refused as InvalidInput naming the field)."""
        self.controller.configure(settings_from(settings, self.controller.settings))

    def set_parameters(self, params: ArmParameters, source: str = "nominal") -> None:
        """Kinematic parameters for the controller; `source` says where they came from."""
        self.controller.set_parameters(params)
        self.kinematics_source = source

    @property
    def period_s(self) -> float:
        return self.controller.settings.period_s


def joints_deg_to_rad(values, field: str = "joints_deg") -> tuple[float, ...]:
    return tuple(v * DEG for v in finite_vector(field, values, JOINT_COUNT))
