"""Kinematics of the four-joint confined-space arm, shared by the controller and the plant.

Frames and conventions (thesis 1, 2.2, 3.2.3): the base frame has its origin at the centre of
joint 1's circle on the base plate, z up. Joints 1-3 turn about axes parallel to z; joint 4
pitches the tool about the link-3 frame's y axis. At the zero pose links 1-3 lie along +x and
the tool tip sits at (L1 + L2 + L3 + L4, tool offset, tool height).

Lengths are inches and angles radians. The per-tick functions use plain floats and the math
module: for 3x4 matrices that is several times faster than numpy's per-call overhead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .errors import InvalidInput, finite_vector

JOINT_COUNT = 4
DEG = math.pi / 180.0

Vec3 = tuple[float, float, float]
Joints = tuple[float, float, float, float]
# Row-major 3x4 position Jacobian as a tuple of three rows.
Jacobian = tuple[tuple[float, float, float, float], tuple[float, float, float, float],
                 tuple[float, float, float, float]]


@dataclass(frozen=True)
class ArmParameters:
    """Geometry and drives of the arm. Defaults are the thesis's nominal values (REFERENCE.md)."""

    link_lengths_in: tuple[float, float, float] = (7.0, 6.0, 3.8)
    tip_length_in: float = 3.2  # joint 4 axis to tool tip
    tool_height_in: float = 2.46  # tool-tip nest above the base plate at the zero pose
    tool_offset_in: float = 0.125  # tool-tip nest from the z-x plane at the zero pose (thesis: not given)
    # Kinematic angle = encoder angle + offset; nominally zero, identified by calibration.
    joint_offsets_rad: Joints = (0.0, 0.0, 0.0, 0.0)
    joint_lower_rad: Joints = (-170 * DEG, -150 * DEG, -150 * DEG, -80 * DEG)
    joint_upper_rad: Joints = (170 * DEG, 150 * DEG, 150 * DEG, 80 * DEG)
    # What the drives can do; the controller's own (lower) limits are settings.
    velocity_limit_rad_s: Joints = (30 * DEG, 30 * DEG, 30 * DEG, 30 * DEG)
    accel_limit_rad_s2: Joints = (60 * DEG, 60 * DEG, 60 * DEG, 60 * DEG)
    gear_ratios: tuple[int, int, int, int] = (30, 100, 100, 100)
    encoder_counts_per_rev: tuple[int, int, int, int] = (240_000, 800_000, 800_000, 800_000)

    def __post_init__(self):
        for name in ("link_lengths_in", "joint_offsets_rad", "joint_lower_rad", "joint_upper_rad",
                     "velocity_limit_rad_s", "accel_limit_rad_s2"):
            n = 3 if name == "link_lengths_in" else JOINT_COUNT
            object.__setattr__(self, name, finite_vector(name, getattr(self, name), n))
        for name in ("tip_length_in", "tool_height_in", "tool_offset_in"):
            finite_vector(name, [getattr(self, name)], 1)
        if min(self.link_lengths_in) <= 0 or self.tip_length_in <= 0:
            raise InvalidInput("link_lengths_in", "link lengths must be positive")
        for j in range(JOINT_COUNT):
            if not self.joint_lower_rad[j] < self.joint_upper_rad[j]:
                raise InvalidInput(f"joint_lower_rad[{j}]", "must be below the upper limit")
            if self.velocity_limit_rad_s[j] <= 0 or self.accel_limit_rad_s2[j] <= 0:
                raise InvalidInput(f"velocity_limit_rad_s[{j}]", "limits must be positive")

    @property
    def reach_in(self) -> float:
        """Tip distance from joint 1 at the zero pose (20 in nominally)."""
        return sum(self.link_lengths_in) + self.tip_length_in

    def with_changes(self, **changes) -> "ArmParameters":
        return replace(self, **changes)

    # The parameters a calibration identifies, as one flat vector, and back.
    CALIBRATION_NAMES = ("L1_in", "L2_in", "L3_in", "L4_in", "tool_height_in", "tool_offset_in",
                         "offset1_rad", "offset2_rad", "offset3_rad", "offset4_rad")

    def calibration_vector(self) -> np.ndarray:
        return np.array([*self.link_lengths_in, self.tip_length_in, self.tool_height_in,
                         self.tool_offset_in, *self.joint_offsets_rad])

    def from_calibration_vector(self, v) -> "ArmParameters":
        v = [float(x) for x in v]
        return replace(self, link_lengths_in=tuple(v[0:3]), tip_length_in=v[3], tool_height_in=v[4],
                       tool_offset_in=v[5], joint_offsets_rad=tuple(v[6:10]))


