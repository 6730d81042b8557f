"""The simulated lab: one arm and one laser tracker, advanced together by explicit time steps."""

from __future__ import annotations

import numpy as np

from .arm import NEST_NAMES, ArmConfig, SimulatedArm
from .errors import InvalidInput
from .tracker import BASE_NESTS, TABLE_3_1_STD_IN, LaserTracker


class SimulatedLab:
    """Arm plus tracker. `step(dt)` is the only thing that moves time."""

    def __init__(self, arm_config: ArmConfig | None = None, seed: int = 0, tracker_noise_std_in=None):
        self.seed = seed
        self.arm = SimulatedArm(arm_config or ArmConfig.lab(seed), seed=seed)
        if tracker_noise_std_in is None:
            tracker_noise_std_in = (0.0, 0.0, 0.0) if self.arm.config.ideal else TABLE_3_1_STD_IN
        self.tracker = LaserTracker(tracker_noise_std_in, seed=seed)
        self.smr_nest = "tip"
        self._last_point = self.true_smr_point()

    @classmethod
    def ideal(cls, **arm_overrides) -> "SimulatedLab":
        return cls(ArmConfig.ideal_arm(**arm_overrides))

    @property
    def time_s(self) -> float:
        return self.arm.time_s

    def place_smr(self, nest: str) -> None:
        """Put the tracker's SMR in a nest: 'tip', 'link1'-'link3' or 'base1'-'base4'."""
        if nest not in NEST_NAMES and nest not in BASE_NESTS:
            raise InvalidInput("nest", f"unknown nest {nest!r}; nests are "
                                       f"{', '.join(NEST_NAMES + tuple(BASE_NESTS))}")
        self.smr_nest = nest
        self._last_point = self.true_smr_point()

    def true_smr_point(self) -> tuple[float, float, float]:
        if self.smr_nest in BASE_NESTS:
            return BASE_NESTS[self.smr_nest]
        return self.arm.true_point(self.smr_nest)

    def measure(self, n: int = 1) -> np.ndarray:
        """n tracker points of the SMR where it is now, (n, 3) inches."""
        return self.tracker.measure(self.true_smr_point(), n)

    def start_distance_trigger(self, spacing_in: float = 0.01) -> None:
        self.tracker.start_distance_trigger(self.true_smr_point(), spacing_in)

    def step(self, dt: float) -> None:
        t0 = self.arm.time_s
        self.arm.step(dt)
        if self.tracker.spacing_in is not None:
            p1 = self.true_smr_point()
            self.tracker.observe(t0, self._last_point, self.arm.time_s, p1)
            self._last_point = p1
