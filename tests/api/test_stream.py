"""WS /api/stream: states at the client's rate; a jog held over the socket stops when it closes."""

from __future__ import annotations

import json
import time

import pytest
from starlette.websockets import WebSocketDisconnect

from app.api.models import StateOut

from .helpers import wait_state


def receive_state(ws):
    while True:
        msg = json.loads(ws.receive_text())
        if "type" not in msg:
            return msg


def test_stream_sends_states_at_the_requested_rate(client):
    with client.websocket_connect("/api/stream?hz=20") as ws:
        first = StateOut.model_validate(receive_state(ws))
        t0 = time.monotonic()
        ticks = [first.tick]
        for _ in range(10):
            ticks.append(receive_state(ws)["tick"])
        elapsed = time.monotonic() - t0
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks)
    assert 0.25 < elapsed < 3.0  # 10 states at 20 Hz: 0.5 s, on a noisy machine


@pytest.mark.parametrize("hz", ["0", "500", "abc"])
def test_stream_refuses_a_bad_rate(client, hz):
    with pytest.raises(WebSocketDisconnect):
        with client.websocket_connect(f"/api/stream?hz={hz}") as ws:
            ws.receive_text()


def test_jog_over_the_socket_stops_when_the_socket_closes(client):
    jog = {"type": "jog", "mode": "joint", "joint": 2, "direction": 1, "speed_deg_s": 5.0, "timeout_ms": 2000}
    with client.websocket_connect("/api/stream?hz=10") as ws:
        ws.send_text(json.dumps(jog))
        while True:
            msg = json.loads(ws.receive_text())
            if msg.get("type") == "ack":
                break
        assert msg["mode"] == "jogging"
        assert client.get("/api/state").json()["mode"] == "jogging"
    closed_at = time.monotonic()
    state = wait_state(client, lambda s: s["mode"] != "jogging", timeout_s=2.0, poll_s=0.01)
    assert time.monotonic() - closed_at < 1.0  # well before the 2 s hold-to-run timeout
    assert state["velocity_deg_s"] == [0.0] * 4


def test_socket_messages_are_validated_like_the_rest_api(client):
    with client.websocket_connect("/api/stream?hz=5") as ws:
        for text, field in (('{"type": "jog", "mode": "joint", "joint": 9, "direction": 1, "speed_deg_s": 1}', "joint"),
                            ('{"type": "jog", "mode": "joint", "joint": 1, "direction": 1, "speed_deg_s": NaN}',
                             "speed_deg_s"),
                            ('{"type": "dance"}', "type"), ("not json", "message")):
            ws.send_text(text)
            while True:
                msg = json.loads(ws.receive_text())
                if msg.get("type") == "error":
                    break
            assert msg["field"] == field and msg["detail"] and msg["status"] == 422, msg
        ws.send_text('{"type": "jog", "mode": "cartesian", "axis": "x", "direction": 1, "speed_in_s": 0.5}')
        while True:
            msg = json.loads(ws.receive_text())
            if msg.get("type") == "error":
                break
        assert msg["status"] == 409 and "zeroed" in msg["detail"]  # as POST /api/jog would answer
        ws.send_text('{"type": "stop"}')
        while True:
            msg = json.loads(ws.receive_text())
            if msg.get("type") == "ack":
                break
    assert client.get("/api/state").json()["mode"] in ("stopping", "idle")
