"""Bad input and fuzzing (issue 7, item 5): a battery of malformed requests, then schemathesis over
the app's own OpenAPI document. Both print the figures the README quotes:

    python3 -m pytest tests/test_robustness.py -q -s
"""

from __future__ import annotations

import time

import httpx
import hypothesis
import hypothesis.errors
import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from schemathesis.specs.openapi.checks import (content_type_conformance, response_schema_conformance,
                                               status_code_conformance)
from schemathesis.checks import not_a_server_error

from app.server import create_app
from app.settings import ServiceSettings
from tests.api.helpers import TEST_TOKEN, auth_headers, start_server, stop_server

JSON = {"content-type": "application/json"}
JOG = {"mode": "joint", "joint": 2, "direction": 1, "speed_deg_s": 3.0}


def case(method, path, body=None, raw: bytes | None = None, field: str | None = None, headers=None):
    return {"method": method, "path": path, "body": body, "raw": raw, "field": field, "headers": headers}


BATTERY = [
    # wrong types
    case("POST", "/api/move", {"target_in": "15,3,2"}, field="target_in"),
    case("POST", "/api/move", {"target_in": [15.0, "3", 2.0]}, field="target_in[1]"),
    case("POST", "/api/move", {"target_in": [True, 3.0, 2.0]}, field="target_in[0]"),
    case("POST", "/api/move", {"target_in": None}, field="target_in"),
    case("POST", "/api/move", {"target_in": {"x": 1}}, field="target_in"),
    case("POST", "/api/move", [15.0, 3.0, 2.0]),
    case("POST", "/api/joints", {"joints_deg": ["a", "b", "c", "d"]}, field="joints_deg[0]"),
    case("POST", "/api/jog", {**JOG, "speed_deg_s": "fast"}, field="speed_deg_s"),
    case("POST", "/api/jog", {**JOG, "joint": "2"}, field="joint"),
    case("POST", "/api/jog", {**JOG, "joint": 2.5}, field="joint"),
    case("POST", "/api/jog", {**JOG, "direction": 2}, field="direction"),
    case("POST", "/api/jog", {**JOG, "direction": True}, field="direction"),
    case("POST", "/api/jog", {**JOG, "timeout_ms": "250"}, field="timeout_ms"),
    case("PUT", "/api/controller", {"gain": "0.1"}, field="gain"),
    case("PUT", "/api/controller", {"loop_rate_hz": [100]}, field="loop_rate_hz"),
    case("POST", "/api/encoders/zero", {"joints": "1,2"}, field="joints"),
    case("POST", "/api/sequences/tracker_noise/runs", {"mode": "offline", "seed": "7"}, field="seed"),
    case("POST", "/api/sequences/tracker_noise/runs", {"mode": "offline", "params": {"points": "many"}},
         field="points"),
    # missing fields
    case("POST", "/api/move", {}, field="target_in"),
    case("POST", "/api/joints", {}, field="joints_deg"),
    case("POST", "/api/jog", {"mode": "joint", "direction": 1, "speed_deg_s": 2.0}, field="joint"),
    case("POST", "/api/jog", {"mode": "cartesian", "direction": 1, "speed_in_s": 0.5}, field="axis"),
    case("POST", "/api/jog", {"joint": 1, "direction": 1, "speed_deg_s": 2.0}, field="mode"),
    case("POST", "/api/move", raw=b"", field=None),
    # NaN and Infinity written into the JSON, and numbers that overflow to infinity
    case("POST", "/api/move", raw=b'{"target_in": [NaN, 3, 2]}', field="target_in[0]"),
    case("POST", "/api/move", raw=b'{"target_in": [15, Infinity, 2]}', field="target_in[1]"),
    case("POST", "/api/move", raw=b'{"target_in": [15, 3, -Infinity]}', field="target_in[2]"),
    case("POST", "/api/joints", raw=b'{"joints_deg": [0, 0, 0, 1e999]}', field="joints_deg[3]"),
    case("POST", "/api/jog", raw=b'{"mode": "joint", "joint": 1, "direction": 1, "speed_deg_s": NaN}',
         field="speed_deg_s"),
    case("PUT", "/api/controller", raw=b'{"gain": Infinity}', field="gain"),
    case("PUT", "/api/controller", raw=b'{"joint_velocity_limits_deg_s": [1, 2, NaN, 4]}',
         field="joint_velocity_limits_deg_s[2]"),
    # huge numbers
    case("POST", "/api/move", {"target_in": [1e300, 3.0, 2.0]}, field="target_in"),
    case("POST", "/api/move", raw=b'{"target_in": [1' + b"0" * 400 + b', 3, 2]}', field="target_in"),
    case("POST", "/api/joints", {"joints_deg": [1e308, 0, 0, 0]}, field="joints_deg[0]"),
    case("POST", "/api/jog", {**JOG, "speed_deg_s": 1e308}, field="speed_deg_s"),
    case("POST", "/api/jog", {**JOG, "timeout_ms": 10 ** 30}, field="timeout_ms"),
    case("POST", "/api/jog", {**JOG, "joint": 2 ** 70}, field="joint"),
    case("PUT", "/api/controller", {"gain": 1e308}, field="gain"),
    case("PUT", "/api/controller", {"loop_rate_hz": 1e9}, field="loop_rate_hz"),
    case("POST", "/api/sequences/tracker_noise/runs", {"mode": "offline", "seed": 2 ** 80}, field="seed"),
    case("POST", "/api/sequences/tracker_noise/runs", {"mode": "offline", "params": {"points": 10 ** 12}},
         field="points"),
    # vectors of the wrong length
    case("POST", "/api/move", {"target_in": [15.0, 3.0]}, field="target_in"),
    case("POST", "/api/move", {"target_in": [15.0, 3.0, 2.0, 1.0]}, field="target_in"),
    case("POST", "/api/move", {"target_in": []}, field="target_in"),
    case("POST", "/api/joints", {"joints_deg": [0.0, 0.0, 0.0]}, field="joints_deg"),
    case("POST", "/api/joints", {"joints_deg": [0.0] * 5}, field="joints_deg"),
    case("PUT", "/api/controller", {"joint_velocity_limits_deg_s": [5.0] * 3}, field="joint_velocity_limits_deg_s"),
    case("POST", "/api/encoders/zero", {"joints": [1, 2, 3, 4, 1]}, field="joints"),
    # out of range, unreachable
    case("POST", "/api/joints", {"joints_deg": [0.0, 0.0, 0.0, 95.0]}, field="joints_deg[3]"),
    case("POST", "/api/jog", {**JOG, "speed_deg_s": 500.0}, field="speed_deg_s"),
    case("POST", "/api/jog", {**JOG, "speed_deg_s": -3.0}, field="speed_deg_s"),
    case("POST", "/api/jog", {**JOG, "joint": 0}, field="joint"),
    case("POST", "/api/jog", {**JOG, "joint": 5}, field="joint"),
    case("POST", "/api/encoders/zero", {"joints": [0]}, field="joints[0]"),
    case("PUT", "/api/controller", {"gain": -1.0}, field="gain"),
    # unknown enum values and unknown fields
    case("POST", "/api/jog", {**JOG, "mode": "diagonal"}, field="mode"),
    case("POST", "/api/jog", {"mode": "cartesian", "axis": "w", "direction": 1, "speed_in_s": 0.5}, field="axis"),
    case("PUT", "/api/controller", {"inversion": "magic"}, field="inversion"),
    case("PUT", "/api/controller", {"jacobian_update": "sometimes"}, field="jacobian_update"),
    case("POST", "/api/sequences/tracker_noise/runs", {"mode": "sideways"}, field="mode"),
    case("POST", "/api/move", {"target_in": [15.0, 3.0, 2.0], "speed": 9}, field="speed"),
    case("PUT", "/api/controller", {"gain": 0.1, "turbo": True}, field="turbo"),
    # not JSON at all, or not declared as JSON
    case("POST", "/api/move", raw=b'{"target_in": [15, 3, 2]'),
    case("POST", "/api/move", raw=b"\x00\xff\xfe garbage"),
    case("POST", "/api/move", raw=b'{"target_in": [15, 3, 2]}', headers={"content-type": "text/plain"}),
    case("POST", "/api/move", raw=b"[" * 100_000 + b"]" * 100_000),
    # oversized bodies
    case("POST", "/api/move", raw=b'{"target_in": [15, 3, 2], "pad": "' + b"x" * 1_100_000 + b'"}', field="body"),
    case("PUT", "/api/controller", raw=b" " * 2_000_000, field="body"),
    # path tricks in ids, and bad query values
    case("GET", "/api/runs/..%2F..%2Fetc%2Fpasswd"),
    case("GET", "/api/runs/%2e%2e"),
    case("GET", "/api/runs/abc;rm -rf"),
    case("GET", "/api/runs/" + "a" * 300, field="run_id"),
    case("GET", "/api/runs/%00"),
    case("GET", "/api/runs/doesnotexist/result", field="id"),
    case("GET", "/api/runs/..%5c..%5cwindows/data.csv"),
    case("DELETE", "/api/runs/..%2Fstore"),
    case("POST", "/api/sequences/..%2Ftracker_noise/runs", {"mode": "offline"}),
    case("POST", "/api/sequences/TRACKER_NOISE/runs", {"mode": "offline"}, field="name"),
    case("POST", "/api/sequences/no_such_sequence/runs", {"mode": "offline"}, field="name"),
    case("GET", "/api/audit?limit=-1", field="limit"),
    case("GET", "/api/audit?limit=NaN", field="limit"),
    case("GET", "/api/audit?before_id=1e99", field="before_id"),
    case("GET", "/api/path?last=0", field="last"),
    case("GET", "/api/path?last=99999999999999999999", field="last"),
]


