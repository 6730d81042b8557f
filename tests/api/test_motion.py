"""Moves, joint moves, hold-to-run jogs, stop, e-stop latching, reset, encoder zeroing, faults."""

from __future__ import annotations

import math
import time

import pytest

from .helpers import wait_state

FAST = {"gain": 0.05, "joint_velocity_limits_deg_s": [30.0, 30.0, 30.0, 30.0]}


def zero(client):
    r = client.post("/api/encoders/zero")
    assert r.status_code == 200, r.text
    return r.json()


def test_cartesian_move_is_refused_until_every_encoder_is_zeroed(client):
    r = client.post("/api/move", json={"target_in": [15.0, 5.0, 2.46]})
    assert r.status_code == 409
    assert r.json()["field"] == "target_in" and "zeroed" in r.json()["detail"]
    body = client.post("/api/encoders/zero", json={"joints": [1, 2, 3]}).json()
    assert body["encoders_zeroed"] == [True, True, True, False]
    r = client.post("/api/move", json={"target_in": [15.0, 5.0, 2.46]})
    assert r.status_code == 409 and "[4]" in r.json()["detail"]
    r = client.post("/api/jog", json={"mode": "cartesian", "axis": "x", "direction": 1, "speed_in_s": 0.5})
    assert r.status_code == 409
    assert client.get("/api/state").json()["mode"] == "idle"


def test_zeroing_with_an_empty_body_or_list_zeroes_all(client):
    assert client.post("/api/encoders/zero", json={"joints": []}).json()["encoders_zeroed"] == [True] * 4
    body = zero(client)
    assert body["encoders_zeroed"] == [True] * 4
    state = client.get("/api/state").json()
    assert state["encoders_zeroed"] == [True] * 4
    assert all(abs(c) < 50 for c in state["encoder_counts"])  # zero, give or take the drives' hold jitter


def test_joint_move_then_cartesian_move_followed_to_the_target(client):
    zero(client)
    assert client.put("/api/controller", json=FAST).status_code == 200
    r = client.post("/api/joints", json={"joints_deg": [10.0, 25.0, 25.0, 0.0]})
    assert r.status_code == 200 and r.json()["mode"] == "joint_moving"
    state = wait_state(client, lambda s: s["status"]["code"] == "joint_target_reached", timeout_s=15)
    assert max(abs(a - b) for a, b in zip(state["joints_deg"], [10.0, 25.0, 25.0, 0.0])) < 0.01
    start = state["tool_fk_in"]
    target = [start[0] - 0.8, start[1] + 0.6, start[2] - 0.3]
    r = client.post("/api/move", json={"target_in": target})
    assert r.status_code == 200 and r.json()["mode"] == "moving"
    state = client.get("/api/state").json()
    assert state["target_in"] == pytest.approx(target)
    seen_error = []
    state = wait_state(client, lambda s: seen_error.append(s["error_in"]) or s["status"]["code"] == "target_reached",
                       timeout_s=15)
    assert math.dist(state["tool_fk_in"], target) <= 0.001 + 1e-9
    assert state["error_in"] <= 0.001
    errors = [e for e in seen_error if e is not None]
    assert errors[0] > 0.5 and errors[-1] < errors[0]


def test_unreachable_target_is_refused_naming_the_field(client):
    zero(client)
    r = client.post("/api/move", json={"target_in": [40.0, 0.0, 2.46]})
    assert r.status_code == 422 and r.json()["field"] == "target_in" and "reach" in r.json()["detail"]
    r = client.post("/api/move", json={"target_in": [10.0, 0.0, 9.0]})
    assert r.status_code == 422 and "vertical range" in r.json()["detail"]
    assert client.get("/api/state").json()["target_in"] is None


def test_joint_target_outside_the_limits_is_refused(client):
    r = client.post("/api/joints", json={"joints_deg": [0.0, 0.0, 0.0, 85.0]})
    assert r.status_code == 422
    assert r.json()["field"] == "joints_deg[3]" and "joint 4" in r.json()["detail"]


