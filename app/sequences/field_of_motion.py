"""Transient motion and steady-state error through the field of motion (thesis 3.4.1, Figures 3.9-3.12).

The procedure, as in the thesis: the arm goes to a stored start pose with joint-level moves; the
SMR sits in the tool-tip nest and the tracker reports a timestamped point every 0.01 in of
travel. The inverse-Jacobian controller is sent to the first point of a row; it runs until the
tracker has reported no new point for 10 s (the tip moved less than 0.01 in in 10 s), then it
is sent to the next point down the row, and so on to the end of the row; then joint-level
moves take the arm back to the start pose. That is one trial; 8 trials of the far-field row,
then 8 of the near-field row.

The rows. Figure 3.9 is not in the text; what it says is: a far-field row with the arm nearly
stretched (close to the edge of the work space and the stretched-out singularity) and a
near-field row with the arm folded (the tool tip close to its own links), with the first move
from the start pose changing x a lot and the rest of each row changing mostly y (the relative-x
charts are on a 1e-2 in scale except for the first point, the relative-y ones much larger).
Chosen here, all at the tool height z = 2.46 in (joint 4 level):
- start pose (0, 40, -80, 0) deg, tip at (17.04, -0.55, 2.46) in;
- far row: x = 19.0 in, y = 5, 2.5, 0, -2.5, -5 in (19.0 to 19.65 in from joint 1 of a 20 in
  reach; condition number of J 10 to 20 against 6 at the start pose);
- near row: x = 10.5 in, y = 4, 2, 0, -2, -4 in (joint 3 folded to about -140 deg, the tool
  tip about 4 in from links 1-2).
Five points a row, as the ten panels of Figures 3.10-3.11 (two rows of five) suggest.

What is recorded and computed:
- the steady-state error of each move is the final point minus the commanded point. The final
  point is a static tracker reading at the cut-off (the mean of 10 points 0.1 s apart), not the
  last distance-triggered point, which by construction lies up to 0.01 in short of where the
  tip came to rest (its error is reported too, as `mean_last_triggered_point_error_in`);
- Figures 3.10-3.11: per point, the relative position (commanded minus measured) against the
  time since the command. The 8 trials have their points at different times, so, as in the
  thesis, the trial with the fewest points is the base, the other 7 are interpolated to its
  time stamps and the 8 are averaged;
- the simulated overlay: the ideal arm (sim ArmConfig.ideal_arm: true equals nominal, no noise,
  sag or play) from the same start pose, each move run for the base trial's time to its
  cut-off and the next one started from wherever that left the tip, as the thesis did;
- Figure 3.12: the mean steady-state error per point, in x and y (and the 3-D norm).

`measure_field_of_motion` is the measurement alone, reused by kinematic_calibration to measure
the error again with identified parameters in the controller (`arm_parameters`; or the
`calibration_vector` parameter of this sequence, in ArmParameters.CALIBRATION_NAMES order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np
from pydantic import Field, field_validator

from sim.errors import InvalidInput
from sim.kinematics import DEG, ArmParameters, joint_origins, tip_position

from ..offline import OfflineRunner
from .base import ChartSpec, Progress, Result, Sequence, SequenceParams
from .encoder_initialization import initialize_encoders
from . import offload
from .station import Station

START_POSE_DEG = (0.0, 40.0, -80.0, 0.0)
FAR_ROW_IN = ((19.0, 5.0, 2.46), (19.0, 2.5, 2.46), (19.0, 0.0, 2.46), (19.0, -2.5, 2.46), (19.0, -5.0, 2.46))
NEAR_ROW_IN = ((10.5, 4.0, 2.46), (10.5, 2.0, 2.46), (10.5, 0.0, 2.46), (10.5, -2.0, 2.46), (10.5, -4.0, 2.46))
ROWS = ("far", "near")
THESIS_STEADY_STATE_ERROR_IN = 1e-2
THESIS_DEVIATION_FROM_SIMULATION_IN = 1e-2
SIM_DECIMATE = 5  # overlay samples: every 5th tick of the ideal arm (20 Hz)

Point3 = Annotated[list[float], Field(min_length=3, max_length=3)]


# -- motion helpers shared with spatial_update and kinematic_calibration ---------------------------
def start_move_to(station: Station, target_in) -> None:
    """Station.start_move_to, kept under this name for the sequences that import it from here."""
    station.start_move_to(target_in)


def averaged_point(station: Station, n: int, interval_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(mean tracker point, mean encoder angles) of n readings `interval_s` apart.

    Spread in time, the mean beats down the drives' hold jitter as well as the tracker's noise;
    the encoder angles are averaged at the same instants, so the pair belongs together.
    """
    points, joints = [], []
    for i in range(n):
        if i:
            station.wait(interval_s)
        points.append(station.measure(1)[0])
        joints.append(station.state().joints_rad)
    return np.mean(points, axis=0), np.mean(np.asarray(joints, dtype=float), axis=0)


