"""`wingbox bench`: speed figures for the controller and the offline simulation.

A benchmark, not a test: it prints medians and ratios measured side by side in one process,
since absolute times on a shared 2-core machine move with the neighbours.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from sim.kinematics import NOMINAL, ArmParameters, tip_and_jacobian, tip_position
from sim.lab import SimulatedLab

from .controller import Controller, ControllerSettings
from .offline import OfflineRunner

BATCH = 200


def rtb_robot(params: ArmParameters = NOMINAL):
    """The same arm as a roboticstoolbox-python ETS robot (a test-only dependency)."""
    import roboticstoolbox as rtb
    from roboticstoolbox import ET

    L1, L2, L3 = params.link_lengths_in
    o = params.joint_offsets_rad
    ets = (ET.tz(params.tool_height_in) * ET.Rz() * ET.tx(L1) * ET.Rz() * ET.tx(L2) * ET.Rz()
           * ET.tx(L3) * ET.ty(params.tool_offset_in) * ET.Ry() * ET.tx(params.tip_length_in))
    if any(o):
        raise ValueError("rtb_robot models zero joint offsets only")
    return rtb.Robot(ets, name="wingbox")


def _per_call_us(fn, batches: int) -> list[float]:
    """Per-call times in microseconds, one figure per batch of BATCH calls."""
    out = []
    for _ in range(batches):
        t0 = time.perf_counter_ns()
        for _ in range(BATCH):
            fn()
        out.append((time.perf_counter_ns() - t0) / BATCH / 1e3)
    return out


def _p99(values: list[float]) -> float:
    return float(np.percentile(values, 99))


def bench_core(batches: int = 200, sim_seconds: float = 60.0) -> dict:
    q = (0.3, 0.5, -0.4, 0.1)
    controller = Controller(NOMINAL, ControllerSettings())
    controller.move_to((12.0, 6.0, 2.0))
    figures: dict = {}

    lab = SimulatedLab(seed=0)
    lab.arm.write_velocity((0.05, -0.05, 0.05, 0.02))

    try:
        robot = rtb_robot(NOMINAL)
        qa = np.array(q)
        rtb_fn = lambda: (robot.fkine(qa), robot.jacob0(qa))  # noqa: E731
    except ImportError:
        rtb_fn = None

    # Interleave the measurements so a noisy neighbour hurts every figure alike.
    ctrl, fkj, plant, rtb = [], [], [], []
    for _ in range(batches // 10):
        ctrl += _per_call_us(lambda: controller.update(0.0, 0.01, q), 10)
        fkj += _per_call_us(lambda: tip_and_jacobian(NOMINAL, q), 10)
        plant += _per_call_us(lambda: lab.step(0.01), 10)
        if rtb_fn is not None:
            rtb += _per_call_us(rtb_fn, 10)

    figures["controller_step_us"] = statistics.median(ctrl)
    figures["controller_step_p99_us"] = _p99(ctrl)
    figures["fk_jacobian_us"] = statistics.median(fkj)
    figures["plant_step_10ms_us"] = statistics.median(plant)
    figures["plant_step_10ms_p99_us"] = _p99(plant)
    if rtb:
        figures["rtb_fkine_jacob0_us"] = statistics.median(rtb)
        figures["controller_vs_rtb_ratio"] = figures["controller_step_us"] / figures["rtb_fkine_jacob0_us"]
    else:
        figures["rtb_fkine_jacob0_us"] = None
        figures["controller_vs_rtb_ratio"] = None

    runner = OfflineRunner(SimulatedLab(seed=0))
    runner.zero_at_true_zero()
    runner.cycle.move_to((12.0, 6.0, 2.0))
    speeds = []
    for _ in range(3):
        t0 = time.perf_counter()
        runner.run(sim_seconds / 3)
        speeds.append((sim_seconds / 3) / (time.perf_counter() - t0))
    figures["sim_speed_x_realtime"] = statistics.median(speeds)
    figures["sim_controller_hz"] = 100.0
    figures["sim_plant_hz"] = 1000.0
    return figures


def format_core(f: dict) -> str:
    lines = [
        f"controller step (FK + Jacobian + inverse + limits): median {f['controller_step_us']:.2f} us, "
        f"p99 {f['controller_step_p99_us']:.2f} us",
        f"FK + Jacobian alone:                               median {f['fk_jacobian_us']:.2f} us",
        f"plant step (10 ms of arm time, 1 kHz substeps):    median {f['plant_step_10ms_us']:.2f} us, "
        f"p99 {f['plant_step_10ms_p99_us']:.2f} us",
    ]
    if f["rtb_fkine_jacob0_us"] is not None:
        lines.append(f"roboticstoolbox fkine + jacob0, same arm:          median {f['rtb_fkine_jacob0_us']:.2f} us")
        lines.append(f"controller step / rtb fkine+jacob0:                {f['controller_vs_rtb_ratio']:.3f} "
                     "(target <= 0.5)")
    else:
        lines.append("roboticstoolbox-python is not installed (pip install '.[test]'): no comparison")
    lines.append(f"offline simulation (100 Hz controller, 1 kHz plant): {f['sim_speed_x_realtime']:.0f}x real time "
                 "(target >= 200x)")
    return "\n".join(lines)


# -- accuracy studies: `python3 -m app.bench bounce|budget` prints the README's tables ------------------
BOUNCE_START_RAD = (20 * math.pi / 180, 40 * math.pi / 180, -60 * math.pi / 180, 0.0)
BOUNCE_MOVE_IN = (-3.0, 2.5, 0.3)
FIELD_START_RAD = (0.0, 45 * math.pi / 180, -90 * math.pi / 180, 0.0)
FAR_FIELD_IN = tuple((18.5, y, 2.46) for y in (3.0, 1.5, 0.0, -1.5, -3.0))
NEAR_FIELD_IN = tuple((10.0, y, 2.46) for y in (3.0, 1.5, 0.0, -1.5, -3.0))


def bounce_run(seconds: float = 60.0, window_s: float = 10.0, **settings) -> dict:
    """One 3.9 in move on the ideal arm: the error band over the last `window_s` and the line deviation."""
    runner = OfflineRunner.ideal(settings=ControllerSettings(**settings))
    runner.zero_at_true_zero()
    runner.lab.arm.place_at(BOUNCE_START_RAD)
    p0 = np.array(tip_position(NOMINAL, BOUNCE_START_RAD))
    target = p0 + BOUNCE_MOVE_IN
    runner.cycle.move_to(tuple(target))
    trace = runner.run(seconds, record=True)
    err = np.linalg.norm(trace.tip_true_in - target, axis=1)
    last = err[trace.t_s >= trace.t_s[-1] - window_s]
    u = np.asarray(BOUNCE_MOVE_IN) / np.linalg.norm(BOUNCE_MOVE_IN)
    rel = trace.tip_true_in - p0
    along = rel @ u
    reached = int(np.argmax(along >= 0.9 * np.linalg.norm(BOUNCE_MOVE_IN))) or len(along)
    off_line = np.linalg.norm(rel - np.outer(along, u), axis=1)[:reached]
    return {"error_min_in": float(last.min()), "error_max_in": float(last.max()),
            "line_deviation_in": float(off_line.max()), "jacobian_updates": runner.cycle.controller.jacobian_updates}


def bounce_table(gains=(0.01, 0.03), intervals=(0.006, 0.05, 0.5, 2.0, 6.0)) -> str:
    rows = ["| gain | Jacobian update | hold | error band, last 10 s of 60 s (in) | line deviation (in) | updates |",
            "|---|---|---|---|---|---|"]
    for gain in gains:
        r = bounce_run(gain=gain)
        rows.append(f"| {gain} | every tick | - | {r['error_min_in']:.1e} .. {r['error_max_in']:.1e} | "
                    f"{r['line_deviation_in']:.3f} | every tick |")
        for interval in intervals:
            for hold in ("velocity", "inverse"):
                r = bounce_run(gain=gain, jacobian_update="spatial", spatial_interval_in=interval, spatial_hold=hold)
                rows.append(f"| {gain} | every {interval} in | {hold} | {r['error_min_in']:.1e} .. "
                            f"{r['error_max_in']:.1e} | {r['line_deviation_in']:.3f} | {r['jacobian_updates']} |")
    return "\n".join(rows)


def _field_run(points, seed: int | None, params=None) -> list[dict]:
    """3.4.1 on one row: each point runs until the tracker's 0.01 in trigger is silent for 10 s."""
    runner = OfflineRunner.ideal() if seed is None else OfflineRunner(seed=seed, params=params)
    runner.start_at(FIELD_START_RAD)
    lab, out = runner.lab, []
    for point in points:
        runner.cycle.move_to(point)
        lab.start_distance_trigger(0.01)
        t0 = last = lab.time_s
        worst_condition, codes = 0.0, set()
        while lab.time_s - last <= 10.0 and lab.time_s - t0 < 120.0:
            result = runner.tick()
            codes.add(result.status.code.value)
            if result.output is not None:
                worst_condition = max(worst_condition, result.output.condition)
            points_now = lab.tracker.drain()
            if points_now:
                last = points_now[-1][0]
        lab.tracker.stop_distance_trigger()
        error = lab.measure(5).mean(axis=0) - point
        out.append({"error_in": float(np.linalg.norm(error)), "time_s": lab.time_s - t0,
                    "max_condition": worst_condition, "codes": codes})
    return out


