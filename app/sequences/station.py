"""The Station: the one interface the lab sequences are written against.

Methods are blocking and coarse-grained, as an operator at the lab would work: "move there and
tell me when it has settled", "wait two seconds", "take 1000 tracker points". That fits both
ways of running a sequence:
- `OfflineStation` steps a fresh simulated lab under the console's ControlCycle as fast as the
  CPU goes: a wait of 2 s is 200 control ticks, done in a few milliseconds;
- a live station sends each command to the real-time loop through its queue and waits in real
  time, polling state snapshots, while the arm moves in the 3D view (app.sequences.live_station).

Every command is a function of the ControlCycle (`cycle.move_to(...)`, `cycle.lab.measure(n)`),
run where the cycle lives: directly offline, on the control thread live (`_do`). Waiting is the
other primitive (`_advance`). Everything else is built once here on those two, so both kinds
of station behave the same: the same settle rule, the same abort on an e-stop or fault, the same
cancellation checks.

Angles are radians and lengths inches here (the sequences convert their degree parameters).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, replace
from typing import Callable, TypeVar

import numpy as np

from sim.arm import NEST_NAMES, ArmConfig, SimulatedArm
from sim.errors import InvalidInput
from sim.kinematics import DEG, JOINT_COUNT, ArmParameters, tip_position

from ..controller import ControllerSettings
from ..cycle import CommandRefused, ControlCycle
from ..offline import OfflineRunner
from .base import CancelToken

T = TypeVar("T")
ABORT_MODES = ("estopped", "fault")
SETTLE_COUNTS = 2  # encoder counts of hold jitter allowed on top of the joint tolerance
SETTLE_TIP_FACTOR = 2.0  # tip FK error allowed, in target tolerances, while holding
STILL_COUNTS = 20  # a stopped joint moves less than this many counts (hold jitter) ...
STILL_S = 0.25  # ... over this long


class StationError(RuntimeError):
    """A station command could not be carried out (refused, or it did not settle in time)."""


class StationAborted(StationError):
    """The arm was e-stopped or faulted during the run; the run cannot go on."""


@dataclass(frozen=True)
class StationState:
    """What a sequence may know about the arm at one instant (encoder view, never the truth)."""

    t_s: float
    joints_rad: tuple[float, ...]  # encoder angles
    counts: tuple[int, ...]
    tip_fk_in: tuple[float, ...]  # FK of the encoder angles with the controller's parameters
    status: str  # app.controller.StatusCode value
    status_message: str
    mode: str  # app.cycle.LoopMode
    target_in: tuple[float, ...] | None
    joint_target_rad: tuple[float, ...] | None
    error_in: float | None  # distance from the FK tip to the Cartesian target
    zeroed: tuple[bool, ...]
    smr_nest: str
    fault_message: str | None = None


def state_of_cycle(cycle: ControlCycle) -> StationState:
    """A StationState from the cycle's last tick (call where the cycle lives)."""
    last = cycle.last
    c = cycle.controller
    q = tuple(cycle.q_rad)
    if last is not None and last.output is not None:
        tip, error = tuple(last.output.tip_in), last.output.error_in
    else:
        tip, error = tip_position(c.params, q), None
    status = last.status if last is not None else None
    return StationState(
        t_s=float(cycle.t if last is not None else cycle.lab.time_s), joints_rad=q,
        counts=tuple(cycle.counts), tip_fk_in=tip,
        status=status.code.value if status else "idle", status_message=status.message if status else "",
        mode=cycle.mode, target_in=tuple(c.target_in) if c.target_in is not None else None,
        joint_target_rad=tuple(c.joint_target_rad) if c.joint_target_rad is not None and c.mode == "joint"
        else None,
        error_in=error, zeroed=tuple(cycle.zeroed), smr_nest=cycle.lab.smr_nest,
        fault_message=cycle.fault_message)


def angle_bar_points(config: ArmConfig) -> dict[str, tuple[float, float, float]]:
    """Where each SMR nest truly is with every link at its kinematic zero (3.2.3).

    The thesis recorded these once, right after zeroing the encoders against the angle bar,
    and drove the nests back to them at every power-on. The simulated lab's equivalent is the
    arm's true geometry at zero link angles.
    """
    arm = SimulatedArm(replace(config, power_on_pose_rad=(0.0,) * JOINT_COUNT))
    return {nest: arm.true_point(nest) for nest in NEST_NAMES}


def settle_tolerances(params: ArmParameters, settings: ControllerSettings) -> tuple[tuple[float, ...], float]:
    """(per-joint angle tolerance rad, tip tolerance in) within which a hold counts as settled.

    The controller's own 'reached' status flickers at a count of drive jitter, so a settled
    hold allows a couple of counts on top of the joint tolerance, and twice the tip tolerance.
    """
    cpr = params.encoder_counts_per_rev
    joint = tuple(settings.joint_tolerance_deg * DEG + SETTLE_COUNTS * 2 * math.pi / c for c in cpr)
    return joint, SETTLE_TIP_FACTOR * settings.target_tolerance_in


