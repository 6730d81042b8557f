"""The simulated lab: kinematics, the simulated arm and the laser tracker.

No web, no threads, no wall clock: everything advances by an explicit time step and is
deterministic for a seed.
"""

from .arm import LINK_NESTS, NEST_NAMES, ArmConfig, SimulatedArm
from .errors import InvalidInput
from .kinematics import NOMINAL, ArmParameters
from .lab import SimulatedLab
from .tracker import BASE_NESTS, TABLE_3_1_STD_IN, LaserTracker

__all__ = ["ArmConfig", "SimulatedArm", "SimulatedLab", "LaserTracker", "ArmParameters", "NOMINAL",
           "InvalidInput", "NEST_NAMES", "LINK_NESTS", "BASE_NESTS", "TABLE_3_1_STD_IN"]
