"""Standard deviation of the robot in steady-state servoing (thesis 3.3.2, Table 3.2).

The arm drives to a target under inverse-Jacobian control and holds it; then, with the
controller still running, the tracker takes a point at the tool tip every 2 s, 513 points over
1026 s. The spread of those points is the servo's steady-state jitter.

The thesis let the arm servo for over an hour first to be sure it had settled. The simulated
approach is exponential with a time constant of 1 / (gain x loop rate) = 1 s at the defaults, so
`settle_s` (30 s) leaves nothing of the approach; raise it to hold longer.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from .base import ChartSpec, Progress, Result, Sequence, SequenceParams
from .encoder_initialization import initialize_encoders
from .station import Station

TABLE_3_2_STD_IN = (0.000339, 0.0001837, 0.0001187)


class ServoSteadyStateParams(SequenceParams):
    target_in: list[float] = Field([10.0, 8.0, 2.46], min_length=3, max_length=3,
                                   description="Target the tool tip holds, [x, y, z] inches (default: the first "
                                               "desired point of 3.4.2; the thesis does not give its own)")
    settle_s: float = Field(30.0, ge=0.0, le=7200.0, allow_inf_nan=False,
                            description="Time to hold the target before the first point, seconds (thesis: over "
                                        "an hour; the simulated approach is settled in seconds)")
    interval_s: float = Field(2.0, gt=0.0, le=600.0, allow_inf_nan=False,
                              description="Time between tracker points, seconds (3.3.2: 2)")
    points: int = Field(513, ge=2, le=100_000, description="Tracker points to take (3.3.2: 513)")
    initialize_encoders: bool = Field(True, description="Run the tracker-guided encoder initialization (3.2.3) "
                                                        "first; off only if the encoders are already zeroed")


class ServoSteadyState(Sequence):
    name = "servo_steady_state"
    title = "Servo steady state"
    thesis_section = "3.3.2"
    description = ("The arm holds a target under inverse-Jacobian control while the tracker takes a tool-tip "
                   "point every 2 s, 513 points over 1026 s; the standard deviation in x, y and z is the servo's "
                   "steady-state jitter (Table 3.2).")
    Params = ServoSteadyStateParams

    def run(self, station: Station, params: ServoSteadyStateParams, progress: Progress) -> Result:
        init_share = 0.05 if params.initialize_encoders else 0.0
        if params.initialize_encoders:
            initialize_encoders(station, progress.span(0.0, init_share, "encoder initialization: "))
        target = tuple(params.target_in)
        progress.span(init_share, init_share + 0.01)(0.0, f"moving the tool tip to {list(target)} in")
        station.move_to(target, timeout_s=120.0)
        hold = progress.span(init_share + 0.01, init_share + 0.05)
        hold(0.0, f"holding the target for {params.settle_s:g} s before measuring")
        station.wait(params.settle_s)
        station.place_smr("tip")
        measure = progress.span(init_share + 0.05, 1.0)
        t0 = station.state().t_s
        times, points = [], []
        for i in range(params.points):
            station.wait(params.interval_s)  # a point at the end of each interval: 513 x 2 s = 1026 s
            points.append(station.measure(1)[0])
            times.append(station.state().t_s - t0)
            if i % 8 == 0 or i == params.points - 1:
                measure((i + 1) / params.points, f"point {i + 1} of {params.points} "
                                                  f"(every {params.interval_s:g} s)")
        p = np.asarray(points)
        mean = p.mean(axis=0)
        dev = p - mean
        std = p.std(axis=0, ddof=1)
        error = mean - np.asarray(target)
        summary = {"std_in": std.tolist(), "mean_in": mean.tolist(), "target_in": list(target),
                   "mean_error_in": float(np.linalg.norm(error)), "mean_error_xyz_in": error.tolist(),
                   "points": int(len(p)), "duration_s": round(float(times[-1]), 6),
                   "thesis_std_in": list(TABLE_3_2_STD_IN)}
        series = {"t_s": times, "x_in": p[:, 0], "y_in": p[:, 1], "z_in": p[:, 2],
                  "dx_in": dev[:, 0], "dy_in": dev[:, 1], "dz_in": dev[:, 2]}
        charts = [
            ChartSpec("Tool tip while holding the target", "t_s", ("dx_in", "dy_in", "dz_in"), "time (s)",
                      "deviation from the mean (in)", kind="line", y_labels=("x", "y", "z")),
            ChartSpec("Tool tip in the x-y plane while holding", "dx_in", ("dy_in",), "x deviation (in)",
                      "y deviation (in)", kind="scatter", y_labels=("points",), equal_axes=True),
        ]
        return Result(summary, series, charts)