def is_settled(state: StationState, joint_tol_rad, tip_tol_in: float) -> bool:
    """True when the arm holds its joint target, its Cartesian target, or is idle."""
    if state.mode == "joint_moving" and state.joint_target_rad is not None:
        return all(abs(q - t) <= tol for q, t, tol in zip(state.joints_rad, state.joint_target_rad, joint_tol_rad))
    if state.mode == "moving":
        return state.error_in is not None and state.error_in <= tip_tol_in
    return state.mode == "idle"


def _describe(state: StationState) -> str:
    extra = f", tip error {state.error_in:.5f} in" if state.error_in is not None else ""
    return f"mode {state.mode}, status {state.status}{extra}"


class Station(ABC):
    """The arm, its controller and the tracker, as a sequence sees them."""

    poll_interval_s = 0.05  # how often waits look at the state
    live = False  # True when the station drives the console's arm in real time

    def __init__(self):
        self.cancel_token = CancelToken()

    def bind_cancel(self, token: CancelToken) -> None:
        self.cancel_token = token

    def check_cancelled(self) -> None:
        self.cancel_token.raise_if_cancelled()

    # -- the two primitives each kind of station provides ---------------------------------------
    @abstractmethod
    def _do(self, fn: Callable[[ControlCycle], T]) -> T:
        """Run fn(cycle) where the cycle lives, between ticks, and return its value."""

    @abstractmethod
    def _advance(self, seconds: float, until: Callable[[StationState], bool] | None = None) -> bool:
        """Let `seconds` of arm time pass, or until `until(state)`; True if `until` was met.

        Checks the cancel token and raises StationAborted if the arm is e-stopped or faulted.
        """

    @abstractmethod
    def state(self) -> StationState:
        """The present state (encoder angles, FK tip, status, mode, target, error)."""

    def close(self) -> None:
        """Release what the station holds (nothing by default)."""

    # -- shared behaviour --------------------------------------------------------------------------
    def _check_abort(self, state: StationState) -> None:
        if state.mode in ABORT_MODES:
            if state.mode == "estopped":
                raise StationAborted("the emergency stop was pressed during the run; the run was aborted "
                                     "(the arm holds still; reset the e-stop before running again)")
            raise StationAborted(f"the arm faulted during the run: {state.fault_message or state.status_message}")

    def _command(self, fn: Callable[[ControlCycle], T]) -> T:
        self.cancel_token.raise_if_cancelled()
        try:
            return self._do(fn)
        except CommandRefused as exc:
            raise StationError(str(exc)) from exc

    def start_move_to(self, target_in) -> None:
        """Command a Cartesian move and return at once (move_to waits until the tip holds it).

        For experiments that watch the move while it runs: 3.4.1 cuts each move off by the
        tracker, and a bouncing tip in 3.4.3 never settles. A refused target is a StationError.
        """
        target = tuple(float(v) for v in target_in)
        self._command(lambda c: c.move_to(target))

    def settings(self) -> ControllerSettings:
        return self._do(lambda c: c.controller.settings)

    def parameters(self) -> ArmParameters:
        """The kinematic parameters the controller uses (the commanded point is FK of these)."""
        return self._do(lambda c: c.controller.params)

    def reference_nest_points(self) -> dict[str, tuple[float, float, float]]:
        """The nest points stored at the kinematic zero, once, with the angle bar (3.2.3)."""
        config = self._do(lambda c: c.lab.arm.config)  # computed here, not on the control thread
        return angle_bar_points(config)

    def wait(self, seconds: float) -> None:
        if not (math.isfinite(seconds) and seconds >= 0):
            raise InvalidInput("seconds", f"must be a finite, non-negative time, got {seconds!r}")
        self._advance(seconds)

    def wait_until_settled(self, timeout_s: float = 60.0, hold_s: float = 0.2) -> StationState:
        """Wait until the arm has held its target (or been idle) for `hold_s`; StationError on timeout."""
        settings, params = self.settings(), self.parameters()
        joint_tol, tip_tol = settle_tolerances(params, settings)
        since: list[float | None] = [None]

        def settled(s: StationState) -> bool:
            if not is_settled(s, joint_tol, tip_tol):
                since[0] = None
                return False
            if since[0] is None:
                since[0] = s.t_s
            return s.t_s - since[0] >= hold_s - 1e-9

        if not self._advance(timeout_s, settled):
            s = self.state()
            raise StationError(f"the arm did not settle within {timeout_s:g} s ({_describe(s)})")
        return self.state()

    def move_to(self, target_in, timeout_s: float = 60.0, hold_s: float = 0.2) -> StationState:
        """Cartesian move under inverse-Jacobian control; returns once the tip holds the target."""
        target = tuple(float(v) for v in target_in)
        self._command(lambda c: c.move_to(target))
        return self.wait_until_settled(timeout_s, hold_s)

    def move_joints(self, q_rad, timeout_s: float = 60.0, hold_s: float = 0.2) -> StationState:
        """Joint-level move to encoder angles `q_rad`; returns once every joint holds its target."""
        q = tuple(float(v) for v in q_rad)
        self._command(lambda c: c.move_joints(q))
        return self.wait_until_settled(timeout_s, hold_s)

    def stop(self, timeout_s: float = 10.0) -> StationState:
        """Controlled stop; returns once the arm is still.

        Still means mode idle, or (while the cycle still says 'stopping', which it can keep
        doing under drive hold jitter) no joint has moved more than STILL_COUNTS in STILL_S.
        """
        self._command(lambda c: c.stop())
        rad_per_count = tuple(2 * math.pi / c for c in self.parameters().encoder_counts_per_rev)
        window: list[StationState] = []

        def still(s: StationState) -> bool:
            if s.mode == "idle":
                return True
            window.append(s)
            while window and s.t_s - window[0].t_s > STILL_S + 1e-9:
                window.pop(0)
            if s.t_s - window[0].t_s < STILL_S - 0.06:
                return False
            return all(max(abs(w.joints_rad[j] - s.joints_rad[j]) for w in window) <= STILL_COUNTS * rad_per_count[j]
                       for j in range(JOINT_COUNT))

        if not self._advance(timeout_s, still):
            raise StationError(f"the arm did not come to rest within {timeout_s:g} s ({_describe(self.state())})")
        return self.state()

    def zero_encoders(self, joints=(1, 2, 3, 4)) -> None:
        joints = tuple(joints)
        self._command(lambda c: c.zero_encoders(joints))

    def configure(self, settings: ControllerSettings) -> None:
        self._command(lambda c: c.configure(settings))

    def set_parameters(self, params: ArmParameters) -> None:
        self._command(lambda c: c.set_parameters(params))

    # -- the tracker -------------------------------------------------------------------------------
    def place_smr(self, nest: str) -> None:
        """Put the SMR in a nest: 'tip', 'link1'-'link3' or 'base1'-'base4'."""
        self._command(lambda c: c.lab.place_smr(nest))

    def measure(self, n: int = 1) -> np.ndarray:
        """n tracker points of the SMR where it is now, (n, 3) inches."""
        return np.asarray(self._command(lambda c: c.lab.measure(n)))

    def start_distance_trigger(self, spacing_in: float = 0.01) -> None:
        """From now on the tracker reports a timestamped point every `spacing_in` of SMR travel."""
        self._command(lambda c: c.lab.start_distance_trigger(spacing_in))

    def drain_tracker_points(self) -> list[tuple[float, float, float, float]]:
        """(t_s, x_in, y_in, z_in) points the distance trigger reported since the last drain."""
        return self._command(lambda c: c.lab.tracker.drain())

    def stop_distance_trigger(self) -> list[tuple[float, float, float, float]]:
        """Stop the distance trigger; returns the points not yet drained."""
        return self._command(lambda c: c.lab.tracker.stop_distance_trigger())


