"""The Station over the console's live control loop (app.live.LiveLoop).

Commands go to the control thread through `LiveLoop.call` and this thread waits for their
futures; waits poll the loop's immutable snapshots with real sleeps, so a sequence takes the
arm's real time and the arm moves in the 3D view as it runs. An e-stop or a fault seen in a
snapshot during a wait aborts the run (StationAborted) with the reason.

Used by the run manager's live runs, on their own thread in the server process; never on the
control thread itself (a wait there would stop the loop).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import TimeoutError as FutureTimeout

from ..controller import ControllerSettings
from ..live import LiveLoop, Snapshot
from sim.kinematics import ArmParameters

from .station import Station, StationError, StationState

COMMAND_TIMEOUT_S = 2.0  # a command the loop has not run by then means the loop is not running


def state_of_snapshot(s: Snapshot) -> StationState:
    return StationState(
        t_s=s.t_s, joints_rad=tuple(s.joints_rad), counts=tuple(s.encoder_counts), tip_fk_in=tuple(s.tool_fk_in),
        status=s.status_code, status_message=s.status_message, mode=s.mode,
        target_in=tuple(s.target_in) if s.target_in is not None else None,
        joint_target_rad=tuple(s.joint_target_rad) if s.joint_target_rad is not None else None,
        error_in=s.error_in, zeroed=tuple(s.encoders_zeroed), smr_nest=s.smr_nest, fault_message=s.fault_message)


class LiveStation(Station):
    poll_interval_s = 0.02
    live = True

    def __init__(self, loop: LiveLoop, command_timeout_s: float = COMMAND_TIMEOUT_S):
        super().__init__()
        self.loop = loop
        self.command_timeout_s = command_timeout_s

    def _do(self, fn):
        try:
            return self.loop.run(fn, timeout_s=self.command_timeout_s)
        except (TimeoutError, FutureTimeout):
            raise StationError(f"the control loop did not take the command within {self.command_timeout_s:g} s "
                               "(is it running?)") from None

    def state(self) -> StationState:
        return state_of_snapshot(self.loop.snapshot)

    def settings(self) -> ControllerSettings:
        return self.loop.snapshot.settings

    def parameters(self) -> ArmParameters:
        return self.loop.snapshot.params

    def _advance(self, seconds, until=None) -> bool:
        end = time.monotonic() + seconds
        token = self.cancel_token
        last_tick = -1
        while True:
            snap = self.loop.snapshot
            if snap.tick != last_tick:  # a new tick: look at it
                last_tick = snap.tick
                state = state_of_snapshot(snap)
                self._check_abort(state)
                if until is not None and until(state):
                    return True
            token.raise_if_cancelled()
            remaining = end - time.monotonic()
            if remaining <= 0:
                return False
            if not self.loop.running:
                raise StationError("the control loop stopped during the run")
            time.sleep(min(self.poll_interval_s, remaining) if math.isfinite(remaining) else self.poll_interval_s)
