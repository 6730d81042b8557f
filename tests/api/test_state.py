"""GET /healthz, /api/state, /api/config, /api/timing, the console page and the OpenAPI document."""

from __future__ import annotations

import math

from app.api.models import StateOut, TimingOut
from app.controller import ControllerSettings

from .helpers import wait_state


def test_healthz_reports_a_running_loop(client):
    body = client.get("/healthz").json()
    assert body["status"] == "ok" and body["loop_running"] is True
    assert body["mode"] == "idle"


def test_state_matches_its_documented_model_and_advances(client):
    first = client.get("/api/state")
    assert first.status_code == 200 and first.headers["content-type"] == "application/json"
    state = StateOut.model_validate(first.json())
    later = wait_state(client, lambda s: s["tick"] > state.tick + 5)
    assert later["t_s"] > state.t_s
    assert len(state.joints_deg) == 4 and len(state.encoder_counts) == 4
    assert all(isinstance(c, int) for c in state.encoder_counts)
    assert state.encoders_zeroed == [False] * 4
    assert state.status.code == "idle" and state.status.message
    assert ControllerSettings.model_validate(state.controller.model_dump()) == ControllerSettings()
    assert state.target_in is None and state.error_in is None
    assert state.smr_nest == "tip"


def test_state_fk_is_the_kinematics_of_the_reported_joint_angles(client, loop):
    from sim.kinematics import DEG, tip_position

    state = client.get("/api/state").json()
    q = [v * DEG for v in state["joints_deg"]]
    fk = tip_position(loop.snapshot.params, q)
    assert max(abs(a - b) for a, b in zip(fk, state["tool_fk_in"])) < 1e-12


def test_state_carries_the_tracker_reading_of_the_tip(client):
    state = wait_state(client, lambda s: s["tool_tracker_in"] is not None)
    # the tracker sees the true tip; FK of un-zeroed encoders differs by the power-on offset
    distance = math.dist(state["tool_tracker_in"], state["tool_fk_in"])
    assert distance < 2.0
    assert 0.0 <= state["tracker_age_s"] < 1.0


def test_state_timing_figures(client):
    state = wait_state(client, lambda s: s["timing"]["samples"] >= 20)
    timing = TimingOut.model_validate(state["timing"])
    assert timing.rate_hz == 100.0
    assert 5.0 < timing.period_ms_p50 < 20.0  # a 10 ms grid, on a noisy machine
    assert timing.compute_ms_p50 > 0.0


def test_timing_endpoint_and_reset(client):
    wait_state(client, lambda s: s["tick"] > 30)
    before = client.get("/api/timing").json()
    assert before["samples"] > 30
    after = client.post("/api/timing/reset").json()
    assert after["samples"] < before["samples"]


def test_config_gives_the_viewer_port(client):
    body = client.get("/api/config").json()
    assert body["viewer_port"] is None  # the fixture runs without the viewer
    assert body["loop_rate_hz"] == 100.0 and body["seed"] == 3
    assert body["units"]["length"] == "inch"


def test_console_page_and_static_files(client):
    from app.server import static_dir

    index = static_dir() / "index.html"
    page = client.get("/")
    if index.exists():
        assert page.status_code == 200 and page.text == index.read_text()
    else:
        assert page.status_code == 404 and "console" in page.json()["detail"]
    files = [p for p in static_dir().rglob("*") if p.is_file()]
    if files:
        rel = files[0].relative_to(static_dir()).as_posix()
        assert client.get(f"/static/{rel}").content == files[0].read_bytes()
    assert client.get("/static/no-such-file.js").status_code == 404


def test_unknown_route_gets_the_error_schema(client):
    r = client.get("/api/nope")
    assert r.status_code == 404
    assert set(r.json()) == {"detail", "field", "errors"}
    r = client.delete("/api/state")
    assert r.status_code == 405 and set(r.json()) == {"detail", "field", "errors"}


def test_openapi_documents_one_error_schema_on_every_route(client):
    doc = client.get("/openapi.json").json()
    assert "HTTPValidationError" not in doc["components"]["schemas"]
    assert "ErrorResponse" in doc["components"]["schemas"]
    routes = 0
    for path, methods in doc["paths"].items():
        for method, op in methods.items():
            routes += 1
            for code in ("404", "409", "413", "422", "500", "503"):
                ref = op["responses"][code]["content"]["application/json"]["schema"]["$ref"]
                assert ref.endswith("/ErrorResponse"), (path, method, code)
    assert routes >= 16
    assert client.get("/docs").status_code == 200