def _errors(rows, spec: str = ".1e") -> str:
    return " ".join(format(r["error_in"], spec) for r in rows)


def servo_hold_std_in(seed: int, start_rad=BOUNCE_START_RAD, points: int = 200, settle_s: float = 60.0):
    """3.3.2 in brief: hold the present tip under inverse-Jacobian control for `settle_s`, then
    take a tracker point every 2 s; the per-axis std of those points (inches)."""
    runner = OfflineRunner(seed=seed)
    runner.start_at(start_rad)
    runner.cycle.move_to(tip_position(NOMINAL, runner.cycle.q_rad))
    runner.run(settle_s)
    pts = []
    for _ in range(points):
        runner.run(2.0)
        pts.append(runner.lab.measure(1)[0])
    return np.std(pts, axis=0, ddof=1)


def error_budget(seeds=(0, 1, 2)) -> str:
    from sim.arm import ArmConfig

    lines = ["servo steady state (3.3.2): hold, then a tracker point every 2 s, 200 points; std x, y, z (in)"]
    for seed in seeds:
        std = servo_hold_std_in(seed)
        lines.append(f"  seed {seed}: {std[0]:.2e} {std[1]:.2e} {std[2]:.2e}   (Table 3.2: 3.39e-04 1.84e-04 1.19e-04)")
    lines.append("baseline (3.3.3): joint moves +22.5/0/-22.5/0 deg, 6 repeats; |mean error|, mean x-y std (in)")
    for seed in seeds[:2]:
        for joint in (1, 2, 3, 4):
            runner = OfflineRunner(seed=seed)
            runner.zero_at_true_zero()
            errs: dict[float, list] = {22.5: [], 0.0: [], -22.5: []}
            for _ in range(6):
                for angle in (22.5, 0.0, -22.5, 0.0):
                    q = [0.0] * 4
                    q[joint - 1] = angle * math.pi / 180
                    runner.cycle.move_joints(q)
                    runner.run_until_settled(20.0, hold_s=0.3)
                    errs[angle].append(runner.lab.measure(1)[0] - tip_position(NOMINAL, q))
            summary = [(np.linalg.norm(np.mean(e, axis=0)), np.mean(np.std(e, axis=0, ddof=1)[:2]))
                       for e in errs.values()]
            lines.append(f"  seed {seed} joint {joint}: error {min(s[0] for s in summary):.1e}..{max(s[0] for s in summary):.1e}"
                         f", std {min(s[1] for s in summary):.1e}..{max(s[1] for s in summary):.1e}")
    lines.append("field of motion (3.4.1), start (0, 45, -90, 0) deg; error per point (in), worst condition number")
    for name, row in (("far  (x 18.5 in)", FAR_FIELD_IN), ("near (x 10 in)  ", NEAR_FIELD_IN)):
        ideal = _field_run(row, None)
        lines.append(f"  {name} ideal arm:  errors {_errors(ideal, '.0e')}, "
                     f"condition <= {max(r['max_condition'] for r in ideal):.0f}, "
                     f"{min(r['time_s'] for r in ideal):.0f}-{max(r['time_s'] for r in ideal):.0f} s per point, "
                     f"statuses {sorted(set().union(*[r['codes'] for r in ideal]))}")
        for seed in seeds:
            before = _field_run(row, seed)
            after = _field_run(row, seed, params=ArmConfig.lab(seed).true)
            lines.append(f"  {name} seed {seed}: nominal parameters {_errors(before)}; true geometry {_errors(after)}")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    what = sys.argv[1] if len(sys.argv) > 1 else "core"
    if what == "bounce":
        print(bounce_table())
    elif what == "budget":
        print(error_budget())
    else:
        print(format_core(bench_core()))
