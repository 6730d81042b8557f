"""Kinematic calibration from laser-tracker points: the thesis's circle fits and least squares.

- `fit_circle` and `parameters_from_circles`: the thesis's method (3.2.4). Rotate one joint at a
  time with the SMR in the tool-tip nest, fit a circle (centre, normal, radius) to the points,
  and take link lengths from the distances between centres, the tool height from the plane of
  joint 1's circle, the tool offset from the plane of joint 4's circle.
- `identify_parameters`: past the thesis. Encoder angles and tracker points over the field of
  motion, and a least-squares fit of every geometric parameter the forward kinematics has
  (three link lengths, tip length, tool height and offset, and the four joint zero offsets that
  an imperfect encoder initialization leaves), so the controller's FK matches the real arm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from sim.kinematics import ArmParameters, tip_positions


@dataclass(frozen=True)
class Circle:
    center_in: np.ndarray  # (3,)
    normal: np.ndarray  # (3,) unit
    radius_in: float
    rms_residual_in: float


def fit_circle(points) -> Circle:
    """Best-fit circle in 3D: a plane by SVD, then a geometric circle fit within the plane."""
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 3:
        raise ValueError("fit_circle needs at least 3 points of (x, y, z)")
    centroid = P.mean(axis=0)
    _, _, vt = np.linalg.svd(P - centroid, full_matrices=False)
    normal = vt[2] / np.linalg.norm(vt[2])
    u, v = vt[0], vt[1]
    xy = np.column_stack([(P - centroid) @ u, (P - centroid) @ v])
    # Algebraic (Kasa) fit as the start, then geometric refinement.
    A = np.column_stack([2 * xy, np.ones(len(xy))])
    b = (xy ** 2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c0 = sol[:2]
    r0 = float(np.sqrt(max(sol[2] + c0 @ c0, 0.0)))

    def residual(x):
        return np.hypot(xy[:, 0] - x[0], xy[:, 1] - x[1]) - x[2]

    fit = least_squares(residual, np.array([c0[0], c0[1], r0]), method="lm")
    cx, cy, r = fit.x
    center = centroid + cx * u + cy * v
    if normal[2] < 0 or (abs(normal[2]) < 1e-9 and normal[1] < 0):
        normal = -normal
    return Circle(center, normal, float(abs(r)), float(np.sqrt(np.mean(fit.fun ** 2))))


def parameters_from_circles(nominal: ArmParameters, circles: dict[int, Circle]) -> ArmParameters:
    """Link lengths, tip length, tool height and offset from tool-tip circles of joints 1-4.

    Each circle was traced by rotating only that joint, the others at zero (3.2.4). Joint
    centres: joint 1's circle centre is the origin of the base frame by construction (3.2.2);
    the centres of joints 2 and 3 lie on those axes; joint 4's circle lies in a vertical plane
    whose centre is on joint 4's axis.
    """
    c1, c2, c3, c4 = (circles[j].center_in for j in (1, 2, 3, 4))
    planar = lambda a, b: float(np.hypot(*(np.asarray(b) - np.asarray(a))[:2]))  # noqa: E731
    L1 = planar(c1, c2)
    L2 = planar(c2, c3)
    L3 = planar(c3, c4)
    return nominal.with_changes(
        link_lengths_in=(L1, L2, L3),
        tip_length_in=circles[4].radius_in,
        tool_height_in=float(c1[2]),  # plane of joint 1's circle above the x-y plane
        tool_offset_in=float(c4[1]),  # plane of joint 4's circle from the z-x plane
    )


@dataclass(frozen=True)
class Identification:
    params: ArmParameters
    rms_before_in: float
    rms_after_in: float
    max_after_in: float
    names: tuple[str, ...]
    deltas: tuple[float, ...]  # identified minus starting value, per name


def identify_parameters(start: ArmParameters, joints_rad, points_in) -> Identification:
    """Least-squares fit of the geometric parameters to (encoder angles, tracker point) pairs."""
    Q = np.asarray(joints_rad, dtype=float)
    P = np.asarray(points_in, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != 4 or P.shape != (len(Q), 3):
        raise ValueError("identify_parameters needs (N, 4) joint angles and (N, 3) points")
    if len(Q) < 8:
        raise ValueError("identify_parameters needs at least 8 poses for 10 parameters")
    x0 = start.calibration_vector()

    def residual(x):
        return (tip_positions(start.from_calibration_vector(x), Q) - P).ravel()

    r0 = residual(x0)
    fit = least_squares(residual, x0, method="lm", x_scale="jac")
    r1 = fit.fun.reshape(-1, 3)
    return Identification(
        params=start.from_calibration_vector(fit.x),
        rms_before_in=float(np.sqrt(np.mean((r0.reshape(-1, 3) ** 2).sum(axis=1)))),
        rms_after_in=float(np.sqrt(np.mean((r1 ** 2).sum(axis=1)))),
        max_after_in=float(np.sqrt((r1 ** 2).sum(axis=1)).max()),
        names=ArmParameters.CALIBRATION_NAMES,
        deltas=tuple(float(v) for v in fit.x - x0),
    )
