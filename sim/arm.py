"""The simulated arm: the "true" robot that the controller only sees through its encoders.

What it models, and why (thesis 3.2.3, 3.3, 4.1):
- four drives, each a PI velocity loop with acceleration and velocity limits (sim.drives), and a
  disturbance torque that makes the drive hold jitter by about a count, as the Elmo drives did;
- hard position limits (mechanical stops): the shaft stops there, whatever is commanded;
- incremental encoders on the output shafts, read as integer counts that start at 0 wherever
  the arm happens to be at power-on (a few degrees from the kinematic zero by default);
- true kinematic parameters that differ from the nominal ones by a seeded amount;
- hysteresis between shaft and link (a play of a few microradians the encoders cannot see);
- pose-dependent link compliance: the links sag under their own weight, more at long reach.

Time only moves in `step(dt)`, in fixed plant substeps; a remainder shorter than a substep is
carried to the next call, so a late caller still gets the right physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .drives import DriveBank, DriveTuning, disturbance_sigma
from .errors import InvalidInput, finite_vector
from .kinematics import (DEG, JOINT_COUNT, NOMINAL, ArmParameters, joint_origins, perturbed,
                         tip_position)

TWO_PI = 2.0 * math.pi
MAX_BLOCK_SUBSTEPS = 64

# SMR nests on the links (3.2.3, Figure 3.6): (link index 1-3, distance along the link, lateral
# offset), in inches. The tool-tip nest is the tool tip itself.
LINK_NESTS = {"link1": (1, 4.5, 0.6), "link2": (2, 3.5, 0.6), "link3": (3, 2.0, 0.6)}
NEST_NAMES = ("link1", "link2", "link3", "tip")


@dataclass(frozen=True)
class ArmConfig:
    """Everything that makes one simulated arm: its true geometry, its defects, its drives."""

    nominal: ArmParameters = NOMINAL
    true: ArmParameters = NOMINAL
    power_on_pose_rad: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    hold_jitter_counts: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)  # drive position-hold std
    hysteresis_rad: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)  # half-width of shaft-to-link play
    sag_in_per_in2: float = 0.0  # tip drop = sag * (distance from joint 1 axis)^2
    drives: tuple[DriveTuning, ...] = (DriveTuning(15.0), DriveTuning(20.0), DriveTuning(20.0),
                                       DriveTuning(25.0))
    plant_substep_s: float = 1e-3
    ideal: bool = False

    @classmethod
    def lab(cls, seed: int = 0, **overrides) -> "ArmConfig":
        """The lab's arm: its error budget matches the thesis's in magnitude (Tables 3.1-3.2, 3.3.3).

        Measured offline (tests/test_offline.py, README "Simulated lab and controller"): servo
        steady state ~1.4e-4 / 2.5e-4 / 0.9e-4 in std at the tip (Table 3.2: 3.4e-4 / 1.8e-4 /
        1.2e-4); baseline joint moves 1e-3..2e-2 in error, 1e-4..5e-4 in std (3.3.3); field of
        motion ~1e-2 in before calibration. Most of that is the perturbed geometry (sigma
        0.004 in), which a kinematic calibration can identify; the rest (sag, play, jitter)
        leaves ~3e-4..7e-4 in with the true geometry. The sag is 1.5e-6 in/in^2 (6e-4 in at full
        reach): 3e-6 left 1.2e-3 in of pose-dependent error no geometric calibration removes.
        """
        rng = np.random.default_rng([seed, 0xA5])
        true = perturbed(NOMINAL, rng, length_sigma_in=0.004)
        pose = tuple(float(v) for v in rng.uniform(-3.0, 3.0, JOINT_COUNT) * DEG)
        base = cls(nominal=NOMINAL, true=true, power_on_pose_rad=pose,
                   hold_jitter_counts=(0.6, 1.5, 1.5, 4.0), hysteresis_rad=(1e-5,) * 4,
                   sag_in_per_in2=1.5e-6)
        return replace(base, **overrides)

    @classmethod
    def ideal_arm(cls, **overrides) -> "ArmConfig":
        """True equals nominal, no noise, no hysteresis, no sag: the thesis's red simulated line."""
        return replace(cls(ideal=True), **overrides)


