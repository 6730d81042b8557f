"""LiveLoop: absolute deadlines, real-time physics, commands through call(), snapshots, shutdown."""

from __future__ import annotations

import dataclasses
import math
import random
import threading
import time

import pytest

from app.cycle import CommandRefused, ControlCycle
from app.live import LiveLoop, _PathRing, _Ring
from sim.errors import InvalidInput
from sim.lab import SimulatedLab


class FakeTime:
    """A clock that only moves when the loop sleeps: each sleep oversleeps by a random jitter,
    and `stalls` adds extra time at given ticks (the machine's scheduling stalls)."""

    def __init__(self, ticks: int, jitter_s: float = 0.0, stalls: dict[int, float] | None = None, seed: int = 1):
        self.now = 5000.0
        self.ticks = ticks
        self.jitter_s = jitter_s
        self.stalls = stalls or {}
        self.rng = random.Random(seed)
        self.loop: LiveLoop | None = None

    def clock(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.now += s + self.rng.uniform(0.0, self.jitter_s)
        self.now += self.stalls.pop(self.loop.ticks_started, 0.0)
        if self.loop.ticks_started >= self.ticks:
            self.loop._running = False


def run_fake(ticks: int, **kw) -> tuple[LiveLoop, FakeTime, list]:
    fake = FakeTime(ticks, **kw)
    lab = SimulatedLab(seed=2)
    loop = LiveLoop(ControlCycle(lab), clock=fake.clock, sleep=fake.sleep)
    fake.loop = loop
    starts = []  # tick starts while running (the shutdown's ticks are left out)
    real_tick = loop._tick

    def recording_tick(start, last_start, period):
        if loop._running:
            starts.append(start)
        loop.last_tick_start = start
        real_tick(start, last_start, period)

    loop._tick = recording_tick
    loop.start()
    loop._thread.join(30)
    loop.stop()
    return loop, fake, starts


def test_deadlines_are_absolute_so_jitter_does_not_accumulate():
    loop, fake, starts = run_fake(1000, jitter_s=0.0008)
    t0 = starts[0]
    period = 0.01
    late = [s - (t0 + k * period) for k, s in enumerate(starts)]
    assert len(starts) == 1000
    assert min(late) >= -1e-9 and max(late) <= 0.0008 + 1e-9  # each tick late by its own jitter only
    timing = loop.timing()
    assert timing.samples >= 1000
    assert 0.0 < timing.lateness_ms_p50 < 0.8 and timing.lateness_ms_max <= 0.8 + 1e-6
    assert timing.period_ms_p50 == pytest.approx(10.0, abs=0.8)
    assert timing.overruns == 0 and timing.skipped_deadlines == 0


def test_the_lab_advances_by_the_time_that_really_passed():
    loop, fake, starts = run_fake(300, jitter_s=0.003, stalls={100: 0.055})
    # the lab's clock follows the loop's real (here: fake) clock, stall included, to within one
    # plant substep carried over
    assert loop.lab.time_s == pytest.approx(loop.last_tick_start - loop._t0, abs=1.5e-3)
    assert loop.lab.time_s > 300 * 0.01 + 0.05


def test_a_stall_skips_the_missed_deadlines_instead_of_bursting():
    loop, fake, starts = run_fake(300, stalls={100: 0.055})
    timing = loop.timing()
    # tick 101 starts 55 ms late; deadlines 102-106 have passed by then and are dropped
    assert timing.skipped_deadlines == 5
    gaps = [b - a for a, b in zip(starts, starts[1:])]
    assert min(gaps) >= 0.005 - 1e-9  # no catch-up burst of back-to-back ticks
    assert timing.lateness_ms_max == pytest.approx(55.0, abs=0.1)
    period = 0.01
    on_grid = [abs((s - starts[0]) / period - round((s - starts[0]) / period)) < 1e-6 for s in starts]
    assert on_grid.count(False) == 1  # only the stalled tick is off the grid; the grid itself never moved


@pytest.fixture
def live():
    loop = LiveLoop(ControlCycle(SimulatedLab(seed=4)))
    loop.start()
    yield loop
    loop.stop()


def test_call_runs_on_the_control_thread_and_returns_the_result(live):
    names = live.run(lambda c: (threading.current_thread().name, c.mode))
    assert names == ("wingbox-control", "idle")


def test_call_hands_the_exception_to_the_caller_and_the_loop_carries_on(live):
    with pytest.raises(InvalidInput) as info:
        live.run(lambda c: c.zero_encoders((7,)))
    assert info.value.field == "joints"
    with pytest.raises(CommandRefused):
        live.run(lambda c: c.move_to((15.0, 2.0, 2.46)))  # not zeroed
    tick = live.snapshot.tick
    assert live.wait_until(lambda s: s.tick > tick + 3, timeout_s=5) is not None
    assert live.command_errors == 2


def test_the_future_resolves_after_the_snapshot_shows_the_command(live):
    live.run(lambda c: c.zero_encoders())
    assert live.snapshot.encoders_zeroed == (True, True, True, True)
    live.run(lambda c: c.jog_joint((0.05, 0.0, 0.0, 0.0), 0.5))
    assert live.snapshot.mode == "jogging"


def test_a_cancelled_command_is_never_applied():
    loop = LiveLoop(ControlCycle(SimulatedLab(seed=4)))  # not started: commands wait
    applied = []
    future = loop.call(lambda c: applied.append(1))
    assert future.cancel()
    kept = loop.call(lambda c: "ran")
    loop.start()
    try:
        assert kept.result(timeout=5) == "ran"
        assert applied == []
    finally:
        loop.stop()


def test_snapshots_are_immutable(live):
    snap = live.snapshot
    with pytest.raises(dataclasses.FrozenInstanceError):
        snap.mode = "moving"
    assert isinstance(snap.joints_rad, tuple) and isinstance(snap.encoders_zeroed, tuple)


def test_tracker_reading_follows_the_smr(live):
    snap = live.wait_until(lambda s: s.tool_tracker_in is not None, timeout_s=5)
    assert math.dist(snap.tool_tracker_in, live.lab.arm.true_point("tip")) < 0.01
    live.run(lambda c: c.lab.place_smr("link1"))
    snap = live.snapshot  # the tick that moved the SMR already has no tip reading
    assert snap.tool_tracker_in is None and snap.smr_nest == "link1"
    points = live.run(lambda c: c.lab.measure(5))  # a sequence's measurement through call()
    assert points.shape == (5, 3)
    assert math.dist(points.mean(axis=0), live.lab.arm.true_point("link1")) < 0.01
    live.run(lambda c: c.lab.place_smr("tip"))
    assert live.wait_until(lambda s: s.tool_tracker_in is not None, timeout_s=5).smr_nest == "tip"


def test_stop_stops_the_arm_before_the_thread_ends():
    loop = LiveLoop(ControlCycle(SimulatedLab(seed=4)))
    loop.start()
    loop.run(lambda c: c.jog_joint((0.15, 0.0, 0.0, 0.0), 5.0))
    time.sleep(0.3)
    assert abs(loop.lab.arm.shaft_velocities_rad_s[0]) > 0.05
    loop.stop()
    assert not loop.running
    assert loop.lab.arm._command == [0.0, 0.0, 0.0, 0.0]
    assert abs(loop.lab.arm.shaft_velocities_rad_s[0]) < 0.02  # decelerated under control, not cut


def test_ring_read_is_ordered_and_bounded():
    ring = _Ring(8)
    for i in range(20):
        ring.data[ring.total % 8] = i
        ring.total += 1
    assert ring.read().tolist() == list(range(13, 20))  # the oldest slot may be mid-overwrite
    assert ring.read(last=3).tolist() == [17, 18, 19]
    ring.start = ring.total
    assert ring.read().tolist() == []


def test_path_ring_keeps_points_a_spacing_apart():
    path = _PathRing(capacity=100)
    for i in range(50):
        path.add(i * 0.01, (i * 0.001, 0.0, 0.0))  # 1 thou per tick
    xs = path.read()[:, 1]
    assert len(xs) == 10 and all(b - a >= 0.005 - 1e-12 for a, b in zip(xs, xs[1:]))
    path.clear()
    assert len(path.read()) == 0
