"""Load (issue 7, item 5): 50 concurrent clients on the API for 60 s against a real `wingbox serve`,
one of them jogging the arm; no errors, and the control loop's lateness p99 within 1.5x that of a
bare loop measured side by side (issue 3's target). The same script by hand:

    python3 -m app.loadtest --clients 50 --duration 60
"""

from __future__ import annotations

import pytest

from app.loadtest import LATENESS_RATIO_TARGET, run_load

CLIENTS = 50
DURATION_S = 60.0
RATE_HZ = 5.0


def test_fifty_clients_for_sixty_seconds_get_no_errors_and_the_loop_keeps_time():
    f = run_load(clients=CLIENTS, rate_hz=RATE_HZ, duration_s=DURATION_S)
    print(f"\nload: {f['clients']} clients for {f['duration_s']:g} s: {f['requests']} requests "
          f"({f['requests_per_s']:.0f}/s), {f['errors']} errors; latency p50 {f['latency_ms_p50']:.1f} ms, "
          f"p99 {f['latency_ms_p99']:.1f} ms; loop lateness p99 {f['loop_lateness_ms_p99']:.2f} ms vs bare "
          f"{f['bare_lateness_ms_p99']:.2f} ms: ratio {f['lateness_p99_ratio']:.2f} (target <= "
          f"{LATENESS_RATIO_TARGET:g}); loop CPU p99 {f['loop_cpu_ms_p99']:.2f} ms per 10 ms tick")
    assert f["errors"] == 0, f["error_samples"]
    planned = (CLIENTS - 1) * RATE_HZ * DURATION_S
    assert f["requests"] >= 0.8 * planned, f  # the load really was offered
    assert f["loop_alive_after"]
    assert f["lateness_p99_ratio"] <= LATENESS_RATIO_TARGET, f


def test_the_load_script_refuses_other_hosts_and_unbounded_runs():
    with pytest.raises(ValueError, match="127.0.0.1"):
        run_load(url="http://192.0.2.10:8000", duration_s=1)
    with pytest.raises(ValueError, match="bounded"):
        run_load(url="http://127.0.0.1:8000", duration_s=3600)
