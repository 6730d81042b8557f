"""GET/PUT /api/controller and GET/DELETE /api/path."""

from __future__ import annotations

import time

import pytest

from app.controller import ControllerSettings

from .helpers import wait_state


def test_get_controller_is_the_settings_in_force(client):
    assert ControllerSettings.model_validate(client.get("/api/controller").json()) == ControllerSettings()


def test_put_changes_only_the_given_fields(client):
    r = client.put("/api/controller", json={"gain": 0.02, "inversion": "damped", "jacobian_update": "spatial",
                                            "spatial_interval_in": 0.25})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["gain"] == 0.02 and body["inversion"] == "damped" and body["spatial_interval_in"] == 0.25
    assert body["joint_velocity_limits_deg_s"] == list(ControllerSettings().joint_velocity_limits_deg_s)
    assert client.get("/api/controller").json() == body
    assert client.get("/api/state").json()["controller"] == body


def test_what_get_returns_put_accepts(client):
    """A client may send back every field it read (the console's settings panel does)."""
    settings = client.get("/api/controller").json()
    settings["joint_accel_limit_deg_s2"] = 30.0
    r = client.put("/api/controller", json=settings)
    assert r.status_code == 200, r.text
    assert r.json() == settings


@pytest.mark.parametrize("payload,field", [
    ({"gain": 0.0}, "gain"),
    ({"gain": 2.0}, "gain"),
    ({"gain": "0.1"}, "gain"),
    ({"gain": True}, "gain"),
    ({"inversion": "svd"}, "inversion"),
    ({"loop_rate_hz": 5000.0}, "loop_rate_hz"),
    ({"joint_velocity_limits_deg_s": [10, 10, 10, 45]}, "joint_velocity_limits_deg_s"),
    ({"joint_velocity_limits_deg_s": [10, 10, 10]}, "joint_velocity_limits_deg_s"),
    ({"no_such_setting": 1}, "no_such_setting"),
])
def test_invalid_settings_are_refused_naming_the_field(client, payload, field):
    r = client.put("/api/controller", json=payload)
    assert r.status_code == 422, r.text
    assert r.json()["field"] == field
    assert client.get("/api/controller").json() == ControllerSettings().model_dump(mode="json")


def test_cross_field_rule_is_checked_on_the_merged_settings(client):
    r = client.put("/api/controller", json={"singularity_halt_condition": 50.0})  # below the slowdown of 60
    assert r.status_code == 422 and "singularity_halt_condition" in r.json()["detail"]


def test_loop_rate_change_changes_the_loop(client, loop):
    assert client.put("/api/controller", json={"loop_rate_hz": 250.0}).status_code == 200
    client.post("/api/timing/reset")
    time.sleep(0.6)
    timing = client.get("/api/timing").json()
    assert timing["rate_hz"] == 250.0
    assert 2.0 < timing["period_ms_p50"] < 6.0  # a 4 ms grid, on a noisy machine
    assert loop.cycle.period_s == pytest.approx(0.004)


def test_path_is_traced_while_moving_and_cleared(client):
    client.delete("/api/path")
    jog = {"mode": "joint", "joint": 1, "direction": 1, "speed_deg_s": 10.0, "timeout_ms": 500}
    for _ in range(6):
        client.post("/api/jog", json=jog)
        time.sleep(0.1)
    wait_state(client, lambda s: s["mode"] != "jogging")
    path = client.get("/api/path").json()
    assert path["capacity"] >= 1000 and path["spacing_in"] > 0
    fk, tracker = path["fk"], path["tracker"]
    assert len(fk) > 20 and len(tracker) > 3
    assert all(len(p) == 4 for p in fk + tracker)
    times = [p[0] for p in fk]
    assert times == sorted(times)
    steps = [sum((a - b) ** 2 for a, b in zip(p[1:], q[1:])) ** 0.5 for p, q in zip(fk[1:], fk[:-1])]
    assert min(steps) >= path["spacing_in"] - 1e-12
    assert len(client.get("/api/path?last=5").json()["fk"]) == 5
    cleared = client.delete("/api/path")
    assert cleared.status_code == 200 and cleared.json()["fk"] == []
    assert len(client.get("/api/path").json()["fk"]) <= 1  # the arm is still: at most the point where it rests
