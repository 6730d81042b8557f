"""Standard deviation of the laser tracker (thesis 3.3.1, Table 3.1).

The SMR sits untouched in a fixed nest on the base plate and the tracker takes 1000 points.
The arm plays no part, so the encoders need not be initialized.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from sim.tracker import TABLE_3_1_STD_IN

from .base import ChartSpec, Progress, Result, Sequence, SequenceParams
from .station import Station

CHUNK = 100  # points per progress report


class TrackerNoiseParams(SequenceParams):
    nest: Literal["base1", "base2", "base3", "base4"] = Field(
        "base1", description="The fixed nest on the base plate the SMR sits in (3.2.2)")
    points: int = Field(1000, ge=2, le=1_000_000, description="Tracker points to take (3.3.1: 1000)")


class TrackerNoise(Sequence):
    name = "tracker_noise"
    title = "Laser tracker noise"
    thesis_section = "3.3.1"
    description = ("The SMR sits untouched in a fixed base-plate nest while the tracker takes 1000 points; the "
                   "standard deviation in x, y and z is the tracker's own noise (Table 3.1).")
    Params = TrackerNoiseParams

    def run(self, station: Station, params: TrackerNoiseParams, progress: Progress) -> Result:
        progress(0.0, f"SMR in the {params.nest} nest")
        station.place_smr(params.nest)
        chunks = []
        taken = 0
        while taken < params.points:
            n = min(CHUNK, params.points - taken)
            chunks.append(station.measure(n))
            taken += n
            progress(taken / params.points, f"{taken} of {params.points} tracker points")
        station.place_smr("tip")  # back where the console's tracker view expects it
        points = np.vstack(chunks)
        mean = points.mean(axis=0)
        dev = points - mean
        std = points.std(axis=0, ddof=1)
        summary = {"std_in": std.tolist(), "mean_in": mean.tolist(), "points": int(len(points)),
                   "nest": params.nest, "thesis_std_in": list(TABLE_3_1_STD_IN)}
        series = {"point": np.arange(1, len(points) + 1), "x_in": points[:, 0], "y_in": points[:, 1],
                  "z_in": points[:, 2], "dx_in": dev[:, 0], "dy_in": dev[:, 1], "dz_in": dev[:, 2]}
        charts = [
            ChartSpec("Tracker points about their mean", "point", ("dx_in", "dy_in", "dz_in"), "point",
                      "deviation from the mean (in)", kind="scatter", y_labels=("x", "y", "z")),
            ChartSpec("Tracker points in the x-y plane", "dx_in", ("dy_in",), "x deviation (in)",
                      "y deviation (in)", kind="scatter", y_labels=("points",), equal_axes=True),
        ]
        return Result(summary, series, charts)
