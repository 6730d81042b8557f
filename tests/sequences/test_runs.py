"""The result store and the run manager: workers, crashes, cancel, restarts, live runs."""

import os
import signal
import sqlite3
import time

import pytest

from app.runs import RunManager, RunRefused, UnknownRun
from app.sequences.base import ParamsInvalid
from app.sequences.registry import UnknownSequence
from app.sequences.station import OfflineStation
from app.store import RunStore
from sim.kinematics import DEG

LONG_SERVO = {"points": 100000, "settle_s": 0.0}


@pytest.fixture
def store(tmp_path):
    s = RunStore.in_data_dir(tmp_path)
    yield s
    s.close()


@pytest.fixture
def manager(store):
    m = RunManager(store, cancel_grace_s=3.0)
    yield m
    m.shutdown()


def wait_for(predicate, timeout_s=30.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError("condition not met in time")


# -- the store ---------------------------------------------------------------------------------
def test_completed_runs_survive_reopening_the_store(tmp_path):
    s = RunStore.in_data_dir(tmp_path)
    run = s.create("tracker_noise", "offline", {"points": 10}, seed=3)
    s.mark_running(run.id)
    s.finish(run.id, "done", result={"summary": {"std_in": [1e-5, 2e-5, 3e-5]}, "series": {"t": [1.0, 2.0]},
                                     "charts": []})
    s.close()
    s = RunStore.in_data_dir(tmp_path)
    again = s.get(run.id)
    assert again.status == "done" and again.progress == 1.0 and again.seed == 3 and again.finished_at
    assert s.result(run.id)["summary"]["std_in"] == [1e-5, 2e-5, 3e-5]
    assert s.csv(run.id).splitlines() == ["t", "1.0", "2.0"]
    assert s.interrupted_on_open == 0
    assert s.path.name == "runs.sqlite3"
    assert s._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    s.close()


def test_runs_left_running_or_queued_are_interrupted_on_open(tmp_path):
    s = RunStore.in_data_dir(tmp_path)
    running = s.create("baseline", "live", {})
    s.mark_running(running.id)
    queued = s.create("baseline", "offline", {})
    done = s.create("tracker_noise", "offline", {})
    s.mark_running(done.id)
    s.finish(done.id, "done", result={"summary": {}, "series": {}, "charts": []})
    s.close()  # the server died here
    s = RunStore.in_data_dir(tmp_path)
    assert s.interrupted_on_open == 2
    assert s.get(running.id).status == "interrupted" and "running" in s.get(running.id).error
    assert s.get(queued.id).status == "interrupted"
    assert s.get(done.id).status == "done"
    assert [r.id for r in s.list()] == [done.id, queued.id, running.id]  # newest first
    s.close()


def test_a_result_is_written_whole_or_not_at_all(tmp_path):
    s = RunStore.in_data_dir(tmp_path)
    run = s.create("tracker_noise", "offline", {})
    s.mark_running(run.id)
    with pytest.raises(ValueError):
        s.finish(run.id, "done", result={"summary": {"x": float("nan")}})  # not JSON: nothing written
    assert s.get(run.id).status == "running" and s.result(run.id) is None
    with pytest.raises(ValueError):
        s.finish(run.id, "running")
    s.close()
    raw = sqlite3.connect(tmp_path / "runs.sqlite3")
    assert raw.execute("SELECT status FROM runs").fetchone() == ("running",)
    raw.close()


# -- the manager -------------------------------------------------------------------------------
def test_an_offline_run_runs_in_a_worker_and_stores_its_result(manager):
    run = manager.submit("tracker_noise", "offline", {"points": 200}, seed=5)
    assert run.status in ("queued", "running") and run.params == {"nest": "base1", "points": 200}
    done = manager.wait(run.id, 60)
    assert done.status == "done", done.error
    assert done.started_at and done.finished_at and done.progress == 1.0
    result = manager.result(run.id)
    assert len(result["series"]["dx_in"]) == 200 and len(result["summary"]["std_in"]) == 3
    assert manager.csv(run.id).startswith("point,")
    assert manager.list()[0].id == run.id


def test_submit_validates_before_anything_runs(manager):
    with pytest.raises(UnknownSequence):
        manager.submit("nope", "offline", {})
    with pytest.raises(ParamsInvalid) as err:
        manager.submit("servo_steady_state", "offline", {"interval_s": -1})
    assert err.value.field == "interval_s"
    with pytest.raises(ValueError, match="mode"):
        manager.submit("tracker_noise", "sideways", {})
    with pytest.raises(UnknownRun):
        manager.get("missing")
    assert manager.list() == []


def test_a_killed_worker_marks_its_run_failed_and_the_manager_carries_on(manager):
    run = manager.submit("servo_steady_state", "offline", LONG_SERVO)
    wait_for(lambda: manager.get(run.id).progress > 0.01)
    os.kill(manager.worker_pid(run.id), signal.SIGKILL)
    failed = manager.wait(run.id, 20)
    assert failed.status == "failed"
    assert "killed" in failed.error and "SIGKILL" in failed.error
    assert manager.result(run.id) is None
    after = manager.wait(manager.submit("tracker_noise", "offline", {"points": 10}).id, 60)
    assert after.status == "done"


def test_an_exception_in_the_worker_fails_the_run_with_the_reason(manager):
    # a target the arm cannot reach: the sequence raises in the worker
    run = manager.submit("servo_steady_state", "offline", {"target_in": [40.0, 0.0, 2.46], "points": 2})
    failed = manager.wait(run.id, 60)
    assert failed.status == "failed" and "target_in" in failed.error


def test_cancel_stops_a_running_offline_run(manager):
    run = manager.submit("servo_steady_state", "offline", LONG_SERVO)
    wait_for(lambda: manager.get(run.id).progress > 0.01)
    t0 = time.monotonic()
    manager.cancel(run.id)
    cancelled = manager.wait(run.id, 20)
    assert cancelled.status == "cancelled" and cancelled.error == "cancelled by the operator"
    assert time.monotonic() - t0 < 2.0  # cooperatively, not by the terminate fallback


def test_a_queued_run_waits_for_a_worker_and_can_be_cancelled(manager):
    first = manager.submit("servo_steady_state", "offline", LONG_SERVO)
    second = manager.submit("tracker_noise", "offline", {"points": 10})
    assert manager.get(second.id).status == "queued"
    assert manager.cancel(second.id).status == "cancelled"
    manager.cancel(first.id)
    assert manager.wait(first.id, 20).status == "cancelled"


def test_a_worker_that_ignores_cancel_is_terminated(store):
    manager = RunManager(store, cancel_grace_s=0.3)
    try:
        run = manager.submit("servo_steady_state", "offline", LONG_SERVO)
        wait_for(lambda: manager.worker_pid(run.id) and manager.get(run.id).progress > 0.01)
        os.kill(manager.worker_pid(run.id), signal.SIGSTOP)  # a worker stuck where it cannot check
        manager.cancel(run.id)
        done = manager.wait(run.id, 20)
        assert done.status == "cancelled" and "terminated" in done.error
    finally:
        manager.shutdown()


# -- live runs (a thread over a station; here an offline one standing in for the live loop) ----------
def live_manager(store, station):
    return RunManager(store, live_station_factory=lambda: station)


def test_a_live_run_runs_on_a_thread_through_the_station_factory(store):
    station = OfflineStation(seed=2)
    m = live_manager(store, station)
    try:
        run = m.submit("encoder_initialization", "live", {})
        assert run.mode == "live" and run.status == "running"
        done = m.wait(run.id, 60)
        assert done.status == "done", done.error
        assert station.state().zeroed == (True,) * 4  # it ran on that very station
        with pytest.raises(RunRefused, match="no live station"):
            RunManager(store).submit("baseline", "live", {})
    finally:
        m.shutdown()


@pytest.mark.parametrize("make_state, words", [
    (lambda c: c.jog_joint((5 * DEG, 0.0, 0.0, 0.0), timeout_s=100.0), "jogged"),
    (lambda c: c.estop(), "emergency stop"),
    (lambda c: c.protective_stop("test fault"), "fault"),
])
def test_a_live_run_refuses_to_start_while_jogging_faulted_or_estopped(store, make_state, words):
    station = OfflineStation(seed=0)
    station._do(make_state)
    for _ in range(10):
        station.runner.tick()
    m = live_manager(store, station)
    with pytest.raises(RunRefused, match=words):
        m.submit("tracker_noise", "live", {})
    assert m.list() == []


def test_a_live_run_is_cancelled_and_the_arm_left_still(store):
    station = OfflineStation(seed=0)
    station.check_every_ticks = 1
    m = live_manager(store, station)
    try:
        run = m.submit("servo_steady_state", "live", {"points": 100000, "settle_s": 0.0})
        wait_for(lambda: m.get(run.id).progress > 0.06)
        with pytest.raises(RunRefused, match="another live run"):
            m.submit("tracker_noise", "live", {})
        m.cancel(run.id)
        done = m.wait(run.id, 20)
        assert done.status == "cancelled"
        assert station.state().mode in ("idle", "stopping") and station.state().target_in is None
    finally:
        m.shutdown()


def test_an_estop_during_a_live_run_fails_it_with_a_clear_error(store):
    station = OfflineStation(seed=0)
    m = live_manager(store, station)
    original = station._advance
    calls = []

    def advance(seconds, until=None):
        calls.append(seconds)
        if len(calls) == 20:
            station._do(lambda c: c.estop())  # the operator presses the e-stop mid-run
        return original(seconds, until)

    station._advance = advance
    try:
        run = m.submit("baseline", "live", {"points_per_angle": 2})
        done = m.wait(run.id, 60)
        assert done.status == "failed" and "emergency stop" in done.error
        assert m.result(run.id) is None
    finally:
        m.shutdown()


def test_spawn_workers_work_too(store):
    manager = RunManager(store, start_method="spawn")
    try:
        run = manager.submit("tracker_noise", "offline", {"points": 20})
        assert manager.wait(run.id, 60).status == "done"
    finally:
        manager.shutdown()


def test_shutdown_interrupts_running_runs_and_cancels_queued_ones(store):
    manager = RunManager(store)
    running = manager.submit("servo_steady_state", "offline", LONG_SERVO)
    queued = manager.submit("tracker_noise", "offline", {})
    wait_for(lambda: manager.get(running.id).progress > 0.01)
    manager.shutdown()
    assert manager.get(running.id).status == "interrupted"
    assert manager.get(queued.id).status == "cancelled"
    with pytest.raises(RunRefused, match="shutting down"):
        manager.submit("tracker_noise", "offline", {})
    assert len(manager.list()) == 2