# -- parameters ---------------------------------------------------------------------------------
class FieldOfMotionParams(SequenceParams):
    start_pose_deg: list[float] = Field(list(START_POSE_DEG), min_length=4, max_length=4,
                                        description="The stored start pose, joints 1-4 in degrees; every trial "
                                                    "starts there after joint-level moves")
    far_row_in: list[Point3] = Field([list(p) for p in FAR_ROW_IN], min_length=1, max_length=20,
                                     description="Far-field points (arm nearly stretched), [x, y, z] inches, in "
                                                 "the order visited")
    near_row_in: list[Point3] = Field([list(p) for p in NEAR_ROW_IN], min_length=1, max_length=20,
                                      description="Near-field points (arm folded), [x, y, z] inches, in the order "
                                                  "visited")
    trials: int = Field(8, ge=1, le=100, description="Trials of each row (3.4.1: 8)")
    quiet_s: float = Field(10.0, gt=0.0, le=600.0, allow_inf_nan=False,
                           description="A move is cut off when the tracker has reported no point for this "
                                       "long, seconds (3.4.1: 10)")
    trigger_spacing_in: float = Field(0.01, gt=0.0, le=1.0, allow_inf_nan=False,
                                      description="The tracker reports a point every this much travel, inches "
                                                  "(3.4.1: 0.01)")
    max_move_s: float = Field(120.0, gt=0.0, le=3600.0, allow_inf_nan=False,
                              description="A move still reporting points after this long is cut off anyway, "
                                          "seconds (counted in the summary's timed_out)")
    final_points: int = Field(10, ge=1, le=1000, description="Tracker points averaged for the final point of "
                                                             "each move, taken final_interval_s apart")
    final_interval_s: float = Field(0.1, ge=0.0, le=10.0, allow_inf_nan=False,
                                    description="Time between the final-point readings, seconds")
    simulate: bool = Field(True, description="Add the ideal-arm simulation overlay with the same cut-off times")
    calibration_vector: list[float] | None = Field(
        None, min_length=10, max_length=10,
        description="Kinematic parameters for the controller during the run, in the order "
                    f"{', '.join(ArmParameters.CALIBRATION_NAMES)} (inches and radians); none: the controller's "
                    "own. Restored afterwards.")
    initialize_encoders: bool = Field(True, description="Run the tracker-guided encoder initialization (3.2.3) "
                                                        "first; off only if the encoders are already zeroed")

    @field_validator("calibration_vector")
    @classmethod
    def _valid_parameters(cls, v):
        if v is not None:
            try:
                ArmParameters().from_calibration_vector(v)
            except InvalidInput as exc:
                raise ValueError(f"not valid kinematic parameters: {exc}") from None
        return v