NOMINAL = ArmParameters()


def tip_position(params: ArmParameters, q) -> Vec3:
    """Forward kinematics of the tool tip, p_base_tip, for joint angles q (radians)."""
    L1, L2, L3 = params.link_lengths_in
    L4, h, d = params.tip_length_in, params.tool_height_in, params.tool_offset_in
    o = params.joint_offsets_rad
    a1 = q[0] + o[0]
    a12 = a1 + q[1] + o[1]
    phi = a12 + q[2] + o[2]
    a4 = q[3] + o[3]
    cphi, sphi = math.cos(phi), math.sin(phi)
    r3 = L3 + L4 * math.cos(a4)
    return (L1 * math.cos(a1) + L2 * math.cos(a12) + r3 * cphi - d * sphi,
            L1 * math.sin(a1) + L2 * math.sin(a12) + r3 * sphi + d * cphi,
            h - L4 * math.sin(a4))


def tip_and_jacobian(params: ArmParameters, q) -> tuple[Vec3, Jacobian]:
    """Tool tip and the analytic 3x4 position Jacobian J_base = d p_base_tip / d q."""
    L1, L2, L3 = params.link_lengths_in
    L4, h, d = params.tip_length_in, params.tool_height_in, params.tool_offset_in
    o = params.joint_offsets_rad
    a1 = q[0] + o[0]
    a12 = a1 + q[1] + o[1]
    phi = a12 + q[2] + o[2]
    a4 = q[3] + o[3]
    c1, s1 = math.cos(a1), math.sin(a1)
    c12, s12 = math.cos(a12), math.sin(a12)
    cphi, sphi = math.cos(phi), math.sin(phi)
    c4, s4 = math.cos(a4), math.sin(a4)
    r3 = L3 + L4 * c4
    # Joint origins in the plane: joint 2 at (x2, y2), joint 3 at (x3, y3).
    x2, y2 = L1 * c1, L1 * s1
    x3, y3 = x2 + L2 * c12, y2 + L2 * s12
    x = x3 + r3 * cphi - d * sphi
    y = y3 + r3 * sphi + d * cphi
    z = h - L4 * s4
    # A planar joint at (xj, yj) moves the tip by (-(y - yj), x - xj) per radian.
    w = -L4 * s4
    J = ((-y, -(y - y2), -(y - y3), w * cphi),
         (x, x - x2, x - x3, w * sphi),
         (0.0, 0.0, 0.0, -L4 * c4))
    return (x, y, z), J


def tip_positions(params: ArmParameters, Q: np.ndarray) -> np.ndarray:
    """Vectorised tip_position for an (N, 4) array of joint angles; returns (N, 3)."""
    Q = np.asarray(Q, dtype=float) + np.asarray(params.joint_offsets_rad)
    L1, L2, L3 = params.link_lengths_in
    L4, h, d = params.tip_length_in, params.tool_height_in, params.tool_offset_in
    a1 = Q[..., 0]
    a12 = a1 + Q[..., 1]
    phi = a12 + Q[..., 2]
    a4 = Q[..., 3]
    r3 = L3 + L4 * np.cos(a4)
    x = L1 * np.cos(a1) + L2 * np.cos(a12) + r3 * np.cos(phi) - d * np.sin(phi)
    y = L1 * np.sin(a1) + L2 * np.sin(a12) + r3 * np.sin(phi) + d * np.cos(phi)
    z = h - L4 * np.sin(a4)
    return np.stack([x, y, z], axis=-1)