class SimulatedArm:
    """Drives, encoders and links of one arm. Deterministic for a seed; stepped by explicit dt."""

    def __init__(self, config: ArmConfig | None = None, seed: int = 0):
        self.config = config or ArmConfig.lab(seed)
        cfg, p = self.config, self.config.true
        self._rng = np.random.default_rng([seed, 0x5EED])
        h = cfg.plant_substep_s
        cpr = p.encoder_counts_per_rev
        self._rad_per_count = tuple(TWO_PI / c for c in cpr)
        self._counts_per_rad = tuple(c / TWO_PI for c in cpr)
        sigmas = [disturbance_sigma(t, n * rpc, h)
                  for t, n, rpc in zip(cfg.drives, cfg.hold_jitter_counts, self._rad_per_count)]
        self._noisy = any(s > 0 for s in sigmas)
        self._bank = DriveBank(cfg.drives, sigmas, h)
        self._lower = p.joint_lower_rad
        self._upper = p.joint_upper_rad
        self._vmax = p.velocity_limit_rad_s
        # The reference ramps at the limit over the loop's worst-case acceleration gain, so the
        # shaft itself never accelerates harder than the limit (see DriveTuning).
        self._amax = tuple(a / t.acceleration_gain_bound for a, t in zip(p.accel_limit_rad_s2, cfg.drives))
        # State, joint-major: theta, omega, z per joint.
        self._state = np.zeros(3 * JOINT_COUNT)
        pose = finite_vector("power_on_pose_rad", cfg.power_on_pose_rad, JOINT_COUNT)
        self._state[0::3] = pose
        self._theta = list(pose)  # shaft angles as floats, for the per-tick reads
        self._ref = [0.0] * JOINT_COUNT
        self._command = [0.0] * JOINT_COUNT
        self._link = list(pose)
        self._count_base = [0] * JOINT_COUNT
        self._count_base = list(self._raw_counts())
        self._carry_s = 0.0
        self.time_s = 0.0
        self.at_hard_stop = [False] * JOINT_COUNT
        self._buf_inputs: dict[int, np.ndarray] = {}

    # -- hardware interface: read and write ---------------------------------------------
    def _raw_counts(self) -> tuple[int, ...]:
        th = self._theta
        c = self._counts_per_rad
        f = math.floor
        return (int(f(th[0] * c[0] + 0.5)), int(f(th[1] * c[1] + 0.5)), int(f(th[2] * c[2] + 0.5)),
                int(f(th[3] * c[3] + 0.5)))

    def read_encoders(self) -> tuple[int, int, int, int]:
        """Encoder counts on the output shafts (real-time safe)."""
        raw = self._raw_counts()
        b = self._count_base
        return raw[0] - b[0], raw[1] - b[1], raw[2] - b[2], raw[3] - b[3]

    def zero_encoders(self, joints=(1, 2, 3, 4)) -> None:
        """Make the counts of `joints` (numbered 1-4) read 0 at the present pose."""
        raw = self._raw_counts()
        for j in joints:
            if j not in (1, 2, 3, 4):
                raise InvalidInput("joints", f"joint {j!r} does not exist; joints are numbered 1-4")
            self._count_base[j - 1] = raw[j - 1]

    def write_velocity(self, command_rad_s) -> None:
        """Joint velocity command for the drives; refused whole if any value is not finite.

        Clamped to the drives' own velocity limits (the controller keeps to lower ones).
        """
        try:
            c0, c1, c2, c3 = command_rad_s
            finite = bool not in (type(c0), type(c1), type(c2), type(c3))
            v0, v1, v2, v3 = float(c0), float(c1), float(c2), float(c3)
            # x - x is 0.0 for every finite float and NaN for NaN and the infinities.
            finite = finite and v0 - v0 == 0.0 and v1 - v1 == 0.0 and v2 - v2 == 0.0 and v3 - v3 == 0.0
        except (TypeError, ValueError):
            finite = False
        if not finite:
            finite_vector("velocity_command_rad_s", command_rad_s, JOINT_COUNT)  # raises, naming the value
            raise InvalidInput("velocity_command_rad_s", f"expected 4 finite numbers, got {command_rad_s!r}")
        m = self._vmax
        self._command = [min(max(v0, -m[0]), m[0]), min(max(v1, -m[1]), m[1]),
                         min(max(v2, -m[2]), m[2]), min(max(v3, -m[3]), m[3])]

    # -- time -----------------------------------------------------------------------------
    def step(self, dt: float) -> int:
        """Advance by dt seconds in plant substeps; returns how many substeps ran."""
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise InvalidInput("dt", f"must be a finite, non-negative time step, got {dt!r}")
        h = self.config.plant_substep_s
        total = self._carry_s + dt
        n = int(total / h + 1e-9)
        self._carry_s = total - n * h
        done = 0
        while done < n:
            block = min(n - done, MAX_BLOCK_SUBSTEPS)
            self._advance(block)
            done += block
        return n

    def _advance(self, n: int) -> None:
        J = JOINT_COUNT
        h = self.config.plant_substep_s
        _, end = self._bank.lifted(n)
        inputs = self._buf_inputs.get(n)
        if inputs is None:
            inputs = self._buf_inputs[n] = np.zeros(5 * J + n * J)
        r0 = self._ref
        amax, cmd = self._amax, self._command
        span = n * h
        a0, a1, a2, a3 = amax[0] * span, amax[1] * span, amax[2] * span, amax[3] * span
        r1 = [r0[0] + min(max(cmd[0] - r0[0], -a0), a0), r0[1] + min(max(cmd[1] - r0[1], -a1), a1),
              r0[2] + min(max(cmd[2] - r0[2], -a2), a2), r0[3] + min(max(cmd[3] - r0[3], -a3), a3)]
        inputs[:3 * J] = self._state
        inputs[3 * J:4 * J] = r0
        inputs[4 * J:5 * J] = r1
        if self._noisy:
            inputs[5 * J:] = self._rng.standard_normal(n * J)
        state = end @ inputs
        th = state[0::3].tolist()
        lower, upper = self._lower, self._upper
        for j in range(J):
            # An inelastic mechanical stop: the shaft rests there and the drive's hold resets.
            if th[j] < lower[j] or th[j] > upper[j]:
                th[j] = lower[j] if th[j] < lower[j] else upper[j]
                state[3 * j:3 * j + 3] = (th[j], 0.0, 0.0)
                self.at_hard_stop[j] = True
            elif self.at_hard_stop[j]:
                self.at_hard_stop[j] = False
        self._state = state
        self._theta = th
        self._ref = r1
        # Shaft-to-link play: the link follows the shaft only once the play is taken up.
        play = self.config.hysteresis_rad
        link = self._link
        for j in range(J):
            gap = th[j] - link[j]
            if gap > play[j]:
                link[j] = th[j] - play[j]
            elif gap < -play[j]:
                link[j] = th[j] + play[j]
        self.time_s += n * h

    def power_on_at(self, pose_rad) -> None:
        """Restart the arm at rest at `pose_rad` (true shaft angles), counts reading 0 there.

        Stands in for placing the arm by hand before power-on; tests and benchmarks use it to
        start from a known pose.
        """
        self._rest_at(finite_vector("pose_rad", pose_rad, JOINT_COUNT))
        self._count_base = list(self._raw_counts())

    def place_at(self, pose_rad) -> None:
        """Put the shafts at rest at `pose_rad`, the encoders counting on from where they were.

        A test shortcut for a long joint move that has settled: unlike power_on_at, the encoder
        zero is kept, so counts read the new pose relative to it.
        """
        pose = finite_vector("pose_rad", pose_rad, JOINT_COUNT)
        for j in range(JOINT_COUNT):
            if not self._lower[j] <= pose[j] <= self._upper[j]:
                raise InvalidInput(f"pose_rad[{j}]", f"{pose[j]!r} rad is beyond joint {j + 1}'s hard limits")
        self._rest_at(pose)

    def _rest_at(self, pose) -> None:
        self._state[:] = 0.0
        self._state[0::3] = pose
        self._theta = list(pose)
        self._ref = [0.0] * JOINT_COUNT
        self._command = [0.0] * JOINT_COUNT
        self._link = list(pose)
        self.at_hard_stop = [False] * JOINT_COUNT

    # -- truth, for the simulated tracker and for tests (the controller never calls these) ---
    @property
    def shaft_angles_rad(self) -> tuple[float, ...]:
        return tuple(self._theta)

    @property
    def shaft_velocities_rad_s(self) -> tuple[float, ...]:
        return tuple(float(v) for v in self._state[1::3])

    @property
    def link_angles_rad(self) -> tuple[float, ...]:
        return tuple(float(v) for v in self._link)

    def true_point(self, nest: str = "tip") -> tuple[float, float, float]:
        """Where an SMR in `nest` ('tip', 'link1', 'link2', 'link3') really is, in inches."""
        p = self.config.true
        q = self._link
        if nest == "tip":
            x, y, z = tip_position(p, q)
        elif nest in LINK_NESTS:
            link, along, lateral = LINK_NESTS[nest]
            x, y, z = _link_point(p, q, link, along, lateral)
        else:
            raise InvalidInput("nest", f"unknown nest {nest!r}; nests are {', '.join(NEST_NAMES)}")
        sag = self.config.sag_in_per_in2 * (x * x + y * y)
        return x, y, z - sag

    def true_joint_origins(self) -> np.ndarray:
        return joint_origins(self.config.true, self._link)


def _link_point(p: ArmParameters, q, link: int, along: float, lateral: float):
    L = p.link_lengths_in
    o = p.joint_offsets_rad
    angles = np.cumsum([q[0] + o[0], q[1] + o[1], q[2] + o[2]])
    x = y = 0.0
    for i in range(link - 1):
        x += L[i] * math.cos(angles[i])
        y += L[i] * math.sin(angles[i])
    a = angles[link - 1]
    x += along * math.cos(a) - lateral * math.sin(a)
    y += along * math.sin(a) + lateral * math.cos(a)
    return x, y, p.tool_height_in + 0.5  # link nests sit half an inch above the tool height


__all__ = ["ArmConfig", "SimulatedArm", "NEST_NAMES", "LINK_NESTS"]