def arm_state(client) -> dict:
    s = client.get("/api/state").json()
    return {k: s[k] for k in ("mode", "target_in", "joint_target_deg", "encoders_zeroed", "controller", "fault_message")}


@pytest.fixture
def client(tmp_path):
    app = create_app(ServiceSettings(viewer=False, data_dir=tmp_path, seed=3, token=TEST_TOKEN))
    with TestClient(app, headers=auth_headers()) as c:
        yield c


def test_a_battery_of_malformed_requests_gets_4xx_naming_the_field_and_changes_nothing(client):
    before = arm_state(client)
    ticks_before = client.get("/api/state").json()["tick"]
    statuses: dict[int, int] = {}
    for c in BATTERY:
        if c["raw"] is not None:
            r = client.request(c["method"], c["path"], content=c["raw"], headers=c["headers"] or JSON)
        else:
            r = client.request(c["method"], c["path"], json=c["body"])
        statuses[r.status_code] = statuses.get(r.status_code, 0) + 1
        where = f"{c['method']} {c['path'][:80]} {str(c['body'] or c['raw'])[:80]}"
        assert 400 <= r.status_code < 500, (where, r.status_code, r.text[:300])
        err = r.json()
        assert set(err) == {"detail", "field", "errors"} and err["detail"], (where, err)
        if c["field"] is not None:
            named = [err["field"] or ""] + [e["field"] or "" for e in err["errors"]]
            assert any(c["field"] in f for f in named) or c["field"] in err["detail"], (where, err)
        assert "NaN" not in r.text and "Infinity" not in r.text  # nothing non-finite echoed back
    after = arm_state(client)
    assert after == before
    assert client.get("/api/state").json()["tick"] > ticks_before and client.app.state.loop.running
    five_xx = sum(n for s, n in statuses.items() if s >= 500)
    print(f"\nbattery: {len(BATTERY)} malformed requests, {five_xx} 5xx, status counts {dict(sorted(statuses.items()))}; "
          "arm state unchanged")


