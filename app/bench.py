"""`wingbox bench`: speed figures for the controller and the offline simulation.

A benchmark, not a test: it prints medians and ratios measured side by side in one process,
since absolute times on a shared 2-core machine move with the neighbours.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from sim.kinematics import NOMINAL, ArmParameters, tip_and_jacobian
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