# -- measurement --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Segment:
    """One move of one trial: from the command to the cut-off."""

    row: str
    point: int  # 0-based index in the row
    trial: int  # 0-based
    target_in: np.ndarray  # (3,)
    t_s: np.ndarray  # (N,) tracker point times since the command
    points_in: np.ndarray  # (N, 3) distance-triggered tracker points
    cutoff_s: float  # command to cut-off
    final_in: np.ndarray  # (3,) static reading at the cut-off
    final_joints_rad: np.ndarray  # (4,) encoder angles averaged over the same readings
    timed_out: bool

    @property
    def error_in(self) -> np.ndarray:
        return self.final_in - self.target_in


@dataclass(frozen=True)
class FieldOfMotionData:
    start_pose_rad: tuple[float, ...]
    start_tip_in: np.ndarray
    rows: dict[str, np.ndarray]  # name -> (P, 3) targets
    segments: list[Segment]

    def of(self, row: str, point: int | None = None) -> list[Segment]:
        return [s for s in self.segments if s.row == row and (point is None or s.point == point)]


def _rows(params: FieldOfMotionParams) -> dict[str, np.ndarray]:
    return {"far": np.asarray(params.far_row_in, dtype=float), "near": np.asarray(params.near_row_in, dtype=float)}


def _run_to_cutoff(station: Station, row: str, k: int, trial: int, target, params: FieldOfMotionParams) -> Segment:
    t_cmd = station.state().t_s
    start_move_to(station, target)
    times, points = [], []
    last = t_cmd
    timed_out = False
    while True:
        now = station.state().t_s
        remaining = last + params.quiet_s - now
        if remaining <= 1e-6:
            break
        if now - t_cmd >= params.max_move_s:
            timed_out = True
            break
        station.wait(min(remaining, 1.0, t_cmd + params.max_move_s - now))
        for t, x, y, z in station.drain_tracker_points():
            times.append(t - t_cmd)
            points.append((x, y, z))
            last = t
    cutoff = station.state().t_s - t_cmd
    final, joints = averaged_point(station, params.final_points, params.final_interval_s)
    return Segment(row, k, trial, np.asarray(target, dtype=float), np.asarray(times, dtype=float),
                   np.asarray(points, dtype=float).reshape(-1, 3), cutoff, final, joints, timed_out)


def measure_field_of_motion(station: Station, params: FieldOfMotionParams, progress: Progress,
                            arm_parameters: ArmParameters | None = None) -> FieldOfMotionData:
    """The trials of both rows on `station` (encoders already zeroed).

    With `arm_parameters` the controller uses those kinematic parameters for the run and gets
    its own back afterwards, whatever happens.
    """
    rows = _rows(params)
    q_start = tuple(a * DEG for a in params.start_pose_deg)
    original = station.parameters()
    if arm_parameters is not None:
        station.set_parameters(arm_parameters)
    segments: list[Segment] = []
    total = params.trials * sum(len(r) for r in rows.values())
    try:
        station.place_smr("tip")
        for row, targets in rows.items():
            for trial in range(params.trials):
                progress(len(segments) / total, f"{row} field, trial {trial + 1} of {params.trials}: joint-level "
                                                "moves to the start pose")
                station.move_joints(q_start, timeout_s=120.0)
                station.start_distance_trigger(params.trigger_spacing_in)
                for k, target in enumerate(targets):
                    progress(len(segments) / total, f"{row} field, trial {trial + 1} of {params.trials}: point "
                                                    f"{k + 1} of {len(targets)} {np.round(target, 3).tolist()} in")
                    segments.append(_run_to_cutoff(station, row, k, trial, target, params))
                station.stop_distance_trigger()
            station.move_joints(q_start, timeout_s=120.0)
    finally:
        if arm_parameters is not None:
            station.set_parameters(original)
    start_tip = np.asarray(tip_position(original, q_start))
    return FieldOfMotionData(q_start, start_tip, rows, segments)


