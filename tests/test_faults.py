"""Fault injection on the live loop, joint and velocity limits, and hold-to-run (issue 7, item 5).

The loop runs on its real thread; a recorder wrapped round the lab's step sees every tick: the
tick number, the loop mode after the previous tick, the velocity command in force and the arm's
true shaft angles and speeds (the truth the controller never sees).
"""

from __future__ import annotations

import json
import math
import random
import time

import pytest
from fastapi.testclient import TestClient

from app.cycle import ControlCycle
from app.live import LiveLoop
from app.server import create_app
from app.settings import ServiceSettings
from sim.kinematics import DEG
from sim.lab import SimulatedLab
from tests.api.helpers import TEST_TOKEN, auth_headers

LIMIT_DEG_S = 10.0  # the controller's default joint velocity limit
WATCHDOG_S = 0.1


class Recorder:
    """Rows (tick, mode, command_rad_s, t_s, shaft_rad, shaft_velocity_rad_s), one per tick, taken
    at the start of the tick (so: the state the previous tick left)."""

    def __init__(self, loop: LiveLoop):
        self.rows: list[tuple] = []
        lab, arm, cycle = loop.lab, loop.lab.arm, loop.cycle
        step = lab.step

        def recording_step(dt: float) -> None:
            step(dt)
            # arm._command: the velocity command really in force (test-only peek at the plant)
            self.rows.append((loop.ticks_started, cycle.mode, tuple(arm._command), cycle.t,
                              arm.shaft_angles_rad, arm.shaft_velocities_rad_s))

        lab.step = recording_step


def ideal_lab_at(pose_deg) -> SimulatedLab:
    """An ideal arm resting at `pose_deg`, its encoders reading those angles."""
    lab = SimulatedLab.ideal()
    lab.arm.power_on_at((0.0, 0.0, 0.0, 0.0))
    lab.arm.place_at([v * DEG for v in pose_deg])
    return lab


@pytest.fixture
def live():
    lab = ideal_lab_at((0.0, 20.0, -30.0, 10.0))
    loop = LiveLoop(ControlCycle(lab), watchdog_s=WATCHDOG_S)
    recorder = Recorder(loop)
    loop.start()
    try:
        yield loop, recorder
    finally:
        loop.stop()


def jog(loop: LiveLoop, joint: int, direction: int, speed_deg_s: float, timeout_s: float = 5.0) -> None:
    w = [0.0] * 4
    w[joint - 1] = direction * speed_deg_s * DEG
    loop.run(lambda c: c.jog_joint(w, timeout_s))


def wait_speed(loop: LiveLoop, joint: int, speed_deg_s: float, timeout_s: float = 3.0) -> None:
    end = time.monotonic() + timeout_s
    while abs(loop.lab.arm.shaft_velocities_rad_s[joint - 1]) < speed_deg_s * DEG * 0.95:
        assert time.monotonic() < end, "the jog never reached speed"
        time.sleep(0.01)


INJECTIONS = {
    "exception": ("tick_exception", "Exception in the control tick",
                  lambda loop: lambda c: setattr(c, "injected_fault", "exception")),
    "nan_encoder": ("encoder_non_finite", "Encoder reading was not finite",
                    lambda loop: lambda c: setattr(c, "injected_fault", "nan_encoder")),
    "stalled_tick": ("watchdog", "Watchdog: a control tick took",
                     lambda loop: lambda c: setattr(loop, "injected_stall_s", WATCHDOG_S + 0.15)),
}