def test_hold_to_run_jog_stops_by_itself_when_renewals_stop(client):
    jog = {"mode": "joint", "joint": 1, "direction": 1, "speed_deg_s": 5.0}
    r = client.post("/api/jog", json=jog)
    assert r.status_code == 200 and r.json()["mode"] == "jogging"
    state = client.get("/api/state").json()
    assert state["mode"] == "jogging" and 0.0 < state["jog_remaining_s"] <= 0.25
    stopped = wait_state(client, lambda s: s["mode"] != "jogging", timeout_s=3.0, poll_s=0.02)
    assert stopped["mode"] in ("stopping", "idle")
    assert stopped["velocity_deg_s"] == [0.0, 0.0, 0.0, 0.0]
    q1 = stopped["joints_deg"][0]
    time.sleep(0.4)
    q2 = client.get("/api/state").json()["joints_deg"][0]
    assert abs(q2 - q1) < stopping_distance_deg(1, 5.0)  # the drives' deceleration only, then the hold


def stopping_distance_deg(joint: int, speed_deg_s: float) -> float:
    """How far a drive runs on after its command drops to zero: the acceleration-limited ramp
    (v^2 / 2a) plus the velocity loop's lag (2 zeta / wn seconds at the ramp's end), plus a
    few counts of hold jitter; from the lab arm's own drive model."""
    from sim.arm import ArmConfig

    cfg = ArmConfig.lab(0)
    tuning = cfg.drives[joint - 1]
    accel_deg_s2 = math.degrees(cfg.true.accel_limit_rad_s2[joint - 1]) / tuning.acceleration_gain_bound
    lag_s = 2.0 * tuning.damping / (2.0 * math.pi * tuning.bandwidth_hz)
    return speed_deg_s ** 2 / (2.0 * accel_deg_s2) + speed_deg_s * lag_s + 0.02


def test_renewed_jog_keeps_moving(client):
    jog = {"mode": "joint", "joint": 1, "direction": -1, "speed_deg_s": 5.0, "timeout_ms": 500}
    q0 = client.get("/api/state").json()["joints_deg"][0]
    end = time.monotonic() + 1.2
    while time.monotonic() < end:
        assert client.post("/api/jog", json=jog).json()["mode"] == "jogging"
        time.sleep(0.1)
    q1 = client.get("/api/state").json()["joints_deg"][0]
    assert q0 - q1 > 3.0  # more than one timeout's worth (2.5 deg) of motion, in the right direction


def test_cartesian_jog_moves_the_tip_along_the_axis(client):
    zero(client)
    client.post("/api/joints", json={"joints_deg": [0.0, 20.0, 20.0, 0.0]})
    client.put("/api/controller", json=FAST)
    wait_state(client, lambda s: s["status"]["code"] == "joint_target_reached", timeout_s=15)
    p0 = client.get("/api/state").json()["tool_fk_in"]
    jog = {"mode": "cartesian", "axis": "z", "direction": 1, "speed_in_s": 0.5, "timeout_ms": 500}
    end = time.monotonic() + 0.8
    seen = []
    while time.monotonic() < end:
        assert client.post("/api/jog", json=jog).status_code == 200
        state = client.get("/api/state").json()
        seen.append((state["tick"], state["status"]["code"], [round(v, 4) for v in state["tool_fk_in"]]))
        time.sleep(0.1)
    p1 = wait_state(client, lambda s: s["mode"] != "jogging", timeout_s=3)["tool_fk_in"]
    assert p1[2] - p0[2] > 0.2, seen
    assert abs(p1[0] - p0[0]) < 0.05 and abs(p1[1] - p0[1]) < 0.05, (p0, p1, seen)


