"""Encoder initialization with the tracker (thesis 3.2.3).

The encoders are incremental and there are no homing switches, so at every power-on the counts
start at 0 wherever the arm happens to be. The thesis zeroed them once against an angle bar
(the links stretched along x), stored a tracker point in each of the four nests there, and at
every power-on drove the nests back to those points one joint at a time: SMR on link 1's nest,
drive joint 1 until the nest is within 0.001 in of its stored point; SMR on link 2's nest,
joint 2; link 3, joint 3; the tool tip, joint 4; then zero all counts.

How far to turn a joint: with the joints before it already at zero, a nest turns about that
joint's axis, whose position at the zero pose follows from the nominal link lengths. The angle
between the measured and the stored nest about that axis is the correction; a joint-level move
applies it and the nest is measured again, until it is within tolerance. The nominal axis is a
few thousandths of an inch off the true one, so each iteration shrinks the distance about a
thousandfold and two or three suffice. Each nest must end within the tolerance (0.001 in);
the routine keeps correcting until a tenth of it (AIM_FRACTION) or its move budget is spent.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from sim.kinematics import DEG, ArmParameters

from .base import Progress, Result, Sequence, SequenceParams, ChartSpec
from .station import Station, StationError

INIT_ORDER = ((1, "link1"), (2, "link2"), (3, "link3"), (4, "tip"))
# The thesis accepts 0.001 in at each nest; the routine aims at a tenth of that, because an
# error left at an inner nest grows by the lever ratio further out (0.001 in at the link-3 nest
# is 0.0035 in at the tool tip, across the plane joint 4 cannot correct).
AIM_FRACTION = 0.1


def correction_angle_rad(joint: int, measured, stored, params: ArmParameters) -> float:
    """How far to turn `joint` (1-4) to bring its nest from `measured` to `stored`.

    Assumes the joints before it are at their kinematic zero, so its axis sits where the
    nominal geometry puts it at the zero pose: joints 1-3 about z at x = 0, L1, L1 + L2;
    joint 4 pitching about y at x = L1 + L2 + L3, at the tool height.
    """
    L1, L2, L3 = params.link_lengths_in
    mx, my, mz = measured
    sx, sy, sz = stored
    if joint in (1, 2, 3):
        cx = (0.0, L1, L1 + L2)[joint - 1]
        a = math.atan2(sy, sx - cx) - math.atan2(my, mx - cx)
    elif joint == 4:
        cx, cz = L1 + L2 + L3, params.tool_height_in
        # tip z = h - L4 sin(q4): the pitch angle is measured from +x toward -z.
        a = math.atan2(-(sz - cz), sx - cx) - math.atan2(-(mz - cz), mx - cx)
    else:
        raise ValueError(f"joint {joint!r} does not exist; joints are numbered 1-4")
    return (a + math.pi) % (2 * math.pi) - math.pi


def time_averaged_point(station: Station, n: int, interval_s: float) -> np.ndarray:
    """The mean of n tracker points taken interval_s apart.

    Spread in time, the average beats down the drives' hold jitter as well as the tracker's
    noise: an instantaneous burst of points would see one random instant of the jitter, which
    at the outer nests is a few 1e-4 in (a count of joint 1 is 5e-4 in at the tool tip).
    """
    points = []
    for i in range(n):
        if i:
            station.wait(interval_s)
        points.append(station.measure(1)[0])
    return np.mean(points, axis=0)


def lever_arm_in(joint: int, measured, params: ArmParameters) -> float:
    """Distance of the nest from the joint's nominal axis (how far a radian moves it)."""
    L1, L2, L3 = params.link_lengths_in
    if joint in (1, 2, 3):
        return math.hypot(measured[0] - (0.0, L1, L1 + L2)[joint - 1], measured[1])
    return math.hypot(measured[0] - (L1 + L2 + L3), measured[2] - params.tool_height_in)


