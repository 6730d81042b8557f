"""Strict validation: wrong types, non-finite numbers, oversized bodies, limits; one error schema."""

from __future__ import annotations

import json

import pytest

ERROR_KEYS = {"detail", "field", "errors"}


def post_raw(client, path, text: str):
    return client.post(path, content=text.encode(), headers={"content-type": "application/json"})


def assert_error(r, status: int, field: str | None):
    assert r.status_code == status, r.text
    body = r.json()  # always valid JSON
    assert set(body) == ERROR_KEYS
    assert body["field"] == field, body
    assert body["errors"] and all(set(e) == {"field", "message", "type"} for e in body["errors"])
    return body


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999", "-1e400"])
def test_non_finite_numbers_are_refused_naming_the_field_and_never_echoed(client, literal):
    r = post_raw(client, "/api/move", '{"target_in": [10.0, %s, 2.46]}' % literal)
    body = assert_error(r, 422, "target_in[1]")
    assert "finite" in body["detail"]
    assert literal not in r.text  # the value is not echoed

    def refuse(token):
        raise AssertionError(f"non-finite {token} in the answer")
    json.loads(r.text, parse_constant=refuse)  # strict JSON


@pytest.mark.parametrize("path,text,field", [
    ("/api/joints", '{"joints_deg": [0, 0, NaN, 0]}', "joints_deg[2]"),
    ("/api/jog", '{"mode": "joint", "joint": 1, "direction": 1, "speed_deg_s": Infinity}', "speed_deg_s"),
    ("/api/controller", '{"gain": NaN}', "gain"),
    ("/api/controller", '{"joint_velocity_limits_deg_s": [1, 2, 3, -Infinity]}', "joint_velocity_limits_deg_s[3]"),
])
def test_non_finite_in_every_body(client, path, text, field):
    method = client.put if path == "/api/controller" else client.post
    r = method(path, content=text.encode(), headers={"content-type": "application/json"})
    assert_error(r, 422, field)


@pytest.mark.parametrize("payload,field", [
    ({"target_in": [10.0, "8", 2.46]}, "target_in[1]"),
    ({"target_in": [10.0, True, 2.46]}, "target_in[1]"),
    ({"target_in": [10.0, 8.0]}, "target_in"),
    ({"target_in": "10, 8, 2"}, "target_in"),
    ({"target": [10.0, 8.0, 2.46]}, "target_in"),
    ({}, "target_in"),
])
def test_malformed_move_bodies(client, payload, field):
    body = assert_error(client.post("/api/move", json=payload), 422, field)
    assert body["detail"]


def test_unknown_fields_are_refused(client):
    r = client.post("/api/move", json={"target_in": [10.0, 8.0, 2.46], "speed": 3})
    assert_error(r, 422, "speed")


def test_malformed_json_is_422(client):
    assert_error(post_raw(client, "/api/move", '{"target_in": [10, 8,'), 422, None)


@pytest.mark.parametrize("payload,field", [
    ({"mode": "joint", "joint": 5, "direction": 1, "speed_deg_s": 1.0}, "joint"),
    ({"mode": "joint", "joint": "2", "direction": 1, "speed_deg_s": 1.0}, "joint"),
    ({"mode": "joint", "joint": 2, "direction": True, "speed_deg_s": 1.0}, "direction"),
    ({"mode": "joint", "joint": 2, "direction": 2, "speed_deg_s": 1.0}, "direction"),
    ({"mode": "joint", "joint": 2, "direction": 1, "speed_deg_s": 11.0}, "speed_deg_s"),
    ({"mode": "joint", "joint": 2, "direction": 1, "speed_deg_s": -1.0}, "speed_deg_s"),
    ({"mode": "joint", "joint": 2, "direction": 1, "speed_deg_s": "1"}, "speed_deg_s"),
    ({"mode": "cartesian", "axis": "x", "direction": 1, "speed_in_s": 2.5}, "speed_in_s"),
    ({"mode": "cartesian", "axis": "w", "direction": 1, "speed_in_s": 0.5}, "axis"),
    ({"mode": "spin", "axis": "x", "direction": 1, "speed_in_s": 0.5}, "mode"),
    ({"mode": "joint", "joint": 2, "direction": 1, "speed_deg_s": 1.0, "timeout_ms": 5}, "timeout_ms"),
])
def test_jog_validation(client, payload, field):
    assert_error(client.post("/api/jog", json=payload), 422, field)
    assert client.get("/api/state").json()["mode"] == "idle"  # nothing was clamped and accepted


@pytest.mark.parametrize("payload,field", [
    ({"joints": [5]}, "joints[0]"),
    ({"joints": [True]}, "joints[0]"),
    ({"joints": [1.0]}, "joints[0]"),
    ({"joints": "all"}, "joints"),
])
def test_zero_validation(client, payload, field):
    assert_error(client.post("/api/encoders/zero", json=payload), 422, field)
    assert client.get("/api/state").json()["encoders_zeroed"] == [False] * 4


def test_body_over_one_megabyte_is_413_before_parsing(client):
    big = json.dumps({"target_in": [1.0, 2.0, 3.0], "pad": "x" * 1_100_000})
    r = post_raw(client, "/api/move", big)
    assert_error(r, 413, "body")


def test_chunked_body_over_one_megabyte_is_413(client):
    def chunks():
        yield b'{"target_in": [1, 2, 3], "pad": "'
        for _ in range(20):
            yield b"x" * 64_000
        yield b'"}'

    r = client.post("/api/move", content=chunks(), headers={"content-type": "application/json"})
    assert_error(r, 413, "body")


def test_body_just_under_the_limit_is_parsed_normally(client):
    text = json.dumps({"target_in": [1.0, 2.0, 3.0], "pad": "x" * 900_000})
    assert_error(post_raw(client, "/api/move", text), 422, "pad")  # refused as an unknown field, not 413


def test_query_validation_uses_the_schema_too(client):
    assert_error(client.get("/api/path?last=0"), 422, "last")
    assert_error(client.get("/api/path?last=abc"), 422, "last")
