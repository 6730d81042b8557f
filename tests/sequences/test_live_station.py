"""The LiveStation over a running LiveLoop: real time, e-stop aborts, refusals, cancel."""

import threading
import time

import pytest

from app.cycle import ControlCycle
from app.live import LiveLoop
from app.runs import RunManager, RunRefused
from app.sequences.base import execute
from app.sequences.live_station import LiveStation
from app.sequences.registry import get_sequence, parse_params
from app.sequences.station import StationAborted
from app.store import RunStore
from sim.kinematics import DEG
from sim.lab import SimulatedLab

HOLD = {"initialize_encoders": False, "settle_s": 0.0, "points": 10000, "interval_s": 0.2,
        "target_in": [17.5, 1.0, 2.46]}


@pytest.fixture
def loop():
    lp = LiveLoop(ControlCycle(SimulatedLab(seed=0)))
    lp.start()
    yield lp
    lp.stop()


def test_a_joint_move_takes_real_time_and_the_state_follows(loop):
    station = LiveStation(loop)
    q = list(station.state().joints_rad)
    q[3] += 0.5 * DEG
    t0 = time.monotonic()
    s = station.move_joints(q, timeout_s=10.0)
    assert time.monotonic() - t0 >= 0.2  # the arm's real time, not simulated
    assert abs(s.joints_rad[3] - q[3]) < 2e-4
    station.stop()
    station.zero_encoders()
    assert station.state().zeroed == (True,) * 4
    points = station.measure(20)
    assert points.shape == (20, 3)


def test_a_live_tracker_noise_run_gives_table_3_1(loop):
    station = LiveStation(loop)
    result = execute(get_sequence("tracker_noise"), station, parse_params("tracker_noise", {"points": 500}))
    assert 3e-5 < max(result.summary["std_in"]) < 2e-4
    assert loop.snapshot.smr_nest == "tip"  # put back for the console's tracker view


def test_an_estop_during_a_live_run_aborts_it_cleanly(loop):
    station = LiveStation(loop)
    station.zero_encoders()
    threading.Timer(1.5, lambda: loop.call(lambda c: c.estop())).start()
    t0 = time.monotonic()
    with pytest.raises(StationAborted, match="emergency stop"):
        execute(get_sequence("servo_steady_state"), station, parse_params("servo_steady_state", HOLD))
    assert time.monotonic() - t0 < 4.0
    assert loop.snapshot.mode == "estopped" and loop.snapshot.velocity_rad_s == (0.0, 0.0, 0.0, 0.0)


def test_run_manager_live_runs_over_the_loop(loop, tmp_path):
    store = RunStore.in_data_dir(tmp_path)
    manager = RunManager(store, live_station_factory=lambda: LiveStation(loop))
    try:
        loop.run(lambda c: c.zero_encoders((1, 2, 3, 4)))
        run = manager.submit("servo_steady_state", "live", HOLD)
        deadline = time.monotonic() + 20
        while "point" not in manager.get(run.id).step and time.monotonic() < deadline:
            time.sleep(0.05)
        assert "point" in manager.get(run.id).step
        manager.cancel(run.id)
        done = manager.wait(run.id, 10)
        assert done.status == "cancelled"
        assert loop.snapshot.target_in is None  # the arm was stopped, not left servoing
        # jogging: refused
        loop.run(lambda c: c.jog_joint((2 * DEG, 0.0, 0.0, 0.0), timeout_s=5.0))
        with pytest.raises(RunRefused, match="jogged"):
            manager.submit("tracker_noise", "live", {})
        loop.run(lambda c: c.stop())
    finally:
        manager.shutdown()
        store.close()