def test_each_fault_is_a_protective_stop_within_one_tick_and_reset_recovers(live):
    loop, rec = live
    survived = []
    for name, (kind, message, injector) in INJECTIONS.items():
        jog(loop, 1, +1 if len(survived) % 2 == 0 else -1, LIMIT_DEG_S)
        wait_speed(loop, 1, LIMIT_DEG_S)
        injected_tick = loop.run(lambda c, fn=injector(loop): (fn(c), loop.ticks_started)[1])
        snap = loop.wait_until(lambda s: s.mode == "fault", 3.0)
        assert snap is not None, f"{name}: no fault"
        assert snap.fault_kind == kind and snap.fault_message.startswith(message), snap.fault_message
        assert snap.status_code == "fault"
        time.sleep(0.4)  # let the drives decelerate to a hold
        rows = [r for r in rec.rows if r[0] > injected_tick]
        first_fault = next(r for r in rows if r[1] == "fault")
        fault_tick = first_fault[0] - 1  # the row shows the state the previous tick left
        assert fault_tick - injected_tick <= 1, (name, injected_tick, fault_tick)
        assert first_fault[2] == (0.0, 0.0, 0.0, 0.0)  # zero velocity written by the faulting tick
        after = [r for r in rows if r[0] >= first_fault[0]]
        assert all(r[1] == "fault" and r[2] == (0.0,) * 4 for r in after)
        assert max(abs(r[5][0]) for r in after[-5:]) < 0.2 * DEG  # still, holding position
        # nothing moves until the reset, and the reset resumes nothing
        assert loop.run(ControlCycle.reset) is None
        time.sleep(0.1)
        assert loop.snapshot.mode == "idle" and loop.snapshot.fault_kind is None
        assert loop.snapshot.target_in is None and loop.snapshot.joint_target_rad is None
        jog(loop, 2, +1, 2.0, timeout_s=0.1)
        assert loop.snapshot.mode == "jogging"
        loop.wait_until(lambda s: s.mode != "jogging", 2.0)
        loop.run(ControlCycle.stop)
        survived.append((name, fault_tick - injected_tick))
    peak = max(max(abs(v) for v in r[5]) for r in rec.rows) / DEG
    commanded = max(max(abs(v) for v in r[2]) for r in rec.rows) / DEG
    assert commanded <= LIMIT_DEG_S + 1e-9, commanded
    assert peak <= LIMIT_DEG_S * 1.01, peak
    assert loop.running and loop.watchdog_trips == 1
    print(f"\nfaults: {len(INJECTIONS)} injected, {len(survived)} survived (protective stop, reset, moving "
          f"again); ticks from injection to stop: {dict(survived)}; peak joint speed {peak:.3f} deg/s "
          f"(limit {LIMIT_DEG_S:g}, {(peak / LIMIT_DEG_S - 1) * 100:+.2f}%), commanded at most {commanded:.3f}")


def test_joint_limits_are_never_crossed_and_speeds_stay_under_their_limit():
    lab = ideal_lab_at((150.0, 20.0, -30.0, 60.0))
    loop = LiveLoop(ControlCycle(lab))
    rec = Recorder(loop)
    loop.start()
    try:
        upper = lab.arm.config.true.joint_upper_rad
        jog(loop, 4, +1, LIMIT_DEG_S)  # 20 deg from joint 4's limit at 80 deg
        jog(loop, 1, +1, LIMIT_DEG_S)  # ... and 20 from joint 1's at 170: both at once
        w = [LIMIT_DEG_S * DEG, 0.0, 0.0, LIMIT_DEG_S * DEG]
        loop.run(lambda c: c.jog_joint(w, 4.0))
        snap = loop.wait_until(lambda s: s.mode != "jogging", 6.0)
        assert snap is not None
    finally:
        loop.stop()
    peak_deg = [max(r[4][j] for r in rec.rows) / DEG for j in range(4)]
    speed = max(max(abs(v) for v in r[5]) for r in rec.rows) / DEG
    commanded = max(max(abs(v) for v in r[2]) for r in rec.rows) / DEG
    assert peak_deg[0] <= upper[0] / DEG and peak_deg[3] <= upper[3] / DEG, peak_deg
    assert peak_deg[0] > 165.0 and peak_deg[3] > 75.0  # it really went up to the limits
    assert commanded <= LIMIT_DEG_S + 1e-9, commanded
    assert speed <= LIMIT_DEG_S * 1.01, speed
    print(f"\njoint limits: joint 1 peaked at {peak_deg[0]:.3f} deg (hard limit {upper[0] / DEG:g}), joint 4 at "
          f"{peak_deg[3]:.3f} deg (limit {upper[3] / DEG:g}); peak speed {speed:.3f} deg/s, commanded at most "
          f"{commanded:.3f} (limit {LIMIT_DEG_S:g})")