FUZZ_EXAMPLES = 15  # per operation and mode; deterministic (derandomized), so every run tries the same cases


def test_schemathesis_over_the_openapi_document_finds_no_5xx_and_no_schema_violation(tmp_path):
    """Against a real `wingbox serve` (uvicorn, its own lifespan), every operation of its document."""
    server = start_server(tmp_path)
    try:
        fuzz(server)
    finally:
        stop_server(server.proc)


def fuzz(server) -> None:
    schema = schemathesis.openapi.from_url(server.url + "/openapi.json")
    checks = [not_a_server_error, response_schema_conformance, status_code_conformance, content_type_conformance]
    figures = {"operations": 0, "cases": 0, "5xx": 0}  # cases: valid (positive) and invalid (negative) ones
    statuses: dict[int, int] = {}
    failures: list[str] = []

    for result, mode in [(r, m) for r in schema.get_all_operations() for m in schemathesis.GenerationMode]:
        operation = result.ok()
        figures["operations"] += mode is schemathesis.GenerationMode.POSITIVE

        @settings(max_examples=FUZZ_EXAMPLES, derandomize=True, database=None, deadline=None,
                  suppress_health_check=list(HealthCheck), phases=[hypothesis.Phase.explicit,
                                                                   hypothesis.Phase.generate])
        @given(case=operation.as_strategy(generation_mode=mode))
        def run(case):
            response = case.call(base_url=server.url, headers={**server.headers, "X-Client-Id": "fuzzer"},
                                 timeout=10)
            figures["cases"] += 1
            statuses[response.status_code] = statuses.get(response.status_code, 0) + 1
            if response.status_code >= 500:
                figures["5xx"] += 1
            try:
                case.validate_response(response, checks=checks)
            except Exception as exc:  # noqa: BLE001 -- collected, reported together below
                failures.append(f"{operation.label}: {type(exc).__name__}: {str(exc)[:400]}")

        try:
            run()
        except hypothesis.errors.Unsatisfiable:  # nothing invalid to send (no parameters, no body)
            figures["no_negative"] = figures.get("no_negative", 0) + 1
    tick = httpx.get(server.url + "/api/state").json()["tick"]
    time.sleep(0.3)
    health = httpx.get(server.url + "/healthz").json()
    assert health["status"] == "ok" and health["loop_running"]
    assert health["tick"] > tick + 5  # the control thread is alive and ticking
    print(f"\nschemathesis: {figures['operations']} operations, {figures['cases']} cases, {figures['5xx']} 5xx, "
          f"{len(failures)} check failures; statuses {dict(sorted(statuses.items()))}; control loop alive and "
          f"ticking afterwards (tick {health['tick']}, mode {health['mode']})")
    assert figures["5xx"] == 0 and not failures, "\n".join(failures[:10])