def joint_origins(params: ArmParameters, q) -> np.ndarray:
    """(6, 3) points for drawing: joint 1 to 4 origins at tool height, then the tool tip.

    Row 0 is the foot of joint 1 on the base plate, rows 1-4 the joint origins, row 5 the tip.
    """
    L1, L2, L3 = params.link_lengths_in
    h, d = params.tool_height_in, params.tool_offset_in
    o = params.joint_offsets_rad
    a1 = q[0] + o[0]
    a12 = a1 + q[1] + o[1]
    phi = a12 + q[2] + o[2]
    p1 = np.array([0.0, 0.0, h])
    p2 = p1 + [L1 * math.cos(a1), L1 * math.sin(a1), 0.0]
    p3 = p2 + [L2 * math.cos(a12), L2 * math.sin(a12), 0.0]
    p4 = p3 + [L3 * math.cos(phi) - d * math.sin(phi), L3 * math.sin(phi) + d * math.cos(phi), 0.0]
    return np.array([[0.0, 0.0, 0.0], p1, p2, p3, p4, tip_position(params, q)])


def gram(J: Jacobian) -> tuple[float, float, float, float, float, float]:
    """The symmetric 3x3 J J^T as (m00, m01, m02, m11, m12, m22)."""
    (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3) = J
    return (a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3, a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3,
            a0 * c0 + a1 * c1 + a2 * c2 + a3 * c3, b0 * b0 + b1 * b1 + b2 * b2 + b3 * b3,
            b0 * c0 + b1 * c1 + b2 * c2 + b3 * c3, c0 * c0 + c1 * c1 + c2 * c2 + c3 * c3)


def symmetric_eigenvalues(m) -> tuple[float, float, float]:
    """Eigenvalues (largest first) of a symmetric 3x3 given as gram() returns it, in closed form."""
    a00, a01, a02, a11, a12, a22 = m
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    if p1 == 0.0:
        e = sorted((a00, a11, a22), reverse=True)
        return e[0], e[1], e[2]
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1) / 6.0)
    if p == 0.0:
        return q, q, q
    det_b = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
             + a02 * (a01 * a12 - b11 * a02)) / (p * p * p)
    r = max(-1.0, min(1.0, det_b / 2.0))
    angle = math.acos(r) / 3.0
    e1 = q + 2.0 * p * math.cos(angle)
    e3 = q + 2.0 * p * math.cos(angle + 2.0 * math.pi / 3.0)
    return e1, 3.0 * q - e1 - e3, e3


def manipulability(J: Jacobian) -> float:
    """Yoshikawa's measure sqrt(det(J J^T)), in in^3/rad^3; zero at a singular pose."""
    a00, a01, a02, a11, a12, a22 = gram(J)
    det = (a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02)
           + a02 * (a01 * a12 - a11 * a02))
    return math.sqrt(max(det, 0.0))


def condition_number(J: Jacobian) -> float:
    """Ratio of the largest to the smallest singular value of J; infinite at a singular pose."""
    e1, _, e3 = symmetric_eigenvalues(gram(J))
    if e3 <= e1 * 1e-24:
        return math.inf
    return math.sqrt(e1 / e3)


def within_limits(params: ArmParameters, q, margin_rad: float = 0.0) -> bool:
    return all(params.joint_lower_rad[j] + margin_rad <= q[j] <= params.joint_upper_rad[j] - margin_rad
               for j in range(JOINT_COUNT))