# -- averaging and the simulated overlay ----------------------------------------------------------
@dataclass(frozen=True)
class PointAverage:
    """The 8 trials of one point on the base trial's time stamps (Figures 3.10-3.11)."""

    t_s: np.ndarray
    relative_in: np.ndarray  # (N, 3) commanded minus measured, mean over trials
    cutoff_s: float  # the base trial's command-to-cut-off time


def average_trials(segments: list[Segment]) -> PointAverage:
    """Interpolate every trial to the time stamps of the trial with the fewest points; average."""
    usable = [s for s in segments if len(s.t_s) >= 2]
    if not usable:  # the tip was already there: nothing moved far enough to trigger a point
        base = min(segments, key=lambda s: s.cutoff_s)
        rel = np.mean([s.target_in - s.final_in for s in segments], axis=0)
        return PointAverage(np.zeros(1), rel[None, :], base.cutoff_s)
    base = min(usable, key=lambda s: len(s.t_s))
    t = base.t_s
    rel = [np.column_stack([np.interp(t, s.t_s, s.target_in[i] - s.points_in[:, i]) for i in range(3)])
           for s in usable]
    return PointAverage(t, np.mean(rel, axis=0), base.cutoff_s)


def simulate_overlay(data: FieldOfMotionData, averages: dict[tuple[str, int], PointAverage], settings
                     ) -> dict[tuple[str, int], tuple[np.ndarray, np.ndarray]]:
    """The ideal arm from the start pose, each move run for the base trial's cut-off time.

    Returns per (row, point) the times since the command and the relative position (commanded
    minus true tip), every SIM_DECIMATE ticks.
    """
    out = {}
    for row, targets in data.rows.items():
        runner = OfflineRunner.ideal(settings=settings)
        runner.start_at(data.start_pose_rad)
        cycle, lab, arm = runner.cycle, runner.lab, runner.lab.arm
        dt = cycle.period_s
        for k, target in enumerate(targets):
            t0 = lab.time_s
            cycle.move_to(tuple(float(v) for v in target))
            times, tips = [], []
            for i in range(int(math.ceil(averages[(row, k)].cutoff_s / dt - 1e-9))):
                if i % SIM_DECIMATE == 0:
                    times.append(lab.time_s - t0)
                    tips.append(arm.true_point("tip"))
                cycle.tick(lab.time_s, dt)  # OfflineRunner.tick, inlined: the overlay's hot loop
                lab.step(dt)
            out[(row, k)] = (np.asarray(times), np.asarray(target)[None, :] - np.asarray(tips))
    return out


# -- the result ---------------------------------------------------------------------------------------
def steady_state_summary(data: FieldOfMotionData) -> dict:
    """mean_steady_state_error_in over every move, and per row the same with a figure per point."""
    def stats(segs: list[Segment]) -> dict:
        e = np.array([s.error_in for s in segs])
        norm = np.linalg.norm(e, axis=1)
        return {"mean_steady_state_error_in": float(norm.mean()),
                "mean_steady_state_xy_error_in": float(np.linalg.norm(e[:, :2], axis=1).mean()),
                "max_steady_state_error_in": float(norm.max()), "mean_error_xyz_in": e.mean(axis=0).tolist()}

    out = stats(data.segments)
    for row, targets in data.rows.items():
        segs = data.of(row)
        out[row] = stats(segs)
        out[row]["points"] = [{"target_in": targets[k].tolist(), **stats(data.of(row, k)),
                               "mean_cutoff_s": float(np.mean([s.cutoff_s for s in data.of(row, k)]))}
                              for k in range(len(targets))]
    last = [s.points_in[-1] - s.target_in for s in data.segments if len(s.points_in)]
    out["mean_last_triggered_point_error_in"] = (float(np.linalg.norm(last, axis=1).mean()) if last else None)
    out["moves"] = len(data.segments)
    out["timed_out"] = int(sum(s.timed_out for s in data.segments))
    out["mean_cutoff_s"] = float(np.mean([s.cutoff_s for s in data.segments]))
    return out


