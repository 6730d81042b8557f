"""Kinematic calibration: the thesis's circle fits, then least squares over the field of motion.

The thesis measured its kinematic parameters by circle fits (3.2.4) and found them the main
source of its ~1e-2 in error (3.4.1, 4.1), suggesting a compensation table or better parameters
over the field of motion. This sequence does both steps and measures the result:

1. Field-of-motion error before: the field_of_motion measurement (3.4.1: same rows, same
   cut-off rule, tracker at the tool tip) with the controller's present parameters.
2. Circle fits (3.2.4): with the SMR in the tool-tip nest and the other joints at zero, each
   joint is swept through an arc with the tracker reporting a point every `sweep_spacing_in`
   (joints 1-3 about z, joint 4 pitching the tool); a circle (centre, normal, radius) is fitted
   to each sweep, 5 sweeps a joint (alternating direction), and the circles averaged. Link
   lengths come from the distances between centres, the tool height from joint 1's circle
   plane, the tool offset from joint 4's (app.calibration.parameters_from_circles).
3. Identification (past the thesis): joint-level moves to poses spread over the field of motion
   (a grid over x 10-18.8 in, y -5-5 in, at three tool heights so joint 4 takes part, reached in
   the same arm configuration as the field-of-motion rows; none of them is a field-of-motion
   point, so the check in step 4 is on poses the fit never saw); at each, encoder angles and a
   tracker point, both averaged over `reading_points`; then a least-squares fit of the ten
   geometric parameters (app.calibration.identify_parameters), started from the circle fit.
4. Field-of-motion error after: the same measurement with the identified parameters in the
   controller. The controller's own parameters are restored at the end whatever happens: applying
   the identified ones is the operator's decision (`identified_parameters` in the summary is the
   calibration vector in ArmParameters.CALIBRATION_NAMES order, inches and radians, for
   ArmParameters.from_calibration_vector; `field_of_motion` accepts it as `calibration_vector`).

Sizes. Each field-of-motion check runs `field_of_motion_trials` trials of both rows (default 2,
i.e. 20 moves before and 20 after, where field_of_motion itself runs the thesis's 8): the
moves' errors differ by ~1e-4 in from trial to trial, so more trials change the means little
and would triple the sequence's length. Raise it for the full thesis size.

The joint offsets identified belong to the present encoder zeroing (the encoder initialization at
the start of the run); after a power-on and a new initialization they are off again by the
initialization's own error (~1e-4 in at the nests).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from sim.kinematics import DEG, ArmParameters, solve_ik, tip_positions

from ..calibration import Circle, fit_circle, identify_parameters, parameters_from_circles
from .base import ChartSpec, Progress, Result, Sequence, SequenceParams
from .encoder_initialization import initialize_encoders
from .field_of_motion import (FieldOfMotionData, FieldOfMotionParams, averaged_point, measure_field_of_motion,
                              steady_state_summary)
from . import offload
from .station import Station

SWEEP_DEG = ((-20.0, 20.0), (-30.0, 30.0), (-30.0, 30.0), (-45.0, 45.0))  # per joint: arc of the circle fit
IDENT_X_IN = (10.0, 12.0, 14.0, 16.0, 18.0, 18.8)
IDENT_Y_IN = (-5.0, -2.5, 0.0, 2.5, 5.0)
IDENT_Z_IN = (2.46, 0.2, 4.7)  # joint 4 level, tipped down, tipped up (about -+45 deg)
THESIS_ERROR_IN = 1e-2


class KinematicCalibrationParams(SequenceParams):
    sweeps_per_joint: int = Field(5, ge=1, le=50, description="Circle-fit sweeps of each joint, averaged "
                                                             "(3.2.4: 5)")
    sweep_spacing_in: float = Field(0.05, gt=0.0, le=1.0, allow_inf_nan=False,
                                    description="The tracker reports a point every this much travel during a "
                                                "sweep, inches")
    identification_x_in: list[float] = Field(list(IDENT_X_IN), min_length=1, max_length=50,
                                             description="x of the identification grid, inches")
    identification_y_in: list[float] = Field(list(IDENT_Y_IN), min_length=1, max_length=50,
                                             description="y of the identification grid, inches")
    identification_z_in: list[float] = Field(list(IDENT_Z_IN), min_length=1, max_length=10,
                                             description="Tool heights cycled through over the grid, inches")
    reading_points: int = Field(10, ge=1, le=1000, description="Tracker points (and encoder readings) averaged "
                                                               "at each identification pose")
    reading_interval_s: float = Field(0.1, ge=0.0, le=10.0, allow_inf_nan=False,
                                      description="Time between those readings, seconds")
    dwell_s: float = Field(0.5, ge=0.0, le=60.0, allow_inf_nan=False,
                           description="Time in position before the readings at each pose, seconds")
    field_of_motion_trials: int = Field(2, ge=1, le=100,
                                        description="Trials of each field-of-motion row for the before and after "
                                                    "checks (field_of_motion itself runs the thesis's 8)")
    initialize_encoders: bool = Field(True, description="Run the tracker-guided encoder initialization (3.2.3) "
                                                        "first; off only if the encoders are already zeroed")


# -- 3.2.4: circle fits ---------------------------------------------------------------------------
def sweep_joint(station: Station, joint: int, lo_deg: float, hi_deg: float, sweeps: int, spacing_in: float,
                progress: Progress) -> list[np.ndarray]:
    """Tracker points of the tool tip while `joint` (1-4) turns lo -> hi -> lo ..., the others at zero."""
    def pose(a_deg):
        q = [0.0] * 4
        q[joint - 1] = a_deg * DEG
        return q

    station.move_joints(pose(lo_deg), timeout_s=120.0)
    out = []
    for k in range(sweeps):
        progress(k / sweeps, f"joint {joint}: sweep {k + 1} of {sweeps}")
        station.start_distance_trigger(spacing_in)
        station.move_joints(pose(hi_deg if k % 2 == 0 else lo_deg), timeout_s=120.0)
        points = station.stop_distance_trigger()
        out.append(np.asarray([p[1:] for p in points], dtype=float))
    return out


def average_circles(circles: list[Circle]) -> Circle:
    """The mean centre, normal (renormalised) and radius of repeated fits, as the thesis averaged them."""
    normal = np.mean([c.normal for c in circles], axis=0)
    return Circle(np.mean([c.center_in for c in circles], axis=0), normal / np.linalg.norm(normal),
                  float(np.mean([c.radius_in for c in circles])),
                  float(np.sqrt(np.mean([c.rms_residual_in ** 2 for c in circles]))))


# -- past the thesis: identification --------------------------------------------------------------
def identification_poses(params: ArmParameters, xs, ys, zs, seed_pose_rad) -> tuple[list[np.ndarray], list]:
    """Joint angles for a serpentine grid over the field of motion, heights cycled; unreachable points skipped.

    Seeded from the field-of-motion start pose, so every pose is in the same arm configuration
    as the rows (joint 3 folded the same way).
    """
    poses, points = [], []
    i = 0
    for a, x in enumerate(xs):
        for y in (ys if a % 2 == 0 else list(reversed(ys))):
            z = zs[i % len(zs)]
            i += 1
            q = solve_ik(params, (x, y, z), seeds=[np.asarray(seed_pose_rad)])
            if q is not None and _within_soft_limits(params, q):
                poses.append(q)
                points.append((x, y, z))
    return poses, points


def _within_soft_limits(params: ArmParameters, q, margin_deg: float = 5.0) -> bool:
    m = margin_deg * DEG
    return all(lo + m <= v <= hi - m for v, lo, hi in zip(q, params.joint_lower_rad, params.joint_upper_rad))


def fk_residual_in(params: ArmParameters, joints_rad, points_in) -> dict:
    """RMS and largest distance between FK of the encoder angles and the tracker points."""
    d = np.linalg.norm(tip_positions(params, np.asarray(joints_rad)) - np.asarray(points_in), axis=1)
    return {"rms_in": float(np.sqrt(np.mean(d ** 2))), "max_in": float(d.max()), "mean_in": float(d.mean())}


def _named(params: ArmParameters) -> dict:
    """The calibrated parameters by name, offsets also in degrees for people."""
    v = params.calibration_vector()
    out = {n: float(x) for n, x in zip(ArmParameters.CALIBRATION_NAMES, v)}
    for j in range(4):
        out[f"offset{j + 1}_deg"] = float(v[6 + j] / DEG)
    return out


def _fom_params(params: KinematicCalibrationParams) -> FieldOfMotionParams:
    return FieldOfMotionParams(trials=params.field_of_motion_trials, simulate=False, initialize_encoders=False)


class KinematicCalibration(Sequence):
    name = "kinematic_calibration"
    title = "Kinematic calibration (circle fits, then least squares over the field of motion)"
    thesis_section = "3.2.4, 4.1"
    description = ("The thesis's circle fits (rotate each joint with the SMR in the tool-tip nest, fit circles, "
                   "derive link lengths and offsets), then a least-squares identification of all ten kinematic "
                   "parameters from tracker points over the field of motion, with the field-of-motion "
                   "steady-state error measured by the tracker before and after. The identified parameters are "
                   "returned for the operator to apply; the controller's own are kept.")
    Params = KinematicCalibrationParams

    def run(self, station: Station, params: KinematicCalibrationParams, progress: Progress) -> Result:
        init_share = 0.02 if params.initialize_encoders else 0.0
        if params.initialize_encoders:
            initialize_encoders(station, progress.span(0.0, init_share, "encoder initialization: "))
        original = station.parameters()
        fom = _fom_params(params)
        try:
            before = measure_field_of_motion(station, fom, progress.span(init_share, 0.45,
                                                                         "field of motion before: "))
            circles = self._circle_fits(station, params, progress.span(0.45, 0.55, "circle fits: "))
            circle_params = parameters_from_circles(original, {j: average_circles(c) for j, c in circles.items()})
            joints, points = self._identification_data(station, params, original,
                                                       progress.span(0.55, 0.6, "identification: "))
            ident = offload.compute(station, identify_parameters, circle_params, joints, points)
            after = measure_field_of_motion(station, fom, progress.span(0.6, 0.99, "field of motion after: "),
                                            arm_parameters=ident.params)
        finally:
            station.set_parameters(original)
        return _result(params, original, circles, circle_params, ident, joints, points, before, after)

    @staticmethod
    def _circle_fits(station: Station, params: KinematicCalibrationParams, progress: Progress
                     ) -> dict[int, list[Circle]]:
        station.place_smr("tip")
        out = {}
        for joint in (1, 2, 3, 4):
            lo, hi = SWEEP_DEG[joint - 1]
            sweeps = sweep_joint(station, joint, lo, hi, params.sweeps_per_joint, params.sweep_spacing_in,
                                 progress.span((joint - 1) / 4, joint / 4))
            out[joint] = [fit_circle(p) for p in sweeps]
        station.move_joints((0.0, 0.0, 0.0, 0.0), timeout_s=120.0)
        return out

    @staticmethod
    def _identification_data(station: Station, params: KinematicCalibrationParams, nominal: ArmParameters,
                             progress: Progress):
        seed = tuple(a * DEG for a in FieldOfMotionParams().start_pose_deg)
        station.move_joints(seed, timeout_s=120.0)
        q_poses, _ = identification_poses(nominal, params.identification_x_in, params.identification_y_in,
                                          params.identification_z_in, seed)
        if len(q_poses) < 8:
            raise ValueError(f"only {len(q_poses)} identification poses are reachable; at least 8 are needed "
                             "for the 10 parameters (widen identification_x_in / _y_in / _z_in)")
        joints, points = [], []
        station.place_smr("tip")
        for i, q in enumerate(q_poses):
            progress(i / len(q_poses), f"pose {i + 1} of {len(q_poses)}")
            station.move_joints(tuple(float(v) for v in q), timeout_s=120.0)
            station.wait(params.dwell_s)
            p, j = averaged_point(station, params.reading_points, params.reading_interval_s)
            joints.append(j)
            points.append(p)
        station.move_joints(seed, timeout_s=120.0)
        return np.asarray(joints), np.asarray(points)


def _fom_final_points(data: FieldOfMotionData) -> tuple[np.ndarray, np.ndarray]:
    return (np.asarray([s.final_joints_rad for s in data.segments]),
            np.asarray([s.final_in for s in data.segments]))


def _result(params, original: ArmParameters, circles, circle_params: ArmParameters, ident, joints, points,
            before: FieldOfMotionData, after: FieldOfMotionData) -> Result:
    sb, sa = steady_state_summary(before), steady_state_summary(after)
    err_b, err_a = sb["mean_steady_state_error_in"], sa["mean_steady_state_error_in"]
    # How well each parameter set's FK matches the tracker: on the identification poses (fitted)
    # and on the final points of the 'before' moves (poses the fit never saw).
    fq, fp = _fom_final_points(before)
    sets = {"controller": original, "circle_fit": circle_params, "identified": ident.params}
    residuals = {name: {"identification_poses": fk_residual_in(p, joints, points),
                        "field_of_motion_final_points": fk_residual_in(p, fq, fp)} for name, p in sets.items()}
    vec_o, vec_c, vec_i = (p.calibration_vector() for p in (original, circle_params, ident.params))
    names = ArmParameters.CALIBRATION_NAMES
    circle_summary = {str(j): {"center_in": avg.center_in.tolist(), "normal": avg.normal.tolist(),
                               "radius_in": avg.radius_in, "rms_residual_in": avg.rms_residual_in,
                               "sweeps": len(cs)}
                      for j, cs in circles.items() for avg in [average_circles(cs)]}
    summary = {
        "error_before_in": err_b, "error_after_in": err_a,
        "improvement_factor": err_b / err_a if err_a > 0 else None,
        "before": {k: sb[k] for k in ("mean_steady_state_error_in", "mean_steady_state_xy_error_in",
                                      "max_steady_state_error_in", "moves")}
        | {row: {"mean_steady_state_error_in": sb[row]["mean_steady_state_error_in"]} for row in ("far", "near")},
        "after": {k: sa[k] for k in ("mean_steady_state_error_in", "mean_steady_state_xy_error_in",
                                     "max_steady_state_error_in", "moves")}
        | {row: {"mean_steady_state_error_in": sa[row]["mean_steady_state_error_in"]} for row in ("far", "near")},
        "circle_fit": {"parameters": _named(circle_params), "circles": circle_summary,
                       "delta_from_controller": {n: float(d) for n, d in zip(names, vec_c - vec_o)}},
        "identified": {"parameters": _named(ident.params), "poses": int(len(joints)),
                       "rms_before_in": ident.rms_before_in, "rms_after_in": ident.rms_after_in,
                       "max_after_in": ident.max_after_in,
                       "delta_from_circle_fit": {n: float(d) for n, d in zip(names, ident.deltas)},
                       "delta_from_controller": {n: float(d) for n, d in zip(names, vec_i - vec_o)}},
        "fk_residuals": residuals,
        "identified_parameters": {"names": list(names), "calibration_vector": vec_i.tolist(),
                                  "units": "inches and radians"},
        "controller_parameters": {"names": list(names), "calibration_vector": vec_o.tolist()},
        "field_of_motion_trials": params.field_of_motion_trials,
        "thesis": {"field_of_motion_error_in": THESIS_ERROR_IN,
                   "circle_fit_accuracy_in": 1e-5},
    }
    series: dict[str, object] = {}
    charts: list[ChartSpec] = []
    # Before and after, per move (Figure 3.12's numbers, both rows in order).
    eb = np.linalg.norm([s.error_in for s in before.segments], axis=1)
    ea = np.linalg.norm([s.error_in for s in after.segments], axis=1)
    n = max(len(eb), len(ea))
    series["move"] = np.arange(1, n + 1)
    series["error_before_in"] = np.pad(eb, (0, n - len(eb)), constant_values=math.nan)
    series["error_after_in"] = np.pad(ea, (0, n - len(ea)), constant_values=math.nan)
    charts.append(ChartSpec("Field-of-motion steady-state error before and after the calibration", "move",
                            ("error_before_in", "error_after_in"), "move (far row, then near row, by trial)",
                            "|final - commanded| (in), tracker", kind="scatter",
                            y_labels=("controller's parameters", "identified parameters"), y_scale="log"))
    # FK residual at each identification pose for the three parameter sets.
    series["pose"] = np.arange(1, len(joints) + 1)
    for name, p in sets.items():
        series[f"residual_{name}_in"] = np.linalg.norm(tip_positions(p, joints) - points, axis=1)
    charts.append(ChartSpec("FK vs tracker at the identification poses", "pose",
                            tuple(f"residual_{n}_in" for n in sets), "pose", "|FK(encoders) - tracker| (in)",
                            kind="scatter", y_labels=("controller's (nominal)", "circle fit (3.2.4)",
                                                      "least squares"), y_scale="log"))
    # Parameter deltas.
    series["parameter"] = np.arange(1, len(names) + 1)
    series["delta_circle_fit"] = vec_c - vec_o
    series["delta_identified"] = vec_i - vec_o
    charts.append(ChartSpec("Parameter change from the controller's: " + ", ".join(
        f"{i + 1} {n}" for i, n in enumerate(names)), "parameter", ("delta_circle_fit", "delta_identified"),
        "parameter", "change (in or rad)", kind="scatter", y_labels=("circle fit", "least squares")))
    return Result(summary, series, charts)