def test_estop_latches_and_a_reset_does_not_resume_the_old_goal(client):
    zero(client)
    client.put("/api/controller", json=FAST)
    client.post("/api/joints", json={"joints_deg": [40.0, 0.0, 0.0, 0.0]})
    wait_state(client, lambda s: s["joints_deg"][0] > 2.0)
    r = client.post("/api/estop")
    assert r.status_code == 200
    body = r.json()
    assert body["mode"] == "estopped" and body["ticks_after_request"] >= 1
    state = client.get("/api/state").json()
    assert state["mode"] == "estopped" and state["status"]["code"] == "estopped"
    assert state["velocity_deg_s"] == [0.0] * 4 and state["joint_target_deg"] is None
    for path, payload in (("/api/joints", {"joints_deg": [0, 0, 0, 0]}),
                          ("/api/move", {"target_in": [15.0, 5.0, 2.46]}),
                          ("/api/jog", {"mode": "joint", "joint": 2, "direction": 1, "speed_deg_s": 1})):
        r = client.post(path, json=payload)
        assert r.status_code == 409 and "reset" in r.json()["detail"], (path, r.text)
    time.sleep(0.3)
    assert client.get("/api/state").json()["mode"] == "estopped"  # still latched
    assert client.post("/api/stop").status_code == 200  # a stop is always accepted
    assert client.get("/api/state").json()["mode"] == "estopped"
    assert client.post("/api/reset").json()["mode"] == "idle"
    q_after_reset = client.get("/api/state").json()["joints_deg"][0]
    time.sleep(0.5)
    state = client.get("/api/state").json()
    assert state["mode"] == "idle" and state["joint_target_deg"] is None
    assert abs(state["joints_deg"][0] - q_after_reset) < 0.5  # no stale goal resuming at speed


def test_stop_drops_the_target(client):
    zero(client)
    client.post("/api/joints", json={"joints_deg": [0.0, 30.0, 30.0, 0.0]})
    wait_state(client, lambda s: s["joints_deg"][1] > 1.0)
    r = client.post("/api/stop")
    assert r.status_code == 200 and r.json()["mode"] == "stopping"
    state = client.get("/api/state").json()
    assert state["joint_target_deg"] is None and state["target_in"] is None
    assert state["velocity_deg_s"] == [0.0] * 4


def test_zeroing_is_refused_while_moving(client):
    client.post("/api/joints", json={"joints_deg": [0.0, 30.0, 0.0, 0.0]})
    r = client.post("/api/encoders/zero")
    assert r.status_code == 409 and r.json()["field"] == "joints"


def test_a_fault_inside_a_tick_stops_the_arm_and_the_loop_keeps_running(client, loop):
    client.post("/api/joints", json={"joints_deg": [0.0, 30.0, 0.0, 0.0]})
    loop.call(lambda c: setattr(c, "injected_fault", "exception")).result(timeout=2)
    state = wait_state(client, lambda s: s["mode"] == "fault")
    assert state["status"]["code"] == "fault" and "injected fault" in state["fault_message"]
    assert state["velocity_deg_s"] == [0.0] * 4 and state["joint_target_deg"] is None
    later = wait_state(client, lambda s: s["tick"] > state["tick"] + 10)
    assert later["mode"] == "fault" and client.get("/healthz").json()["loop_running"] is True
    r = client.post("/api/joints", json={"joints_deg": [0.0, 0.0, 0.0, 0.0]})
    assert r.status_code == 409 and "fault" in r.json()["detail"]
    assert client.post("/api/reset").json()["mode"] == "idle"


def test_an_exception_outside_the_control_law_is_a_fault_too(client, loop):
    lab = loop.lab
    real_step = lab.step
    calls = []

    def failing_step(dt):
        if not calls:
            calls.append(dt)
            raise RuntimeError("simulated drive bus error")
        return real_step(dt)

    lab.step = failing_step
    state = wait_state(client, lambda s: s["mode"] == "fault")
    assert "simulated drive bus error" in state["fault_message"]
    assert loop.lab.arm._command == [0.0, 0.0, 0.0, 0.0]
    assert wait_state(client, lambda s: s["tick"] > state["tick"] + 5)["mode"] == "fault"