class OfflineStation(Station):
    """A fresh simulated lab under the console's ControlCycle, in simulated time (app.offline)."""

    check_every_ticks = 5  # evaluate `until` and the cancel token every 50 ms of arm time

    def __init__(self, seed: int = 0, arm_config: ArmConfig | None = None,
                 settings: ControllerSettings | None = None, params: ArmParameters | None = None,
                 runner: OfflineRunner | None = None):
        super().__init__()
        self.runner = runner or OfflineRunner(seed=seed, arm_config=arm_config, params=params, settings=settings)
        self.cycle = self.runner.cycle
        self.lab = self.runner.lab
        self.runner.tick()  # one tick so the state has a status and an FK tip

    def _do(self, fn):
        return fn(self.cycle)

    def state(self) -> StationState:
        return state_of_cycle(self.cycle)

    def _advance(self, seconds, until=None) -> bool:
        dt = self.cycle.period_s
        n = int(math.ceil(seconds / dt - 1e-9))
        cycle, lab, token = self.cycle, self.lab, self.cancel_token
        cycle_tick, lab_step = cycle.tick, lab.step
        every = self.check_every_ticks
        if until is not None:
            s = self.state()
            self._check_abort(s)
            if until(s):
                return True
        for i in range(1, n + 1):
            cycle_tick(lab.time_s, dt)  # OfflineRunner.tick, inlined: this loop is the offline hot path
            lab_step(dt)
            if cycle.mode in ABORT_MODES:
                self._check_abort(self.state())
            if i % every == 0 or i == n:
                token.raise_if_cancelled()
                if until is not None and until(self.state()):
                    return True
        return False
