"""Operator auth, mastership, the audit log and the live-run lock (issue 7, items 2-4)."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from fastapi.testclient import TestClient

from app.security import UnsafeBinding
from app.server import create_app
from app.settings import ServiceSettings
from tests.api.helpers import REPO, TEST_TOKEN, auth_headers, start_server, stop_server, wait_state

JOG = {"mode": "joint", "joint": 2, "direction": 1, "speed_deg_s": 3.0, "timeout_ms": 2000}

# Every route that can move the arm, change a setting, reset an e-stop, start or cancel a run, or
# change who holds control: (method, path, body).
PROTECTED = [
    ("POST", "/api/move", {"target_in": [15.0, 3.0, 2.0]}),
    ("POST", "/api/joints", {"joints_deg": [1.0, 2.0, 3.0, 4.0]}),
    ("POST", "/api/jog", JOG),
    ("POST", "/api/reset", None),
    ("POST", "/api/encoders/zero", {"joints": [1]}),
    ("POST", "/api/encoders/initialize", None),
    ("PUT", "/api/controller", {"gain": 0.2}),
    ("POST", "/api/kinematics/revert", None),
    ("POST", "/api/sequences/tracker_noise/runs", {"mode": "offline", "params": {"points": 20}}),
    ("DELETE", "/api/runs/0123abcd", None),
    ("POST", "/api/control", None),
    ("POST", "/api/control/release", None),
    ("POST", "/api/control/takeover", None),
]
OPEN_READS = ["/healthz", "/api/state", "/api/controller", "/api/path", "/api/config", "/api/timing",
              "/api/control", "/api/audit", "/api/runs", "/api/sequences", "/api/kinematics", "/openapi.json"]


@pytest.fixture
def client(tmp_path):
    app = create_app(ServiceSettings(viewer=False, data_dir=tmp_path, seed=3, token=TEST_TOKEN,
                                     control_timeout_s=0.6))
    with TestClient(app, headers=auth_headers(client_id="operator-a")) as c:
        yield c


def other(client, client_id: str | None = None, token: str | None = TEST_TOKEN) -> TestClient:
    """Another client of the same app (another tab or machine)."""
    headers = {}
    if token is not None:
        headers["Authorization"] = f"Bearer {token}"
    if client_id is not None:
        headers["X-Client-Id"] = client_id
    return TestClient(client.app, headers=headers)


def arm_state(client) -> dict:
    s = client.get("/api/state").json()
    return {k: s[k] for k in ("mode", "target_in", "joint_target_deg", "encoders_zeroed", "controller")}


def test_every_protected_route_needs_the_token_and_nothing_moves_without_it(client):
    before = arm_state(client)
    tried = 0
    for token in (None, "wrong-token-0000000000", ""):
        intruder = other(client, "intruder", token=token)
        for method, path, body in PROTECTED:
            r = intruder.request(method, path, json=body)
            tried += 1
            assert r.status_code == 401, (method, path, token, r.status_code, r.text)
            assert r.headers["www-authenticate"] == "Bearer"
            err = r.json()
            assert set(err) == {"detail", "field", "errors"} and "Bearer" in err["detail"]
    assert arm_state(client) == before
    assert client.get("/api/control").json()["holder"] is None  # a refused request takes nothing
    refused = [e for e in client.get("/api/audit", params={"limit": 500}).json()["entries"]
               if e["client_id"] == "intruder"]
    assert len(refused) == tried and all(not e["accepted"] and e["reason"].startswith("401") for e in refused)
    print(f"\nauth: {tried} unauthenticated protected requests, all 401, all audited, arm unchanged")


def test_stop_estop_and_reads_need_no_token(client):
    observer = other(client, "observer", token=None)
    for path in OPEN_READS:
        assert observer.get(path).status_code == 200, path
    assert observer.post("/api/stop").status_code == 200
    r = observer.post("/api/estop")
    assert r.status_code == 200 and r.json()["mode"] == "estopped"
    assert observer.post("/api/reset").status_code == 401  # the e-stop is reset by the operator only
    assert client.post("/api/reset").json()["mode"] == "idle"


def test_openapi_documents_401_with_the_one_error_schema(client):
    doc = client.get("/openapi.json").json()
    for path, method in (("/api/move", "post"), ("/api/jog", "post"), ("/api/controller", "put"),
                         ("/api/control/takeover", "post")):
        schema = doc["paths"][path][method]["responses"]["401"]["content"]["application/json"]["schema"]
        assert schema["$ref"].endswith("/ErrorResponse")


def test_the_operator_commands_with_the_token(client):
    assert client.post("/api/jog", json=JOG).json()["mode"] == "jogging"
    assert client.post("/api/stop").status_code == 200


def test_mastership_conflict_names_the_holder_and_stop_is_never_refused(client):
    b = other(client, "operator-b")
    assert client.post("/api/jog", json=JOG).status_code == 200  # implicit take by operator-a
    control = client.get("/api/control").json()
    assert control["holder"] == "operator-a" and control["you_hold_control"]
    before = arm_state(client)
    r = b.post("/api/move", json={"target_in": [15.0, 3.0, 2.0]})
    assert r.status_code == 409 and "'operator-a'" in r.json()["detail"] and "takeover" in r.json()["detail"]
    assert b.put("/api/controller", json={"gain": 0.3}).status_code == 409
    assert arm_state(client) == before
    assert b.post("/api/stop").status_code == 200  # stop is never refused for mastership
    assert client.get("/api/control").json()["holder"] == "operator-a"  # ... and takes nothing
    r = b.post("/api/control/takeover")
    assert r.status_code == 200 and r.json()["holder"] == "operator-b" and r.json()["previous_holder"] == "operator-a"
    r = client.post("/api/jog", json=JOG)
    assert r.status_code == 409 and "'operator-b'" in r.json()["detail"]
    assert client.post("/api/control/release").status_code == 409  # a does not hold it
    assert b.post("/api/control/release").json()["holder"] is None
    assert client.post("/api/control").json()["holder"] == "operator-a"  # explicit take
    entries = client.get("/api/audit").json()["entries"]
    takeover = next(e for e in entries if e["action"] == "control.takeover")
    assert takeover["client_id"] == "operator-b" and takeover["detail"]["previous_holder"] == "operator-a"
    assert any(e["action"] == "move" and not e["accepted"] and "operator-a" in e["reason"] for e in entries)


def test_control_is_released_when_its_holder_goes_quiet(client):
    b = other(client, "operator-b")
    assert client.post("/api/encoders/zero", json={}).status_code == 200
    assert b.post("/api/encoders/zero", json={}).status_code == 409
    time.sleep(0.8)  # the fixture's control_timeout_s is 0.6
    assert client.get("/api/control").json()["holder"] is None
    assert b.post("/api/encoders/zero", json={}).status_code == 200
    assert client.get("/api/control").json()["holder"] == "operator-b"


def test_requests_without_a_client_id_are_one_anonymous_client(client):
    script = other(client, None)
    assert script.post("/api/encoders/zero", json={}).status_code == 200
    assert script.post("/api/jog", json=JOG).status_code == 200
    assert client.get("/api/control").json()["holder"] == "anonymous"
    assert client.post("/api/jog", json=JOG).status_code == 409


def test_audit_log_records_who_what_and_why_with_paging(client):
    client.post("/api/joints", json={"joints_deg": [0.0, 1.0, 2.0, 3.0]})
    client.post("/api/joints", json={"joints_deg": [0.0, 1.0, 2.0, 900.0]})  # outside the limits
    client.post("/api/move", content=b'{"target_in": [1, NaN, 2]}', headers={"content-type": "application/json"})
    client.post("/api/stop")
    page1 = client.get("/api/audit", params={"limit": 2}).json()
    assert [e["action"] for e in page1["entries"]] == ["stop", "move"]
    nan_move = page1["entries"][1]
    assert not nan_move["accepted"] and nan_move["reason"].startswith("422") and "target_in[1]" in nan_move["reason"]
    assert nan_move["detail"] == {"target_in": [1, "NaN", 2]}
    page2 = client.get("/api/audit", params={"limit": 2, "before_id": page1["next_before_id"]}).json()
    bad, good = page2["entries"]
    assert bad["action"] == "joints" and not bad["accepted"] and "joints_deg" in bad["reason"]
    assert good["accepted"] and good["detail"] == {"joints_deg": [0.0, 1.0, 2.0, 3.0]}
    assert good["client_id"] == "operator-a" and good["remote"] and good["t_unix"] > 1.7e9
    assert all(page1["entries"][-1]["id"] > e["id"] for e in page2["entries"])


def test_a_held_jog_is_one_audit_entry_not_one_per_renewal(client):
    for _ in range(10):
        assert client.post("/api/jog", json=JOG).status_code == 200
    client.post("/api/stop")
    actions = [e["action"] for e in client.get("/api/audit").json()["entries"]]
    assert actions[:2] == ["stop", "jog"] and actions.count("jog") == 1


def test_motion_is_refused_during_a_live_run_and_stop_cancels_it(client):
    r = client.post("/api/encoders/initialize")
    assert r.status_code == 202, r.text
    run_id = r.json()["id"]
    before_moves = client.get("/api/state").json()["mode"]
    for method, path, body in [("POST", "/api/jog", JOG), ("POST", "/api/joints", {"joints_deg": [0, 0, 0, 0]}),
                               ("PUT", "/api/controller", {"gain": 0.3}), ("POST", "/api/encoders/zero", {})]:
        r = client.request(method, path, json=body)
        assert r.status_code == 409 and run_id in r.json()["detail"] and "live test run" in r.json()["detail"]
    assert before_moves != "fault"
    r = client.post("/api/stop")
    assert r.status_code == 200 and r.json()["cancelled_run_id"] == run_id
    end = time.monotonic() + 20
    while client.get(f"/api/runs/{run_id}").json()["status"] == "running" and time.monotonic() < end:
        time.sleep(0.05)
    assert client.get(f"/api/runs/{run_id}").json()["status"] == "cancelled"
    wait_state(client, lambda s: s["mode"] == "idle")
    assert client.post("/api/jog", json=JOG).status_code == 200  # free again


def test_estop_cancels_a_live_run(client):
    run_id = client.post("/api/encoders/initialize").json()["id"]
    r = other(client, "passer-by", token=None).post("/api/estop")
    assert r.status_code == 200 and r.json()["cancelled_run_id"] == run_id and r.json()["mode"] == "estopped"
    end = time.monotonic() + 20
    while client.get(f"/api/runs/{run_id}").json()["status"] == "running" and time.monotonic() < end:
        time.sleep(0.05)
    assert client.get(f"/api/runs/{run_id}").json()["status"] in ("cancelled", "failed")
    assert client.get("/api/state").json()["mode"] == "estopped"


def test_websocket_jog_needs_the_token_but_state_frames_are_open(client):
    browser = other(client, None, token=None)  # a browser cannot set a WebSocket's headers

    def jog_over(url: str, first: dict | None = None) -> list[dict]:
        with browser.websocket_connect(url) as ws:
            frames = [json.loads(ws.receive_text())]
            assert "tick" in frames[0]  # a state frame, open to anyone
            if first is not None:
                ws.send_text(json.dumps(first))
            ws.send_text(json.dumps({"type": "jog", **JOG}))
            replies = []
            while len(replies) < (2 if first else 1):
                msg = json.loads(ws.receive_text())
                if "type" in msg:
                    replies.append(msg)
            ws.send_text(json.dumps({"type": "stop"}))
            return replies

    denied = jog_over("/api/stream?hz=50&client_id=ws-a")
    assert denied[0]["type"] == "error" and denied[0]["status"] == 401
    wrong = jog_over("/api/stream?hz=50&client_id=ws-a", {"type": "auth", "token": "not-the-token"})
    assert wrong[0]["status"] == 401 and wrong[1]["status"] == 401
    by_query = jog_over(f"/api/stream?hz=50&client_id=ws-a&token={TEST_TOKEN}")
    assert by_query[0]["type"] == "ack" and by_query[0]["mode"] == "jogging"
    by_message = jog_over("/api/stream?hz=50&client_id=ws-a", {"type": "auth", "token": TEST_TOKEN})
    assert by_message[0] == {"type": "ack", "auth": True} and by_message[1]["mode"] == "jogging"
    blocked = jog_over(f"/api/stream?hz=50&client_id=ws-b&token={TEST_TOKEN}")  # ws-a holds control
    assert blocked[0]["status"] == 409 and "ws-a" in blocked[0]["detail"]


def test_no_auth_works_on_loopback_only(tmp_path):
    app = create_app(ServiceSettings(viewer=False, data_dir=tmp_path, auth=False))
    with TestClient(app) as c:
        assert c.post("/api/jog", json=JOG).status_code == 200
        c.post("/api/stop")
    with pytest.raises(UnsafeBinding, match="--allow-remote-no-auth"):
        create_app(ServiceSettings(viewer=False, data_dir=tmp_path, auth=False, host="0.0.0.0"))
    create_app(ServiceSettings(viewer=False, data_dir=tmp_path, auth=False, host="0.0.0.0",
                               allow_remote_no_auth=True))
    run = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--host", "0.0.0.0", "--no-auth", "--no-viewer",
                          "--data-dir", str(tmp_path / "d")], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert run.returncode != 0 and "refusing to serve on 0.0.0.0 without operator auth" in run.stderr


def test_served_console_url_carries_the_token_and_a_generated_one_works(tmp_path):
    srv = start_server(tmp_path, extra_env={"WINGBOX_TOKEN": ""})  # empty: generate one
    try:
        time.sleep(0.2)
        import httpx
        assert httpx.post(srv.url + "/api/jog", json=JOG).status_code == 401
    finally:
        stop_server(srv.proc)
    out = srv.proc.stdout.read()
    line = next(li for li in out.splitlines() if li.startswith("Wingbox console:"))
    token = line.split("?token=")[1].split()[0]
    assert len(token) >= 24 and token != TEST_TOKEN

    srv = start_server(tmp_path)  # WINGBOX_TOKEN set: that one is used and printed
    try:
        import httpx
        r = httpx.post(srv.url + "/api/jog", json=JOG, headers=srv.headers)
        assert r.status_code == 200, r.text
        httpx.post(srv.url + "/api/stop")
    finally:
        stop_server(srv.proc)
    assert f"?token={TEST_TOKEN}" in srv.proc.stdout.read()
