"""REST routes of the test sequences and their runs, over a real RunManager with worker processes."""

import time

import pytest
from fastapi.testclient import TestClient

from app.server import create_app
from app.settings import ServiceSettings

TOKEN = "runs-api-test-token-0123"  # auth stays on: the operator's client sends the token


@pytest.fixture()
def client(tmp_path):
    app = create_app(ServiceSettings(data_dir=tmp_path, viewer=False, token=TOKEN))
    with TestClient(app, headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        yield c


def wait_final(client, run_id, timeout_s=60.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        run = client.get(f"/api/runs/{run_id}").json()
        if run["status"] in ("done", "failed", "cancelled", "interrupted"):
            return run
        time.sleep(0.2)
    raise AssertionError(f"run {run_id} did not finish: {run}")


def test_sequences_are_listed_with_schemas(client):
    r = client.get("/api/sequences")
    assert r.status_code == 200
    by_name = {s["name"]: s for s in r.json()}
    for name in ("tracker_noise", "servo_steady_state", "baseline", "encoder_initialization"):
        assert name in by_name
        assert by_name[name]["params_schema"]["type"] == "object"
        assert by_name[name]["thesis_section"]
    assert by_name["tracker_noise"]["params_schema"]["properties"]["points"]["default"] == 1000


def test_offline_run_end_to_end(client):
    r = client.post("/api/sequences/tracker_noise/runs", json={"mode": "offline", "params": {"points": 200}})
    assert r.status_code == 202, r.text
    run = r.json()
    assert run["status"] in ("queued", "running") and run["params"]["points"] == 200
    done = wait_final(client, run["id"])
    assert done["status"] == "done", done
    assert done["progress"] == 1.0 and done["started_at"] and done["finished_at"]
    result = client.get(f"/api/runs/{run['id']}/result").json()
    std = result["summary"]["std_in"]
    assert len(std) == 3 and all(1e-6 < s < 1e-3 for s in std)
    assert result["charts"] and all(c["x"] in result["series"] for c in result["charts"])
    csv = client.get(f"/api/runs/{run['id']}/data.csv")
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    header = csv.text.splitlines()[0].split(",")
    assert set(header) == set(result["series"])
    assert [x["id"] for x in client.get("/api/runs").json()][0] == run["id"]


def test_runs_are_listed_newest_first(client):
    ids = [client.post("/api/sequences/tracker_noise/runs", json={"params": {"points": 20}}).json()["id"]
           for _ in range(2)]
    listed = [x["id"] for x in client.get("/api/runs").json()]
    assert listed.index(ids[1]) < listed.index(ids[0])
    for i in ids:
        wait_final(client, i)


def test_bad_requests_are_refused_with_the_field(client):
    r = client.post("/api/sequences/no_such/runs", json={})
    assert r.status_code == 404 and r.json()["field"] == "name" and "tracker_noise" in r.json()["detail"]
    r = client.post("/api/sequences/tracker_noise/runs", json={"params": {"bogus": 1}})
    assert r.status_code == 422 and r.json()["field"] == "bogus"
    r = client.post("/api/sequences/tracker_noise/runs", json={"params": {"points": "many"}})
    assert r.status_code == 422 and r.json()["field"] == "points"
    r = client.post("/api/sequences/tracker_noise/runs", json={"mode": "sideways"})
    assert r.status_code == 422 and r.json()["field"] == "mode"
    r = client.get("/api/runs/doesnotexist")
    assert r.status_code == 404 and r.json()["field"] == "id"
    for bad in ("..%2F..%2Fetc", "a%00b", "x" * 65):
        assert client.get(f"/api/runs/{bad}").status_code in (404, 422)
    assert client.get("/api/runs/doesnotexist/result").status_code == 404
    assert client.delete("/api/runs/doesnotexist").status_code == 404


def test_cancel_and_result_of_unfinished_run(client):
    run = client.post("/api/sequences/servo_steady_state/runs", json={"mode": "offline"}).json()
    r = client.delete(f"/api/runs/{run['id']}")
    assert r.status_code == 200
    final = wait_final(client, run["id"])
    assert final["status"] == "cancelled"
    r = client.get(f"/api/runs/{run['id']}/result")
    assert r.status_code == 409 and "cancelled" in r.json()["detail"]


def test_encoder_initialization_runs_live_and_zeroes_every_encoder(client):
    assert client.get("/api/state").json()["encoders_zeroed"] == [False] * 4
    r = client.post("/api/encoders/initialize")
    assert r.status_code == 202, r.text
    run = r.json()
    assert run["sequence"] == "encoder_initialization" and run["mode"] == "live"
    r2 = client.post("/api/sequences/tracker_noise/runs", json={"mode": "live"})
    assert r2.status_code == 409  # one live run at a time
    final = wait_final(client, run["id"], timeout_s=120)
    assert final["status"] == "done", final
    state = client.get("/api/state").json()
    assert state["encoders_zeroed"] == [True] * 4
    # Now Cartesian moves are allowed.
    tip = state["tool_fk_in"]
    r = client.post("/api/move", json={"target_in": [tip[0] - 1.0, tip[1] + 0.5, tip[2]]})
    assert r.status_code in (200, 202), r.text


def test_apply_and_revert_identified_kinematic_parameters(client):
    nominal = client.get("/api/kinematics").json()
    assert nominal["source"] == "nominal" and nominal["in_force"] == nominal["nominal"]
    noise = client.post("/api/sequences/tracker_noise/runs", json={"params": {"points": 20}}).json()
    calib = client.post("/api/sequences/kinematic_calibration/runs", json={"mode": "offline"}).json()
    wait_final(client, noise["id"])
    r = client.post("/api/kinematics/apply", json={"run_id": noise["id"]})
    assert r.status_code == 422 and r.json()["field"] == "run_id" and "tracker_noise" in r.json()["detail"]
    r = client.post("/api/kinematics/apply", json={"run_id": "doesnotexist"})
    assert r.status_code == 404
    done = wait_final(client, calib["id"], timeout_s=240)
    assert done["status"] == "done", done
    identified = client.get(f"/api/runs/{calib['id']}/result").json()["summary"]["identified_parameters"]
    r = client.post("/api/kinematics/apply", json={"run_id": calib["id"]})
    assert r.status_code == 200, r.text
    applied = r.json()
    assert applied["source"] == calib["id"]
    assert applied["in_force"]["L1_in"] == pytest.approx(identified["calibration_vector"][0])
    assert applied["in_force"] != applied["nominal"]
    assert client.get("/api/kinematics").json()["source"] == calib["id"]
    # Not while the arm moves.
    assert client.post("/api/jog", json={"mode": "joint", "joint": 1, "direction": 1,
                                         "speed_deg_s": 2}).status_code in (200, 202)
    r = client.post("/api/kinematics/revert")
    assert r.status_code == 409 and "stop" in r.json()["detail"]
    client.post("/api/stop")
    end = time.monotonic() + 10
    while client.get("/api/state").json()["mode"] != "idle" and time.monotonic() < end:
        time.sleep(0.1)
    r = client.post("/api/kinematics/revert")
    assert r.status_code == 200 and r.json()["source"] == "nominal"
    assert r.json()["in_force"] == r.json()["nominal"]
