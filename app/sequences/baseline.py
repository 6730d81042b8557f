"""Baseline accuracy and repeatability of the arm (thesis 3.3.3, Figure 3.8, Appendix A).

Joint-level moves, one joint at a time, no inverse Jacobian: joint 1 to +22.5 deg, a tracker
point at the tool tip, to 0, a point, to -22.5, a point, back to 0, and again until there are
12 points at each angle; the same for the other joints (joint 2 also at +-45 deg, joint 4 at
+22.5 / 11.25 / 0). The commanded point is the forward kinematics of the commanded angles with
the controller's (nominal) parameters, so the error includes the error of those parameters,
as in the thesis.

Summary: `mean_error_in` and `max_error_in` are the mean and largest distance from a measured
point to its commanded point over every joint and angle; `std_in` is the repeatability, the
mean over the (joint, angle) groups of the 3-D standard deviation of the group's points
(sqrt(sx^2 + sy^2 + sz^2)); `mean_xy_error_in` is the x-y part of the error, the one the thesis
quotes. Per group figures are in `by_joint_angle` and in the series.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, model_validator

from sim.kinematics import DEG, NOMINAL, tip_position

from ..controller import ControllerSettings, soft_limits_rad
from .base import ChartSpec, Progress, Result, Sequence, SequenceParams
from .encoder_initialization import initialize_encoders
from .station import Station


class BaselineTest(SequenceParams):
    joint: int = Field(ge=1, le=4, description="The joint that moves (1-4); the others stay at 0 deg")
    angles_deg: list[float] = Field(min_length=1, max_length=20,
                                    description="Angles visited in order each repeat, degrees; a point is "
                                                "taken at each, then the joint returns to 0")

    @model_validator(mode="after")
    def _within_limits(self):
        lower, upper = soft_limits_rad(NOMINAL, ControllerSettings())
        lo, hi = lower[self.joint - 1] / DEG, upper[self.joint - 1] / DEG
        for a in self.angles_deg:
            if not (math.isfinite(a) and lo <= a <= hi):
                raise ValueError(f"joint {self.joint}: {a:g} deg is outside its limits {lo:.1f} to {hi:.1f} deg")
        return self


DEFAULT_TESTS = [BaselineTest(joint=1, angles_deg=[22.5, 0.0, -22.5]),
                 BaselineTest(joint=2, angles_deg=[22.5, 0.0, -22.5]),
                 BaselineTest(joint=2, angles_deg=[45.0, 0.0, -45.0]),
                 BaselineTest(joint=3, angles_deg=[22.5, 0.0, -22.5]),
                 BaselineTest(joint=4, angles_deg=[22.5, 11.25, 0.0])]


class BaselineParams(SequenceParams):
    tests: list[BaselineTest] = Field(DEFAULT_TESTS, min_length=1, max_length=20,
                                      description="The tests: which joint moves and to which angles (3.3.3)")
    points_per_angle: int = Field(12, ge=1, le=1000, description="Repeats, i.e. tracker points at each angle "
                                                                 "(3.3.3: 12)")
    dwell_s: float = Field(1.0, ge=0.0, le=600.0, allow_inf_nan=False,
                           description="Time in position before the point is taken, seconds")
    initialize_encoders: bool = Field(True, description="Run the tracker-guided encoder initialization (3.2.3) "
                                                        "first; off only if the encoders are already zeroed")


def _angle_label(a: float) -> str:
    return f"{a:+g} deg" if a else "0 deg"


class Baseline(Sequence):
    name = "baseline"
    title = "Baseline accuracy and repeatability"
    thesis_section = "3.3.3"
    description = ("Joint-level moves, one joint at a time (+22.5 / 0 / -22.5 deg and back, 12 points at each; "
                   "joint 2 also +-45 deg; joint 4 +22.5 / 11.25 / 0): measured tool tip minus commanded point "
                   "(forward kinematics of the commanded angles), per joint and angle (Figure 3.8, A.1-A.3).")
    Params = BaselineParams

    def run(self, station: Station, params: BaselineParams, progress: Progress) -> Result:
        init_share = 0.05 if params.initialize_encoders else 0.0
        if params.initialize_encoders:
            initialize_encoders(station, progress.span(0.0, init_share, "encoder initialization: "))
        nominal = station.parameters()
        station.place_smr("tip")
        zero = (0.0, 0.0, 0.0, 0.0)
        rows = []  # (test index, joint, angle index, angle deg, repeat, measured xyz, command xyz)
        total = sum(len(t.angles_deg) for t in params.tests) * params.points_per_angle
        done = 0
        moves = progress.span(init_share, 1.0)
        for k, test in enumerate(params.tests):
            station.move_joints(zero)
            for rep in range(params.points_per_angle):
                for ai, angle in enumerate(test.angles_deg):
                    moves(done / total, f"joint {test.joint} to {_angle_label(angle)}, repeat {rep + 1} of "
                                        f"{params.points_per_angle}")
                    q = [0.0] * 4
                    q[test.joint - 1] = angle * DEG
                    station.move_joints(q)
                    station.wait(params.dwell_s)
                    measured = station.measure(1)[0]
                    command = tip_position(nominal, q)
                    rows.append((k, test.joint, ai, angle, rep, tuple(measured), tuple(command)))
                    done += 1
                if test.angles_deg[-1] != 0.0:
                    station.move_joints(zero)
        return _result(params, rows)


def _result(params: BaselineParams, rows) -> Result:
    measured = np.array([r[5] for r in rows])
    command = np.array([r[6] for r in rows])
    error = measured - command
    error_norm = np.linalg.norm(error, axis=1)
    test_idx = np.array([r[0] for r in rows])
    angle_idx = np.array([r[2] for r in rows])
    series: dict[str, object] = {
        "point_test": test_idx + 1, "point_joint": [r[1] for r in rows], "point_angle_deg": [r[3] for r in rows],
        "point_repeat": [r[4] + 1 for r in rows],
        "point_measured_x_in": measured[:, 0], "point_measured_y_in": measured[:, 1],
        "point_measured_z_in": measured[:, 2],
        "point_command_x_in": command[:, 0], "point_command_y_in": command[:, 1], "point_command_z_in": command[:, 2],
        "point_error_x_in": error[:, 0], "point_error_y_in": error[:, 1], "point_error_z_in": error[:, 2],
        "point_error_in": error_norm,
    }
    charts: list[ChartSpec] = []
    groups = []
    for k, test in enumerate(params.tests):
        key = f"test{k + 1}_j{test.joint}"
        name = f"Joint {test.joint} ({', '.join(_angle_label(a) for a in test.angles_deg)})"
        in_test = test_idx == k
        err_cols = []
        for ai, angle in enumerate(test.angles_deg):
            sel = in_test & (angle_idx == ai)
            m, c, e = measured[sel], command[sel][0], error[sel]
            std = m.std(axis=0, ddof=1) if len(m) > 1 else np.zeros(3)
            groups.append({"test": k + 1, "joint": test.joint, "angle_deg": angle, "points": int(len(m)),
                           "mean_error_in": float(np.linalg.norm(e.mean(axis=0))),
                           "mean_error_xyz_in": e.mean(axis=0).tolist(), "std_xyz_in": std.tolist(),
                           "std_in": float(np.linalg.norm(std))})
            # Top row of Figure 3.8: the measured points and the nominal command in x-y.
            n = len(m)
            series[f"{key}_a{ai + 1}_x_in"] = np.append(m[:, 0], c[0])
            series[f"{key}_a{ai + 1}_measured_y_in"] = np.append(m[:, 1], math.nan)
            series[f"{key}_a{ai + 1}_command_y_in"] = np.append(np.full(n, math.nan), c[1])
            charts.append(ChartSpec(f"{name}: measured and nominal command at {_angle_label(angle)}",
                                    f"{key}_a{ai + 1}_x_in",
                                    (f"{key}_a{ai + 1}_measured_y_in", f"{key}_a{ai + 1}_command_y_in"),
                                    "x (in)", "y (in)", kind="scatter", y_labels=("measured", "nominal command"),
                                    equal_axes=True))
            err_cols.append((ai, angle))
        # Bottom of Figure 3.8: the x-y error of every point, one colour per angle.
        e_test = error[in_test]
        a_test = angle_idx[in_test]
        series[f"{key}_error_x_in"] = e_test[:, 0]
        ycols = []
        for ai, angle in err_cols:
            col = f"{key}_error_y_a{ai + 1}_in"
            series[col] = np.where(a_test == ai, e_test[:, 1], math.nan)
            ycols.append(col)
        charts.append(ChartSpec(f"{name}: measured x-y error from the commanded position", f"{key}_error_x_in",
                                tuple(ycols), "x error (in)", "y error (in)", kind="scatter",
                                y_labels=tuple(_angle_label(a) for _, a in err_cols), equal_axes=True))
    joints = sorted({t.joint for t in params.tests})
    series["group_angle_deg"] = [g["angle_deg"] for g in groups]
    for j in joints:
        series[f"group_error_joint{j}_in"] = [g["mean_error_in"] if g["joint"] == j else math.nan for g in groups]
        series[f"group_std_joint{j}_in"] = [g["std_in"] if g["joint"] == j else math.nan for g in groups]
    charts.append(ChartSpec("Mean error per joint and angle", "group_angle_deg",
                            tuple(f"group_error_joint{j}_in" for j in joints), "commanded angle (deg)",
                            "|mean measured - commanded| (in)", kind="scatter",
                            y_labels=tuple(f"joint {j}" for j in joints), y_scale="log"))
    charts.append(ChartSpec("Repeatability per joint and angle", "group_angle_deg",
                            tuple(f"group_std_joint{j}_in" for j in joints), "commanded angle (deg)",
                            "3-D standard deviation (in)", kind="scatter",
                            y_labels=tuple(f"joint {j}" for j in joints), y_scale="log"))
    summary = {"mean_error_in": float(error_norm.mean()), "max_error_in": float(error_norm.max()),
               "mean_xy_error_in": float(np.linalg.norm(error[:, :2], axis=1).mean()),
               "std_in": float(np.mean([g["std_in"] for g in groups])), "points": int(len(rows)),
               "by_joint_angle": groups,
               "thesis": {"error_in": [1e-3, 1e-2], "std_in": [1e-4, 1e-3]}}
    return Result(summary, series, charts)
