"""Variable spatial update rate of the inverse Jacobian, and the bounce answered (thesis 3.4.3, Appendix B).

The thesis's test: the controller still runs at 100 Hz, but the (inverse) Jacobian is
recomputed only when the tip has moved more than a spatial interval since the last update;
intervals from 0.006 in (the floor at 100 Hz for the test's top speed) to 6.0 in (Figures
3.15-3.17, B.1-B.20). Line tracking stayed good up to ~0.5 in; at larger intervals the tip
"bounced" around the target instead of converging, and the thesis left open why, and whether
it depends on the gain (4.2, 4.3).

The move. The thesis does not give its start and end points; it says the path before the first
update looked like Figure 3.13, the single-Jacobian simulation. So the move here is that one:
from the single_jacobian initial pose (30, 30, -110, 0) deg, tip (13.66, 3.41, 2.46) in, to
[10, 8, 2.46] in, 5.87 in away (the largest interval, 6 in, is then longer than the whole move,
as in Figure 3.17). Each run starts at that pose after joint-level moves, runs `run_s` under the
spatial policy, and is measured with the tracker at the tool tip every `sample_s`.

Per run:
- `max_line_deviation_in`: the largest distance of a tracker point from the straight line
  through the measured start point and the target, over the whole run (it includes the ~0.02 in
  kinematic error the tracker sees; `max_line_deviation_fk_in` is the same in the controller's
  own view, the FK of the encoder angles, without it);
- `final_error_in`: the largest distance from the target over the last `window_s` of the run:
  the settled error when the tip converges (the kinematic error), the bounce when it does not;
- `bounce_amplitude_in`: the largest distance of the tip from its own mean position over that
  window, the bounce without the kinematic error (tracker noise and drive jitter, ~5e-4 in, when
  it converges); `window_speed_in_s`: the tip's mean speed over the window;
- the traced x-y path (one chart per interval, like Figures 3.15-3.17 and B.1-B.20).
At the default velocity limits the tip moves up to ~0.024 in per tick (2.4 in/s), so intervals below that
(0.006 to 0.02 in) update at nearly every tick while the tip is fast.

The open question. What the controller holds between updates is a setting
(ControllerSettings.spatial_hold): "velocity", the whole joint velocity command computed at the
last update, or "inverse", only the inverse Jacobian, applied every tick to the present error.
The sweep runs under each holding, and a second sweep runs a few intervals at several gains.
`bounce_holding` in the summary is the holding whose bounce amplitude at intervals of 0.1 in and
more is over ten times the other's and grows with the interval (computed from the runs, None if
neither does); the top-level `intervals_in`, `max_line_deviation_in`, `final_error_in` and
`bounce_amplitude_in` are that holding's (the thesis's behaviour), `by_holding` has both,
`gain_sweep` has amplitude and speed against gain per interval, and `answer` says it in words.
The controller's settings are restored at the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from sim.kinematics import DEG, tip_position

from ..controller import ControllerSettings, settings_from
from .base import ChartSpec, Progress, Result, Sequence, SequenceParams
from .encoder_initialization import initialize_encoders
from .field_of_motion import start_move_to
from .single_jacobian import DEFAULT_INITIAL_POSE_DEG, THESIS_FIRST_DESIRED_IN
from .station import Station

# Appendix B's intervals with Figures 3.15 (0.006), 3.16 (0.50) and 3.17 (6.0), inches.
THESIS_INTERVALS_IN = (0.006, 0.01, 0.015, 0.02, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50, 0.60, 0.70,
                       0.80, 0.90, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
HOLDINGS = ("velocity", "inverse")
Holding = Literal["velocity", "inverse"]
BOUNCE_RATIO = 10.0  # a holding "bounces" when its final error is this many times the other's
# Line tracking counts as good while the largest deviation stays within 2% of the move's length
# (0.12 in here; 0.018 in of it is the kinematic error the tracker sees at every interval), for
# `line_tracking_good_up_to_in`. A choice: the deviations themselves are in the summary.
GOOD_LINE_FRACTION = 0.02


class SpatialUpdateParams(SequenceParams):
    intervals_in: list[float] = Field(list(THESIS_INTERVALS_IN), min_length=1, max_length=100,
                                      description="Spatial update intervals to sweep, inches (Appendix B: "
                                                  "0.006 to 6.0)")
    holdings: list[Holding] = Field(list(HOLDINGS), min_length=1, max_length=2,
                                    description="What the controller holds between updates, each swept: the "
                                                "whole 'velocity' command or only the 'inverse' Jacobian")
    gain_sweep_intervals_in: list[float] = Field([0.1, 1.0, 4.0], max_length=20,
                                                 description="Intervals of the second sweep, over gains, inches "
                                                             "(empty: no gain sweep)")
    gain_sweep_gains: list[float] = Field([0.005, 0.01, 0.02, 0.04], max_length=20,
                                          description="Gains k of the second sweep (the default gain is 0.01)")
    initial_pose_deg: list[float] = Field(list(DEFAULT_INITIAL_POSE_DEG), min_length=4, max_length=4,
                                          description="Start pose of every run, joints 1-4 in degrees (the "
                                                      "single_jacobian pose)")
    target_in: list[float] = Field(list(THESIS_FIRST_DESIRED_IN), min_length=3, max_length=3,
                                   description="Target of every run, [x, y, z] inches")
    run_s: float = Field(25.0, gt=0.0, le=600.0, allow_inf_nan=False,
                         description="Length of each run from the command, seconds")
    window_s: float = Field(10.0, gt=0.0, le=600.0, allow_inf_nan=False,
                            description="The final error is the largest distance from the target over the "
                                        "last this many seconds, seconds")
    sample_s: float = Field(0.05, ge=0.01, le=1.0, allow_inf_nan=False,
                            description="Time between tracker points of the traced path, seconds")
    initialize_encoders: bool = Field(True, description="Run the tracker-guided encoder initialization (3.2.3) "
                                                        "first; off only if the encoders are already zeroed")

    @model_validator(mode="after")
    def _check(self):
        for name in ("intervals_in", "gain_sweep_intervals_in"):
            for i, v in enumerate(getattr(self, name)):
                if not (math.isfinite(v) and 0.0 < v <= 24.0):
                    raise ValueError(f"{name}[{i}]: {v!r} in is outside (0, 24]")
        for i, g in enumerate(self.gain_sweep_gains):
            if not (math.isfinite(g) and 0.0 < g <= 1.0):
                raise ValueError(f"gain_sweep_gains[{i}]: {g!r} is outside (0, 1]")
        if self.window_s > self.run_s:
            raise ValueError(f"window_s ({self.window_s:g}) must not exceed run_s ({self.run_s:g})")
        if len(set(self.holdings)) != len(self.holdings):
            raise ValueError("holdings: each holding once")
        return self


@dataclass(frozen=True)
class SpatialRun:
    holding: str
    interval_in: float
    gain: float
    t_s: np.ndarray  # since the command
    points_in: np.ndarray  # (N, 3) tracker points of the tool tip
    fk_in: np.ndarray  # (N, 3) the controller's view: FK of the encoder angles
    max_line_deviation_in: float
    max_line_deviation_fk_in: float
    final_error_in: float
    final_error_fk_in: float
    bounce_amplitude_in: float
    window_speed_in_s: float


def line_deviation(points, start, end) -> np.ndarray:
    """Distance of each point from the infinite line through start and end."""
    p, a = np.asarray(points, dtype=float), np.asarray(start, dtype=float)
    u = np.asarray(end, dtype=float) - a
    u = u / np.linalg.norm(u)
    d = p - a
    return np.linalg.norm(d - np.outer(d @ u, u), axis=1)


def run_once(station: Station, base: ControllerSettings, q_start, target, holding: str, interval: float,
             gain: float, params: SpatialUpdateParams) -> SpatialRun:
    """One run: joint moves to the start, the spatial policy on, the move, tracker points."""
    station.configure(base)
    station.move_joints(q_start, timeout_s=120.0)
    station.configure(settings_from({"jacobian_update": "spatial", "spatial_interval_in": float(interval),
                                     "spatial_hold": holding, "gain": float(gain)}, base))
    start_measured = station.measure(1)[0]
    start_fk = np.asarray(station.state().tip_fk_in)
    t0 = station.state().t_s
    start_move_to(station, target)
    n = int(round(params.run_s / params.sample_s))
    times, points, fk = [], [], []
    for _ in range(n):
        station.wait(params.sample_s)
        points.append(station.measure(1)[0])
        state = station.state()
        fk.append(state.tip_fk_in)
        times.append(state.t_s - t0)
    station.stop()
    t, p, f = np.asarray(times), np.asarray(points), np.asarray(fk, dtype=float)
    goal = np.asarray(target)
    last = t >= t[-1] - params.window_s + 1e-9
    w = p[last]
    return SpatialRun(
        holding, float(interval), float(gain), t, p, f,
        max_line_deviation_in=float(line_deviation(p, start_measured, goal).max()),
        max_line_deviation_fk_in=float(line_deviation(f, start_fk, goal).max()),
        final_error_in=float(np.linalg.norm(w - goal, axis=1).max()),
        final_error_fk_in=float(np.linalg.norm(f[last] - goal, axis=1).max()),
        bounce_amplitude_in=float(np.linalg.norm(w - w.mean(axis=0), axis=1).max()),
        window_speed_in_s=float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum() / params.window_s))


def bounce_holding(amplitude_by_holding: dict[str, list[float]], intervals: list[float]) -> str | None:
    """The holding whose bounce amplitude at the intervals >= 0.1 in is > BOUNCE_RATIO times the other's.

    Judged on the median over those intervals, and only if it also grows with the interval (its
    amplitude at the largest interval above its amplitude at the smallest).
    """
    if len(amplitude_by_holding) < 2:
        return None
    large = [i for i, v in enumerate(intervals) if v >= 0.1] or list(range(len(intervals)))
    med = {h: float(np.median([a[i] for i in large])) for h, a in amplitude_by_holding.items()}
    (h1, m1), (_, m2) = sorted(med.items(), key=lambda kv: -kv[1])
    a = amplitude_by_holding[h1]
    lo, hi = int(np.argmin(intervals)), int(np.argmax(intervals))
    if m1 > BOUNCE_RATIO * m2 and a[hi] > a[lo]:
        return h1
    return None


class SpatialUpdate(Sequence):
    name = "spatial_update"
    title = "Variable spatial update rate of the inverse Jacobian"
    thesis_section = "3.4.3"
    description = ("The Jacobian recomputed only after the tip moves a spatial interval (0.006 to 6.0 in, Appendix "
                   "B), the controller still at 100 Hz: per interval the traced path, the largest deviation from "
                   "the straight line and the settled error or bounce amplitude (Figures 3.15-3.17, B.1-B.20); "
                   "swept holding the whole velocity command and holding only the inverse Jacobian, and over "
                   "gains, to answer which produces the bounce and how it scales.")
    Params = SpatialUpdateParams

    def run(self, station: Station, params: SpatialUpdateParams, progress: Progress) -> Result:
        init_share = 0.03 if params.initialize_encoders else 0.0
        if params.initialize_encoders:
            initialize_encoders(station, progress.span(0.0, init_share, "encoder initialization: "))
        base = station.settings()
        arm = station.parameters()
        q_start = tuple(a * DEG for a in params.initial_pose_deg)
        start_tip = np.asarray(tip_position(arm, q_start))
        target = tuple(params.target_in)
        plan = [(h, s, base.gain) for h in params.holdings for s in params.intervals_in]
        plan += [(h, s, g) for h in params.holdings for s in params.gain_sweep_intervals_in
                 for g in params.gain_sweep_gains if not (g == base.gain and s in params.intervals_in)]
        runs: list[SpatialRun] = []
        work = progress.span(init_share, 0.99)
        station.place_smr("tip")
        try:
            for i, (h, s, g) in enumerate(plan):
                work(i / len(plan), f"holding the {h}, update every {s:g} in, gain {g:g} ({i + 1} of {len(plan)})")
                runs.append(run_once(station, base, q_start, target, h, s, g, params))
        finally:
            station.configure(base)
        return _result(params, base, start_tip, target, runs)


FIELDS = ("max_line_deviation_in", "max_line_deviation_fk_in", "final_error_in", "final_error_fk_in",
          "bounce_amplitude_in", "window_speed_in_s")


def _result(params: SpatialUpdateParams, base: ControllerSettings, start_tip, target, runs: list[SpatialRun]
            ) -> Result:
    def find(h, s, g):
        return next(r for r in runs if r.holding == h and r.interval_in == s and r.gain == g)

    intervals = list(params.intervals_in)
    length = float(np.linalg.norm(np.asarray(target) - start_tip))
    by_holding = {}
    for h in params.holdings:
        rs = [find(h, s, base.gain) for s in intervals]
        by_holding[h] = {"intervals_in": intervals, **{f: [getattr(r, f) for r in rs] for f in FIELDS}}
        by_holding[h]["line_tracking_good_up_to_in"] = _good_up_to(intervals, by_holding[h]["max_line_deviation_in"],
                                                                   GOOD_LINE_FRACTION * length)
    bouncing = bounce_holding({h: v["bounce_amplitude_in"] for h, v in by_holding.items()}, intervals)
    main = bouncing or ("velocity" if "velocity" in by_holding else params.holdings[0])
    gain_sweep = {h: {f"{s:g}": {"interval_in": s, "gains": list(params.gain_sweep_gains),
                                 **{f: [getattr(find(h, s, g), f) for g in params.gain_sweep_gains] for f in FIELDS}}
                      for s in params.gain_sweep_intervals_in}
                  for h in params.holdings}
    summary = {
        "intervals_in": intervals,
        "max_line_deviation_in": by_holding[main]["max_line_deviation_in"],
        "final_error_in": by_holding[main]["final_error_in"],
        "bounce_amplitude_in": by_holding[main]["bounce_amplitude_in"],
        "holding": main, "bounce_holding": bouncing,
        "line_tracking_good_up_to_in": by_holding[main]["line_tracking_good_up_to_in"],
        "by_holding": by_holding, "gain_sweep": gain_sweep,
        "gain": base.gain, "start_tip_in": np.asarray(start_tip).tolist(), "target_in": list(target),
        "move_length_in": length, "good_line_tracking_within_in": GOOD_LINE_FRACTION * length,
        "run_s": params.run_s, "window_s": params.window_s,
        "thesis": {"line_tracking_good_up_to_in": 0.5,
                   "bounce": "visible for intervals above ~1e-2 in, worst at 6 in (3.4.3, 4.2)"},
    }
    summary["answer"] = _answer(summary, params)

    series: dict[str, object] = {}
    charts: list[ChartSpec] = []
    hl = tuple(params.holdings)
    labels = tuple(f"holding the {h}" for h in hl)
    series["interval_in"] = intervals
    for h in hl:
        for f in ("bounce_amplitude_in", "final_error_in", "max_line_deviation_in"):
            series[f"{h}_{f}"] = by_holding[h][f]
    w = f"last {params.window_s:g} s"
    charts.append(ChartSpec("Bounce amplitude vs spatial update interval", "interval_in",
                            tuple(f"{h}_bounce_amplitude_in" for h in hl), "update interval (in)",
                            f"largest distance from the mean tip position, {w} (in)", kind="scatter",
                            y_labels=labels, y_scale="log"))
    charts.append(ChartSpec("Final error (settled error or bounce) vs spatial update interval", "interval_in",
                            tuple(f"{h}_final_error_in" for h in hl), "update interval (in)",
                            f"largest distance from the target, {w} (in)", kind="scatter", y_labels=labels,
                            y_scale="log"))
    charts.append(ChartSpec("Largest deviation from the straight line vs spatial update interval", "interval_in",
                            tuple(f"{h}_max_line_deviation_in" for h in hl), "update interval (in)",
                            "largest distance from the line (in)", kind="scatter", y_labels=labels, y_scale="log"))
    if params.gain_sweep_intervals_in and params.gain_sweep_gains:
        series["sweep_gain"] = list(params.gain_sweep_gains)
        for f, title, unit in (("bounce_amplitude_in", "Bounce amplitude vs gain",
                                f"largest distance from the mean tip position, {w} (in)"),
                               ("window_speed_in_s", "Tip speed while bouncing vs gain",
                                f"mean tip speed, {w} (in/s)")):
            cols = []
            for h in hl:
                for s in params.gain_sweep_intervals_in:
                    col = f"gain_{h}_{s:g}_{f}".replace(".", "p")
                    series[col] = gain_sweep[h][f"{s:g}"][f]
                    cols.append((col, f"{h}, every {s:g} in"))
            charts.append(ChartSpec(title, "sweep_gain", tuple(c for c, _ in cols), "gain k", unit, kind="scatter",
                                    y_labels=tuple(lbl for _, lbl in cols), y_scale="log"))
    # Distance from the target against time for a few intervals, both holdings: the bounce itself.
    shown = [s for s in (0.1, 1.0, 6.0) if s in intervals] or intervals[:3]
    t = find(hl[0], shown[0], base.gain).t_s
    series["time_s"] = t
    cols = []
    for h in hl:
        for s in shown:
            r = find(h, s, base.gain)
            col = f"dist_{h}_{s:g}_in".replace(".", "p")
            series[col] = np.interp(t, r.t_s, np.linalg.norm(r.points_in - np.asarray(target), axis=1))
            cols.append((col, f"{h}, every {s:g} in"))
    charts.append(ChartSpec("Distance from the target vs time", "time_s", tuple(c for c, _ in cols),
                            "time since the command (s)", "distance from the target (in)", kind="line",
                            y_labels=tuple(lbl for _, lbl in cols), y_scale="log"))
    # The traced path per interval (Figures 3.15-3.17, B.1-B.20), for the holding that bounces.
    for s in intervals:
        r = find(main, s, base.gain)
        key = f"path_{s:g}".replace(".", "p")
        line = np.vstack([start_tip, target])
        series[f"{key}_x_in"] = np.concatenate([r.points_in[:, 0], line[:, 0]])
        series[f"{key}_y_in"] = np.concatenate([r.points_in[:, 1], [math.nan, math.nan]])
        series[f"{key}_line_y_in"] = np.concatenate([np.full(len(r.points_in), math.nan), line[:, 1]])
        charts.append(ChartSpec(f"Traced path, Jacobian updated every {s:g} in (holding the {main})",
                                f"{key}_x_in", (f"{key}_y_in", f"{key}_line_y_in"), "x (in)", "y (in)",
                                kind="scatter", y_labels=("tracker points", "start and target"), equal_axes=True))
    return Result(summary, series, charts)


def _good_up_to(intervals, deviations, within_in: float) -> float | None:
    """The largest interval up to which every deviation stays within `within_in`."""
    good = None
    for s, d in sorted(zip(intervals, deviations)):
        if d > within_in:
            break
        good = s
    return good


def _answer(summary: dict, params: SpatialUpdateParams) -> str:
    """The open question's answer in words, from the numbers of this run."""
    b = summary["bounce_holding"]
    if b is None:
        return "Neither holding produced a bounce over the swept intervals."
    s = summary["intervals_in"]
    a = summary["by_holding"][b]["bounce_amplitude_in"]
    parts = [f"Holding the whole {b} command between updates produces the bounce: its amplitude grows from "
             f"{a[int(np.argmin(s))]:.3g} in (updates every {min(s):g} in) to {a[int(np.argmax(s))]:.3g} in "
             f"(every {max(s):g} in)."]
    for other in (h for h in params.holdings if h != b):
        ao = summary["by_holding"][other]["bounce_amplitude_in"]
        parts.append(f"Holding only the {other} Jacobian converges at every interval (amplitude at most "
                     f"{max(ao):.3g} in).")
    sweep = summary["gain_sweep"].get(b, {})
    if sweep:
        per = []
        for key, v in sweep.items():
            amp, speed = v["bounce_amplitude_in"], v["window_speed_in_s"]
            per.append(f"every {key} in: amplitude {min(amp):.3g} to {max(amp):.3g} in, speed {min(speed):.3g} to "
                       f"{max(speed):.3g} in/s")
        parts.append(f"Over gains {min(params.gain_sweep_gains):g} to {max(params.gain_sweep_gains):g}: "
                     + "; ".join(per) + ".")
    return " ".join(parts)