def _merge_on_time(t_a, a, t_b, b):
    """One sorted time column for two series sampled at different times (NaN where absent)."""
    t = np.concatenate([t_a, t_b])
    order = np.argsort(t, kind="stable")
    col_a = np.concatenate([a, np.full(len(t_b), math.nan)])[order]
    col_b = np.concatenate([np.full(len(t_a), math.nan), b])[order]
    return t[order], col_a, col_b


def field_of_motion_result(params: FieldOfMotionParams, data: FieldOfMotionData, settings,
                           simulate: bool, station: Station | None = None) -> Result:
    averages = {(row, k): average_trials(data.of(row, k)) for row, targets in data.rows.items()
                for k in range(len(targets))}
    sims = offload.compute(station, simulate_overlay, data, averages, settings) if simulate else {}
    summary = steady_state_summary(data)
    series: dict[str, object] = {}
    charts: list[ChartSpec] = []

    # Figure 3.9: the path schematic (x-y): trial 1's tracker path (every 5th point), the arm at
    # the start pose, the start tip and the rows' points (drawn last, on top).
    xs, cols = [], {"path_far": [], "path_near": [], "arm": [], "start": [], "far": [], "near": []}

    def add(kind, pts):
        pts = np.asarray(pts, dtype=float).reshape(-1, 3)
        for name in cols:
            cols[name].extend(pts[:, 1] if name == kind else [math.nan] * len(pts))
        xs.extend(pts[:, 0])

    for row in ROWS:
        first = [s for s in data.of(row) if s.trial == 0 and len(s.points_in)]
        if first:
            add(f"path_{row}", np.vstack([s.points_in for s in first])[::5])
    add("arm", joint_origins(ArmParameters(), data.start_pose_rad)[1:])
    add("start", [data.start_tip_in])
    for row in ROWS:
        add(row, data.rows[row])
    series["schematic_x_in"] = xs
    for name, col in cols.items():
        series[f"schematic_{name}_y_in"] = col
    charts.append(ChartSpec("Field of motion: path schematic (trial 1's tracker points)", "schematic_x_in",
                            tuple(f"schematic_{n}_y_in" for n in cols), "x (in)", "y (in)", kind="scatter",
                            y_labels=("far-field path", "near-field path", "arm at the start pose (joints)",
                                      "start tip", "far-field points", "near-field points"), equal_axes=True))

    # Figures 3.10-3.11: relative x and y vs time per point, measured mean and simulation.
    deviation = {row: [] for row in ROWS}
    for axis, name in ((0, "x"), (1, "y")):
        for row in ROWS:
            for k in range(len(data.rows[row])):
                avg = averages[(row, k)]
                key = f"{row}_p{k + 1}_{name}"
                if (row, k) in sims:
                    ts, rel_s = sims[(row, k)]
                    t, measured, simulated = _merge_on_time(avg.t_s, avg.relative_in[:, axis], ts, rel_s[:, axis])
                    if axis == 0:
                        sim_at = np.column_stack([np.interp(avg.t_s, ts, rel_s[:, i]) for i in range(2)])
                        deviation[row].append(np.linalg.norm(avg.relative_in[:, :2] - sim_at, axis=1))
                else:
                    t, measured, simulated = avg.t_s, avg.relative_in[:, axis], np.full(len(avg.t_s), math.nan)
                series[f"{key}_t_s"] = t
                series[f"{key}_measured_in"] = measured
                series[f"{key}_simulated_in"] = simulated
                target = np.round(data.rows[row][k], 3).tolist()
                charts.append(ChartSpec(f"{row.capitalize()} field, point {k + 1} {target}: relative {name} vs time "
                                        f"(mean of {params.trials} trials)", f"{key}_t_s",
                                        (f"{key}_measured_in", f"{key}_simulated_in"), "time since the command (s)",
                                        f"commanded {name} - measured {name} (in)", kind="scatter",
                                        y_labels=("measured (trial mean)", "simulated (ideal arm)")))
    if sims:
        for row in ROWS:
            d = np.concatenate(deviation[row])
            summary[row]["deviation_from_simulation_rms_in"] = float(np.sqrt(np.mean(d ** 2)))
            summary[row]["deviation_from_simulation_max_in"] = float(d.max())
        d = np.concatenate([np.concatenate(deviation[r]) for r in ROWS])
        summary["deviation_from_simulation_rms_in"] = float(np.sqrt(np.mean(d ** 2)))
        summary["deviation_from_simulation_max_in"] = float(d.max())

    # Figure 3.12: mean steady-state error per point, x and y (and the 3-D norm).
    for row in ROWS:
        pts = summary[row]["points"]
        series[f"{row}_point"] = np.arange(1, len(pts) + 1)
        series[f"{row}_error_x_in"] = [p["mean_error_xyz_in"][0] for p in pts]
        series[f"{row}_error_y_in"] = [p["mean_error_xyz_in"][1] for p in pts]
        series[f"{row}_error_norm_in"] = [p["mean_steady_state_error_in"] for p in pts]
        charts.append(ChartSpec(f"{row.capitalize()} field: mean steady-state error per point", f"{row}_point",
                                (f"{row}_error_x_in", f"{row}_error_y_in", f"{row}_error_norm_in"), "point",
                                "final - commanded (in)", kind="scatter",
                                y_labels=("x (mean)", "y (mean)", "|3-D error| (mean)")))

    # Every move's error, for the CSV.
    series["move_row"] = [ROWS.index(s.row) + 1 for s in data.segments]
    series["move_point"] = [s.point + 1 for s in data.segments]
    series["move_trial"] = [s.trial + 1 for s in data.segments]
    series["move_cutoff_s"] = [s.cutoff_s for s in data.segments]
    for i, c in enumerate("xyz"):
        series[f"move_error_{c}_in"] = [s.error_in[i] for s in data.segments]
    summary.update({"trials": params.trials, "start_pose_deg": list(params.start_pose_deg),
                    "start_tip_in": data.start_tip_in.tolist(),
                    "kinematic_parameters": "given" if params.calibration_vector is not None else "controller's own",
                    "thesis": {"steady_state_error_in": THESIS_STEADY_STATE_ERROR_IN,
                               "deviation_from_simulation_in": THESIS_DEVIATION_FROM_SIMULATION_IN}})
    return Result(summary, series, charts)