def test_true_joint_speed_never_exceeds_its_limit_by_more_than_1_percent(live):
    loop, rec = live
    jog(loop, 1, +1, LIMIT_DEG_S, timeout_s=0.6)
    loop.wait_until(lambda s: s.mode == "idle", 3.0)
    peak = max(max(abs(v) for v in r[5]) for r in rec.rows) / DEG
    print(f"\nspeed: a jog at the {LIMIT_DEG_S:g} deg/s limit peaked at {peak:.3f} deg/s")
    assert peak <= LIMIT_DEG_S * 1.01


def test_true_joint_speed_stays_within_1_percent_of_its_limit_under_tick_jitter():
    """In simulated time with tick intervals jittered from 1 to 30 ms (deterministic per seed), as
    this machine's stalls do to the live loop: the true speed stays within 1% of the limit."""
    peaks = []
    for seed in range(4):
        rng = random.Random(seed)
        lab = ideal_lab_at((0.0, 20.0, -30.0, 10.0))
        cycle = ControlCycle(lab)
        cycle.jog_joint([LIMIT_DEG_S * DEG, 0.0, 0.0, -LIMIT_DEG_S * DEG], 5.0)
        t, peak = 0.0, 0.0
        for _ in range(150):
            interval = rng.choice([0.010] * 6 + [0.001, 0.003, 0.019, 0.030])
            cycle.tick(t, cycle.period_s)
            lab.step(interval)
            t += interval
            peak = max(peak, max(abs(v) for v in lab.arm.shaft_velocities_rad_s) / DEG)
        peaks.append(peak)
    assert max(peaks) <= LIMIT_DEG_S * 1.01, peaks
    assert min(peaks) > LIMIT_DEG_S * 0.99  # it really ran at the limit


def test_a_jog_whose_renewals_stop_ends_on_the_first_tick_after_its_timeout(live):
    loop, rec = live
    lateness = []
    for timeout_s in (0.05, 0.1, 0.25):
        jog(loop, 3, +1, 5.0, timeout_s=timeout_s)
        deadline = loop.cycle.jog_deadline
        snap = loop.wait_until(lambda s: s.mode != "jogging", 2.0)
        assert snap is not None
        time.sleep(0.05)  # the recorder sees a tick's outcome at the start of the next one
        rows = [r for r in rec.rows if r[3] > 0]
        stopped = next(i for i, r in enumerate(rows) if r[3] > deadline and r[1] != "jogging")
        assert rows[stopped][3] > deadline >= rows[stopped - 1][3]  # the first tick past the deadline
        lateness.append((rows[stopped][3] - deadline) * 1e3)
        loop.run(ControlCycle.stop)
        time.sleep(0.2)
    print(f"\nhold-to-run: jogs ended {', '.join(f'{v:.1f}' for v in lateness)} ms after their timeouts "
          f"(one tick is {loop.cycle.period_s * 1e3:.0f} ms)")


def test_closing_the_stream_socket_ends_its_jog(tmp_path):
    app = create_app(ServiceSettings(viewer=False, data_dir=tmp_path, token=TEST_TOKEN))
    with TestClient(app, headers=auth_headers()) as client:
        loop = app.state.loop
        with client.websocket_connect(f"/api/stream?hz=20&token={TEST_TOKEN}") as ws:
            ws.send_text(json.dumps({"type": "jog", "mode": "joint", "joint": 2, "direction": 1,
                                     "speed_deg_s": 4.0, "timeout_ms": 2000}))
            while json.loads(ws.receive_text()).get("type") != "ack":
                pass
            assert loop.snapshot.mode == "jogging"
            closed = time.monotonic()
        snap = loop.wait_until(lambda s: s.mode != "jogging", 1.5)
        took = time.monotonic() - closed
        assert snap is not None and snap.mode in ("stopping", "idle") and took < 1.0
    print(f"\nstream: the jog (2000 ms timeout) ended {took * 1e3:.0f} ms after its socket closed")


def test_the_watchdog_is_off_when_asked_and_a_stall_then_is_only_late():
    loop = LiveLoop(ControlCycle(ideal_lab_at((0.0, 20.0, -30.0, 10.0))), watchdog_s=None)
    loop.start()
    try:
        loop.run(lambda c: setattr(loop, "injected_stall_s", 0.2))
        time.sleep(0.4)
        assert loop.snapshot.mode == "idle" and loop.watchdog_trips == 0
        assert math.isfinite(loop.timing().compute_ms_max) and loop.timing().compute_ms_max >= 190
    finally:
        loop.stop()
