"""Data survives a crash (issue 7, item 5): SIGKILL of the real server in the middle of a live test
run loses no completed run, and the interrupted one shows as interrupted after the restart.

    python3 -m pytest tests/test_robustness_kill.py -q -s
"""

from __future__ import annotations

import signal
import time

import httpx

from tests.api.helpers import start_server, stop_server


def wait_status(url: str, run_id: str, statuses, timeout_s: float = 90.0) -> dict:
    end = time.monotonic() + timeout_s
    run = None
    while time.monotonic() < end:
        run = httpx.get(f"{url}/api/runs/{run_id}").json()
        if run["status"] in statuses:
            return run
        time.sleep(0.1)
    raise AssertionError(f"run {run_id} never reached {statuses}: {run}")


def test_sigkill_during_a_live_run_loses_no_completed_run(tmp_path):
    srv = start_server(tmp_path)
    completed: dict[str, dict] = {}
    try:
        for points in (30, 40):
            r = httpx.post(f"{srv.url}/api/sequences/tracker_noise/runs", headers=srv.headers,
                           json={"mode": "live", "params": {"points": points}})
            assert r.status_code == 202, r.text
            run = wait_status(srv.url, r.json()["id"], ("done", "failed"))
            assert run["status"] == "done", run
            completed[run["id"]] = httpx.get(f"{srv.url}/api/runs/{run['id']}/result").json()
        offline = httpx.post(f"{srv.url}/api/sequences/tracker_noise/runs", headers=srv.headers,
                             json={"mode": "offline", "params": {"points": 50}}).json()
        run = wait_status(srv.url, offline["id"], ("done", "failed"))
        assert run["status"] == "done", run
        completed[run["id"]] = httpx.get(f"{srv.url}/api/runs/{run['id']}/result").json()
        # the encoder initialization drives every joint in turn: several seconds of live run
        live = httpx.post(f"{srv.url}/api/encoders/initialize", headers=srv.headers).json()
        end = time.monotonic() + 30
        while httpx.get(f"{srv.url}/api/runs/{live['id']}").json()["progress"] <= 0.05:
            assert time.monotonic() < end, "the live run made no progress"
            time.sleep(0.05)
        in_progress = httpx.get(f"{srv.url}/api/runs/{live['id']}").json()
        assert in_progress["status"] == "running"
        srv.proc.send_signal(signal.SIGKILL)
        srv.proc.wait(10)
        assert srv.proc.returncode == -signal.SIGKILL
    finally:
        if srv.proc.poll() is None:
            stop_server(srv.proc)

    again = start_server(tmp_path)  # the same data directory
    try:
        runs = {r["id"]: r for r in httpx.get(f"{again.url}/api/runs").json()}
        lost = [run_id for run_id in completed if runs.get(run_id, {}).get("status") != "done"]
        for run_id, result in completed.items():
            assert httpx.get(f"{again.url}/api/runs/{run_id}/result").json() == result
        interrupted = runs[live["id"]]
        assert interrupted["status"] == "interrupted" and interrupted["finished_at"], interrupted
        assert interrupted["progress"] >= in_progress["progress"]
        r = httpx.get(f"{again.url}/api/runs/{live['id']}/result")
        assert r.status_code == 409 and "interrupted" in r.json()["detail"]
        audit = httpx.get(f"{again.url}/api/audit", params={"limit": 500}).json()["entries"]
        assert any(e["action"] == "encoders.initialize" and e["accepted"] for e in audit)  # the log survived too
        # the restarted console takes a new live run
        r = httpx.post(f"{again.url}/api/sequences/tracker_noise/runs", headers=again.headers,
                       json={"mode": "live", "params": {"points": 20}})
        assert r.status_code == 202, r.text
        assert wait_status(again.url, r.json()["id"], ("done", "failed"))["status"] == "done"
    finally:
        stop_server(again.proc)
    assert lost == []
    print(f"\nSIGKILL: {len(completed)} completed runs before the kill, {len(lost)} lost after the restart "
          f"(results identical); the live run killed at {in_progress['progress']:.0%} shows as "
          f"'{interrupted['status']}'; audit log intact")