def initialize_encoders(station: Station, progress: Progress, tolerance_in: float = 0.001,
                        points_per_reading: int = 20, max_iterations: int = 8,
                        move_timeout_s: float = 60.0, dwell_s: float = 1.0,
                        reading_interval_s: float = 0.1) -> dict:
    """Run the tracker-guided initialization; returns what it did (per joint), counts zeroed."""
    stored = station.reference_nest_points()
    params = station.parameters()
    history = {"joint": [], "iteration": [], "distance_in": [], "correction_deg": []}
    final_distance, iterations = [], []
    station.stop()
    # The joint targets, kept here: re-reading them from the encoders before each move would
    # re-target the joints already placed at their hold jitter, a random walk over the routine.
    held = list(station.state().joints_rad)
    for k, (joint, nest) in enumerate(INIT_ORDER):
        step = progress.span(k / 4, (k + 1) / 4)
        step(0.0, f"joint {joint}: SMR in the {nest} nest")
        station.place_smr(nest)
        target = np.asarray(stored[nest])
        aim = tolerance_in * AIM_FRACTION
        for it in range(max_iterations + 1):
            station.wait(dwell_s)  # let the joint's P law finish the last few counts
            measured = time_averaged_point(station, points_per_reading, reading_interval_s)
            distance = float(np.linalg.norm(measured - target))
            correction = correction_angle_rad(joint, measured, target, params)
            history["joint"].append(joint)
            history["iteration"].append(it)
            history["distance_in"].append(distance)
            history["correction_deg"].append(correction / DEG)
            # Done at the aim; or within tolerance when turning this joint cannot help any more
            # (what is left lies across its plane of motion, from the joints before it).
            futile = distance <= tolerance_in and abs(correction) * lever_arm_in(joint, measured, params) < aim
            if distance <= aim or futile or it == max_iterations:
                break
            step(min(0.9, (it + 1) / 4), f"joint {joint}: nest {distance:.4f} in from its stored point, "
                                         f"turning {correction / DEG:+.4f} deg")
            held[joint - 1] += correction
            station.move_joints(held, timeout_s=move_timeout_s)
        if distance > tolerance_in:
            raise StationError(f"encoder initialization: the {nest} nest is still {distance:.5f} in from its "
                               f"stored point after {it} moves of joint {joint} (tolerance {tolerance_in:g} in)")
        final_distance.append(distance)
        iterations.append(it)
    progress(1.0, "zeroing every encoder at the initialization pose")
    station.stop()
    counts_before = station.state().counts
    station.zero_encoders((1, 2, 3, 4))
    station.place_smr("tip")
    cpr = params.encoder_counts_per_rev
    return {"final_distance_in": final_distance, "moves": iterations,
            "counts_at_zero_pose": list(counts_before),
            "power_on_offset_deg": [-c * 360.0 / n for c, n in zip(counts_before, cpr)],
            "history": history}


class EncoderInitializationParams(SequenceParams):
    tolerance_in: float = Field(0.001, gt=0.0, le=0.1, allow_inf_nan=False,
                                description="How close each nest must come to its stored point, inches (3.2.3)")
    points_per_reading: int = Field(20, ge=1, le=1000,
                                    description="Tracker points averaged for each reading of a nest, "
                                                "taken reading_interval_s apart")
    reading_interval_s: float = Field(0.1, ge=0.0, le=10.0, allow_inf_nan=False,
                                      description="Time between the points of one reading, seconds")
    max_moves_per_joint: int = Field(8, ge=1, le=50,
                                     description="Corrective joint moves allowed per joint before giving up")


class EncoderInitialization(Sequence):
    name = "encoder_initialization"
    title = "Encoder initialization"
    thesis_section = "3.2.3"
    description = ("The tracker-guided encoder initialization done at every power-on: drive joint 1 until the "
                   "link-1 nest is within 0.001 in of the point stored at the kinematic zero, then joint 2 with "
                   "link 2's nest, joint 3 with link 3's, joint 4 with the tool tip, then zero every count.")
    Params = EncoderInitializationParams

    def run(self, station: Station, params: EncoderInitializationParams, progress: Progress) -> Result:
        done = initialize_encoders(station, progress.span(0.0, 0.98), params.tolerance_in,
                                   params.points_per_reading, params.max_moves_per_joint,
                                   reading_interval_s=params.reading_interval_s)
        h = done.pop("history")
        n = len(h["joint"])
        reading = list(range(n))
        dist_by_joint = {j: [d if jj == j else math.nan for d, jj in zip(h["distance_in"], h["joint"])]
                         for j in (1, 2, 3, 4)}
        series = {"reading": reading, "joint": h["joint"], "move": h["iteration"],
                  "distance_in": h["distance_in"], "correction_deg": h["correction_deg"]}
        for j, col in dist_by_joint.items():
            series[f"distance_joint{j}_in"] = col
        summary = {**done, "tolerance_in": params.tolerance_in, "zeroed": list(station.state().zeroed)}
        charts = [ChartSpec("Distance of each nest from its stored point", "reading",
                            tuple(f"distance_joint{j}_in" for j in (1, 2, 3, 4)), "tracker reading",
                            "distance from stored point (in)", kind="scatter",
                            y_labels=("joint 1 / link-1 nest", "joint 2 / link-2 nest", "joint 3 / link-3 nest",
                                      "joint 4 / tool tip"), y_scale="log")]
        return Result(summary, series, charts)
