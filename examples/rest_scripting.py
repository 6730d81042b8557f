"""Drive the arm over REST the way a lab script would: zero, move to points, measure.

Run against a console started with `wingbox serve`:

    WINGBOX_TOKEN=<token> python examples/rest_scripting.py --url http://127.0.0.1:8000

The operator token (printed in the console URL at start, `?token=...`, or the WINGBOX_TOKEN the
server was started with) comes from WINGBOX_TOKEN or --token and is sent as
`Authorization: Bearer <token>`; a console started with --no-auth needs none.

It zeroes the encoders at the present pose, sets a faster gain, then for each point: commands
a Cartesian move, waits until the controller reports the target reached (and has held it for
a moment), averages a few laser-tracker readings of the tool tip and prints how far the tip
really is from the target. Only httpx is needed.

The encoders are zeroed wherever the arm powered on (a few degrees from the true kinematic
zero), so the tracker error shows that offset; POST /api/encoders/initialize (thesis 3.2.3)
is what removes it.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import httpx

POINTS_IN = [(16.0, 4.0, 2.46), (14.0, 6.0, 1.5), (12.5, 2.0, 3.2)]


def check(response: httpx.Response) -> dict:
    """The JSON body, or exit with the API's error message (every error names its field)."""
    if response.is_error:
        body = response.json()
        sys.exit(f"{response.request.method} {response.request.url.path}: {response.status_code} {body['detail']}")
    return response.json()


def wait_settled(api: httpx.Client, timeout_s: float, hold_s: float = 0.3) -> dict:
    """Poll the state until the target has been reached and held for hold_s."""
    end = time.monotonic() + timeout_s
    held_since = None
    while time.monotonic() < end:
        state = check(api.get("/api/state"))
        if state["mode"] in ("estopped", "fault"):
            sys.exit(f"the arm stopped: {state['status']['message']}")
        if state["status"]["code"] == "target_reached":
            held_since = held_since or time.monotonic()
            if time.monotonic() - held_since >= hold_s:
                return state
        else:
            held_since = None
        time.sleep(0.05)
    sys.exit(f"the target was not reached within {timeout_s} s (last error {state['error_in']} in)")


def tracker_mean(api: httpx.Client, samples: int) -> tuple[float, float, float] | None:
    """Mean of `samples` distinct tracker readings of the tip (None if the SMR is not there)."""
    points, last_age_tick = [], None
    end = time.monotonic() + 10.0
    while len(points) < samples and time.monotonic() < end:
        state = check(api.get("/api/state"))
        if state["tool_tracker_in"] is None:
            return None
        stamp = state["t_s"] - state["tracker_age_s"]
        if stamp != last_age_tick:
            points.append(state["tool_tracker_in"])
            last_age_tick = stamp
        time.sleep(0.03)
    return tuple(sum(p[i] for p in points) / len(points) for i in range(3))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000", help="the console's address")
    parser.add_argument("--gain", type=float, default=0.05, help="controller gain k for the run")
    parser.add_argument("--speed-limit", type=float, default=20.0, help="joint velocity limit, deg/s")
    parser.add_argument("--samples", type=int, default=5, help="tracker readings averaged per point")
    parser.add_argument("--timeout", type=float, default=30.0, help="seconds allowed per point")
    parser.add_argument("--token", default=os.environ.get("WINGBOX_TOKEN"),
                        help="operator token (default: WINGBOX_TOKEN)")
    args = parser.parse_args(argv)

    headers = {"Authorization": f"Bearer {args.token}"} if args.token else {}
    with httpx.Client(base_url=args.url, timeout=5.0, headers=headers) as api:
        check(api.get("/healthz"))
        check(api.post("/api/encoders/zero", json={"joints": [1, 2, 3, 4]}))
        check(api.put("/api/controller", json={"gain": args.gain,
                                               "joint_velocity_limits_deg_s": [args.speed_limit] * 4}))
        print(f"{'target x, y, z (in)':>26}  {'FK error':>10}  {'tracker error':>13}  {'settle (s)':>10}")
        for target in POINTS_IN:
            started = time.monotonic()
            check(api.post("/api/move", json={"target_in": list(target)}))
            state = wait_settled(api, args.timeout)
            settle_s = time.monotonic() - started
            measured = tracker_mean(api, args.samples)
            tracker_error = math.dist(measured, target) if measured is not None else math.nan
            print(f"{target[0]:8.3f} {target[1]:8.3f} {target[2]:8.3f}  {state['error_in']:10.6f}  "
                  f"{tracker_error:13.6f}  {settle_s:10.2f}")
        check(api.post("/api/stop"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
