"""The offline runner: controller, simulated arm and tracker in simulated time, as fast as the CPU goes.

It drives the same `ControlCycle` as the live loop: each tick reads the encoders, updates the
controller and writes the command, then steps the lab by one period (the plant in its own
1 ms substeps). Nothing waits on a clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from sim.arm import ArmConfig
from sim.kinematics import ArmParameters
from sim.lab import SimulatedLab

from .controller import ControllerSettings, StatusCode
from .cycle import ControlCycle, TickResult


@dataclass
class Trace:
    """Per-tick record of an offline run; arrays have one row per tick."""

    t_s: np.ndarray
    joints_rad: np.ndarray  # (N, 4) encoder angles
    counts: np.ndarray  # (N, 4) int
    tip_fk_in: np.ndarray  # (N, 3)
    tip_true_in: np.ndarray  # (N, 3) where the tip really was (tracker without noise)
    tip_tracker_in: np.ndarray  # (N, 3) the tracker's measurement, or NaN when not measured
    target_in: np.ndarray  # (N, 3), NaN when there is no Cartesian target
    velocity_rad_s: np.ndarray  # (N, 4) commanded
    status: list[str]

    def __len__(self) -> int:
        return len(self.t_s)


class _Recorder:
    def __init__(self, tracker: bool):
        self.rows: list[tuple] = []
        self.tracker = tracker

    def add(self, r: TickResult, true_tip, measured, target):
        out = r.output
        tip = out.tip_in if out is not None else (math.nan,) * 3
        self.rows.append((r.t, r.q_rad, r.counts, tip, true_tip, measured, target, r.velocity_rad_s,
                          r.status.code.value))

    def trace(self) -> Trace:
        nan3 = (math.nan,) * 3
        rows = self.rows
        col = lambda i, dtype=float: np.array([row[i] for row in rows], dtype=dtype)  # noqa: E731
        return Trace(t_s=col(0), joints_rad=col(1).reshape(-1, 4), counts=col(2, np.int64).reshape(-1, 4),
                     tip_fk_in=col(3).reshape(-1, 3), tip_true_in=col(4).reshape(-1, 3),
                     tip_tracker_in=np.array([row[5] if row[5] is not None else nan3 for row in rows]).reshape(-1, 3),
                     target_in=np.array([row[6] if row[6] is not None else nan3 for row in rows]).reshape(-1, 3),
                     velocity_rad_s=col(7).reshape(-1, 4), status=[row[8] for row in rows])


class OfflineRunner:
    """A fresh simulated lab under the console's control cycle, in simulated time."""

    def __init__(self, lab: SimulatedLab | None = None, seed: int = 0, arm_config: ArmConfig | None = None,
                 params: ArmParameters | None = None, settings: ControllerSettings | None = None):
        self.lab = lab or SimulatedLab(arm_config, seed=seed)
        self.cycle = ControlCycle(self.lab, params=params, settings=settings)

    @classmethod
    def ideal(cls, settings: ControllerSettings | None = None, **arm_overrides) -> "OfflineRunner":
        return cls(SimulatedLab.ideal(**arm_overrides), settings=settings)

    @property
    def time_s(self) -> float:
        return self.lab.time_s

    def tick(self) -> TickResult:
        dt = self.cycle.period_s
        result = self.cycle.tick(self.lab.time_s, dt)
        self.lab.step(dt)
        return result

    def run(self, seconds: float, record: bool = False, measure_tracker: bool = False,
            until: Callable[[TickResult], bool] | None = None) -> Trace | None:
        """Run for `seconds` of simulated time (or until `until(result)` is true).

        With record, returns a Trace; measure_tracker adds a tracker point of the tip each tick.
        """
        dt = self.cycle.period_s
        n = int(math.ceil(seconds / dt - 1e-9))
        rec = _Recorder(measure_tracker) if record else None
        cycle, lab, arm = self.cycle, self.lab, self.lab.arm
        for _ in range(n):
            result = cycle.tick(lab.time_s, dt)
            if rec is not None:
                true_tip = arm.true_point("tip")
                measured = tuple(lab.tracker.measure(true_tip)[0]) if measure_tracker else None
                target = cycle.controller.target_in
                rec.add(result, true_tip, measured, target)
            lab.step(dt)
            if until is not None and until(result):
                break
        return rec.trace() if rec is not None else None

    def run_until_settled(self, timeout_s: float, codes=(StatusCode.TARGET_REACHED,
                                                         StatusCode.JOINT_TARGET_REACHED),
                          hold_s: float = 0.0) -> bool:
        """Run until the status has been one of `codes` for `hold_s`; False on timeout."""
        dt = self.cycle.period_s
        held = 0.0
        values = {c.value for c in codes}
        settled = False

        def done(r: TickResult) -> bool:
            nonlocal held, settled
            held = held + dt if r.status.code.value in values else 0.0
            settled = held >= hold_s and r.status.code.value in values
            return settled

        self.run(timeout_s, until=done)
        return settled

    def start_at(self, pose_rad, timeout_s: float = 60.0) -> None:
        """Zero the encoders at the true zero, then drive the joints to `pose_rad` and let them settle.

        The way the thesis returns to a start pose (simple joint-level commands, 3.4.1). Raises
        RuntimeError if the joints do not settle within `timeout_s` of simulated time.
        """
        self.zero_at_true_zero()
        self.cycle.move_joints(pose_rad)
        if not self.run_until_settled(timeout_s, codes=(StatusCode.JOINT_TARGET_REACHED,), hold_s=0.2):
            raise RuntimeError(f"the joints did not settle at {pose_rad} within {timeout_s} s")

    def zero_at_true_zero(self) -> None:
        """Power the arm on at the true kinematic zero and zero the encoders there.

        A test and benchmark shortcut that stands in for a perfect encoder initialization.
        """
        self.lab.arm.power_on_at((0.0, 0.0, 0.0, 0.0))
        self.cycle.zero_encoders((1, 2, 3, 4))