def solve_ik(params: ArmParameters, target, seeds=None, tol_in: float = 1e-9,
             iterations: int = 200) -> np.ndarray | None:
    """Joint angles within limits that put the tip at `target`, or None.

    Damped least squares from several seeds. Used for reachability checks and by tests, never
    inside a control tick.
    """
    p = np.asarray(target, dtype=float)
    lower, upper = np.asarray(params.joint_lower_rad), np.asarray(params.joint_upper_rad)
    if seeds is None:
        seeds = [np.zeros(4), np.array([0.3, 0.6, 0.6, 0.0]), np.array([-0.3, -0.6, -0.6, 0.0]),
                 np.array([math.atan2(p[1], p[0]), 0.9, -1.8, 0.0]),
                 np.array([math.atan2(p[1], p[0]), -0.9, 1.8, 0.0]),
                 np.array([1.5, -1.5, -1.2, 0.0]), np.array([-1.5, 1.5, 1.2, 0.0])]
    for seed in seeds:
        q = np.clip(np.asarray(seed, dtype=float), lower, upper)
        damping = 1e-3
        for _ in range(iterations):
            tip, J = tip_and_jacobian(params, q)
            e = p - np.asarray(tip)
            if float(e @ e) <= tol_in * tol_in:
                return q
            Jm = np.asarray(J)
            dq = Jm.T @ np.linalg.solve(Jm @ Jm.T + damping * np.eye(3), e)
            q = np.clip(q + dq, lower, upper)
        tip = np.asarray(tip_position(params, q))
        if np.linalg.norm(p - tip) <= max(tol_in, 1e-7):
            return q
    return None


def vertical_range_in(params: ArmParameters) -> tuple[float, float]:
    """Lowest and highest tool-tip z that joint 4's limits allow."""
    o4 = params.joint_offsets_rad[3]
    lo, hi = params.joint_lower_rad[3] + o4, params.joint_upper_rad[3] + o4
    zs = [params.tool_height_in - params.tip_length_in * math.sin(a) for a in (lo, hi)]
    if lo <= -math.pi / 2 <= hi:
        zs.append(params.tool_height_in + params.tip_length_in)
    if lo <= math.pi / 2 <= hi:
        zs.append(params.tool_height_in - params.tip_length_in)
    return min(zs), max(zs)


def check_reachable(params: ArmParameters, target, field: str = "target_in") -> Vec3:
    """Return the target as a tuple if the tip can reach it within the joint limits.

    Raises InvalidInput naming `field` and saying why not (non-finite, too high or low, beyond
    the reach, or not reachable within the joint limits).
    """
    p = finite_vector(field, target, 3)
    zlo, zhi = vertical_range_in(params)
    if not zlo - 1e-9 <= p[2] <= zhi + 1e-9:
        raise InvalidInput(field, f"z = {p[2]:.4f} in is outside the tool's vertical range "
                                  f"{zlo:.3f} to {zhi:.3f} in")
    radius = math.hypot(p[0], p[1])
    max_radius = math.hypot(sum(params.link_lengths_in) + params.tip_length_in, params.tool_offset_in)
    if radius > max_radius:
        raise InvalidInput(field, f"{radius:.4f} in from the joint 1 axis is beyond the arm's reach "
                                  f"of {max_radius:.3f} in")
    if solve_ik(params, p) is None:
        raise InvalidInput(field, f"({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) in cannot be reached within "
                                  "the joint limits")
    return p


def perturbed(params: ArmParameters, rng: np.random.Generator, length_sigma_in: float = 0.004,
              offset_sigma_rad: float = 0.0) -> ArmParameters:
    """A 'true' arm that differs from `params` by seeded manufacturing and measurement errors."""
    L = tuple(v + rng.normal(0.0, length_sigma_in) for v in params.link_lengths_in)
    return replace(params, link_lengths_in=L,
                   tip_length_in=params.tip_length_in + rng.normal(0.0, length_sigma_in),
                   tool_height_in=params.tool_height_in + rng.normal(0.0, length_sigma_in),
                   tool_offset_in=params.tool_offset_in + rng.normal(0.0, length_sigma_in),
                   joint_offsets_rad=tuple(o + rng.normal(0.0, offset_sigma_rad)
                                           for o in params.joint_offsets_rad))


__all__ = ["ArmParameters", "NOMINAL", "JOINT_COUNT", "DEG", "tip_position", "tip_and_jacobian",
           "tip_positions", "joint_origins", "gram", "symmetric_eigenvalues", "manipulability",
           "condition_number", "within_limits", "solve_ik", "check_reachable", "vertical_range_in",
           "perturbed"]
