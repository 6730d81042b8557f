"""Position error from a single inverse-Jacobian calculation (thesis 3.4.2, Figures 3.13-3.14).

Pure kinematics, as in the thesis: no arm moves and no tracker point is taken. From one
initial pose theta_0 (tip P_0 = FK(theta_0)), one step of equation 3.2,

    theta_calc = theta_0 + J^+(theta_0) (P_desired - P_0),

is taken toward P_desired and P_calc = FK(theta_calc) is compared with P_desired. The first
P_desired is [10, 8, 2.46] in; each of the 100 iterations then moves it a tenth of the way back
toward P_0 (equation 3.5), so the distance shrinks by 0.9 per iteration, from ~5.9 in to ~1.6e-4 in.

The initial pose. The thesis does not give its theta_0, only that the error was about 1.25 in
at about 6 in. The default here is (30, 30, -110, 0) deg: a round-number pose folded the same
way as the field-of-motion start pose (joint 3 negative), whose tip P_0 = (13.66, 3.41, 2.46) in
lies 5.87 in from [10, 8, 2.46]; its one-step error there is 1.36 in. (Over the 139 poses of a
10-degree grid whose tip is 6 +- 0.15 in from that point, the error at ~6 in ranges from 0.4 to
7.2 in, median 2.4 in: the figure depends strongly on the pose, as the thesis suspected.)

The error is second order in the distance (the neglected term of the Taylor expansion of the
forward kinematics), so it falls much faster than the distance: error / distance^2 is
nearly constant at small distances (`error_over_distance_squared_per_in` in the summary).
The parameters are the controller's own (station.parameters()), as the control law uses.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from sim.errors import InvalidInput
from sim.kinematics import DEG, tip_position

from ..controller import kinematic_step
from .base import ChartSpec, Progress, Result, Sequence, SequenceParams
from .station import Station

THESIS_FIRST_DESIRED_IN = (10.0, 8.0, 2.46)
DEFAULT_INITIAL_POSE_DEG = (30.0, 30.0, -110.0, 0.0)
THESIS_ERROR_AT_6_IN = 1.25


class SingleJacobianParams(SequenceParams):
    initial_pose_deg: list[float] = Field(list(DEFAULT_INITIAL_POSE_DEG), min_length=4, max_length=4,
                                          description="theta_0, the pose whose Jacobian is used, joints 1-4 in "
                                                      "degrees (the thesis does not give its own; see the "
                                                      "sequence's notes)")
    first_desired_in: list[float] = Field(list(THESIS_FIRST_DESIRED_IN), min_length=3, max_length=3,
                                          description="The first P_desired, [x, y, z] inches (3.4.2: [10, 8, 2.46])")
    iterations: int = Field(100, ge=1, le=10_000, description="How many desired points (3.4.2: 100)")
    shrink_fraction: float = Field(0.1, gt=0.0, lt=1.0, allow_inf_nan=False,
                                   description="Each iteration moves P_desired this fraction of the way back "
                                               "toward P_0 (equation 3.5: 1/10)")


def single_step_errors(params, q0, first_desired, iterations: int, shrink: float):
    """(desired (N,3), calculated (N,3), distance (N,), error (N,)) for equation 3.2 from q0."""
    p0 = np.asarray(tip_position(params, q0))
    desired = np.asarray(first_desired, dtype=float)
    rows_d, rows_c = [], []
    for _ in range(iterations):
        _, p_calc = kinematic_step(params, q0, desired)
        rows_d.append(desired.copy())
        rows_c.append(p_calc)
        desired = desired - (desired - p0) * shrink  # equation 3.5
    d, c = np.asarray(rows_d), np.asarray(rows_c)
    return d, c, np.linalg.norm(d - p0, axis=1), np.linalg.norm(c - d, axis=1)


class SingleJacobian(Sequence):
    name = "single_jacobian"
    title = "Single inverse-Jacobian calculation"
    thesis_section = "3.4.2"
    description = ("One inverse-Jacobian step theta_0 + J^+(theta_0)(P_desired - P_0) from one pose, for 100 "
                   "desired points starting at [10, 8, 2.46] in and moving a tenth of the way back to P_0 each "
                   "time: the forward-kinematics error of the step against the distance (Figures 3.13, 3.14). "
                   "Pure kinematics: the arm does not move.")
    Params = SingleJacobianParams

    def run(self, station: Station, params: SingleJacobianParams, progress: Progress) -> Result:
        arm = station.parameters()
        q0 = tuple(a * DEG for a in params.initial_pose_deg)
        for i, (q, lo, hi) in enumerate(zip(q0, arm.joint_lower_rad, arm.joint_upper_rad)):
            if not lo <= q <= hi:
                raise InvalidInput(f"initial_pose_deg[{i}]", f"joint {i + 1} at {q / DEG:g} deg is outside its "
                                                             f"limits {lo / DEG:g} to {hi / DEG:g} deg")
        progress(0.1, f"{params.iterations} single inverse-Jacobian steps from "
                      f"{list(params.initial_pose_deg)} deg")
        p0 = np.asarray(tip_position(arm, q0))
        desired, calc, distance, error = single_step_errors(arm, q0, params.first_desired_in, params.iterations,
                                                            params.shrink_fraction)
        small = distance < 0.1 * distance[0]
        ratio = float(np.median(error[small] / distance[small] ** 2)) if small.any() else math.nan
        n = len(distance)
        # Figure 3.13: desired (blue) and calculated (red) points in x-y, P_0 marked.
        xs = np.concatenate([desired[:, 0], calc[:, 0], [p0[0]]])
        pad = lambda col, at: np.where(np.arange(2 * n + 1) // n == at, col, math.nan)  # noqa: E731
        ys = np.concatenate([desired[:, 1], calc[:, 1], [p0[1]]])
        series = {
            "iteration": np.arange(1, n + 1), "distance_in": distance, "error_in": error,
            "desired_x_in": desired[:, 0], "desired_y_in": desired[:, 1], "desired_z_in": desired[:, 2],
            "calculated_x_in": calc[:, 0], "calculated_y_in": calc[:, 1], "calculated_z_in": calc[:, 2],
            "xy_x_in": xs, "xy_desired_y_in": pad(ys, 0), "xy_calculated_y_in": pad(ys, 1),
            "xy_initial_y_in": pad(ys, 2),
        }
        charts = [
            ChartSpec("Desired and calculated positions (one inverse-Jacobian step each)", "xy_x_in",
                      ("xy_desired_y_in", "xy_calculated_y_in", "xy_initial_y_in"), "x (in)", "y (in)",
                      kind="scatter", y_labels=("desired", "calculated", "initial tip P_0"), equal_axes=True),
            ChartSpec("Error of one inverse-Jacobian step vs distance", "distance_in", ("error_in",),
                      "distance |P_desired - P_0| (in)", "error |P_calculated - P_desired| (in)", kind="scatter",
                      y_labels=("error",), y_scale="log"),
        ]
        summary = {
            "distance_in": distance.tolist(), "error_in": error.tolist(),
            "first_distance_in": float(distance[0]), "first_error_in": float(error[0]),
            "error_over_distance_squared_per_in": ratio,
            "initial_pose_deg": list(params.initial_pose_deg), "initial_tip_in": p0.tolist(),
            "thesis": {"distance_in": 6.0, "error_in": THESIS_ERROR_AT_6_IN},
        }
        return Result(summary, series, charts)