class FieldOfMotion(Sequence):
    name = "field_of_motion"
    title = "Field of motion: transient motion and steady-state error"
    thesis_section = "3.4.1"
    description = ("From a stored start pose, inverse-Jacobian moves along a far-field row (arm nearly stretched) "
                   "and a near-field row (arm folded) of points, each cut off when the tracker (a point every "
                   "0.01 in) has reported nothing for 10 s; joint-level moves back to the start; 8 trials. Trials "
                   "averaged on one time base, an ideal-arm simulation overlaid with the same cut-off times, and "
                   "the steady-state error per point (Figures 3.9-3.12).")
    Params = FieldOfMotionParams

    def run(self, station: Station, params: FieldOfMotionParams, progress: Progress) -> Result:
        override = None
        if params.calibration_vector is not None:
            try:
                override = station.parameters().from_calibration_vector(params.calibration_vector)
            except InvalidInput as exc:
                raise InvalidInput("calibration_vector", str(exc)) from None
        init_share = 0.03 if params.initialize_encoders else 0.0
        if params.initialize_encoders:
            initialize_encoders(station, progress.span(0.0, init_share, "encoder initialization: "))
        data = measure_field_of_motion(station, params, progress.span(init_share, 0.97), override)
        progress.span(0.97, 1.0)(0.0, "averaging the trials" + (" and simulating the ideal arm"
                                                               if params.simulate else ""))
        return field_of_motion_result(params, data, station.settings(), params.simulate, station)
