"""Snapshot -> StateOut JSON, rendered once per snapshot for every poller and stream."""

from __future__ import annotations

import json
import math
import time

from ..live import LiveLoop, Snapshot, TimingStats

RAD_TO_DEG = 180.0 / math.pi
TIMING_WINDOW_TICKS = 1000
TIMING_REFRESH_S = 0.25  # the timing figures in the state are recomputed at most this often


def _num(v: float | None) -> float | None:
    return v if v is not None and math.isfinite(v) else None


def _deg(values) -> list[float]:
    return [v * RAD_TO_DEG for v in values]


def timing_dict(t: TimingStats) -> dict:
    return {name: getattr(t, name) for name in TimingStats.__slots__}


def state_dict(s: Snapshot, timing: TimingStats) -> dict:
    """The StateOut document for one snapshot (plain dict: this runs for every poll)."""
    tracker = list(s.tool_tracker_in) if s.tool_tracker_in is not None else None
    return {
        "tick": s.tick, "t_s": s.t_s, "mode": s.mode,
        "status": {"code": s.status_code, "message": s.status_message},
        "fault_message": s.fault_message, "fault_kind": s.fault_kind,
        "joints_deg": _deg(s.joints_rad), "encoder_counts": list(s.encoder_counts),
        "encoders_zeroed": list(s.encoders_zeroed), "tool_fk_in": list(s.tool_fk_in),
        "tool_tracker_in": tracker,
        "tracker_age_s": s.t_s - s.tracker_t_s if s.tracker_t_s is not None else None,
        "smr_nest": s.smr_nest,
        "target_in": list(s.target_in) if s.target_in is not None else None,
        "joint_target_deg": _deg(s.joint_target_rad) if s.joint_target_rad is not None else None,
        "error_in": _num(s.error_in), "velocity_deg_s": _deg(s.velocity_rad_s),
        "condition_number": _num(s.condition), "jog_remaining_s": s.jog_remaining_s,
        "controller": s.settings.model_dump(mode="json"), "timing": timing_dict(timing),
    }


class StateRenderer:
    """JSON bytes of the latest snapshot, rendered once per snapshot however many clients poll.

    Shared by GET /api/state and the WebSocket stream; races between readers only cost a
    duplicate render.
    """

    def __init__(self, loop: LiveLoop):
        self.loop = loop
        self._snapshot: Snapshot | None = None
        self._bytes = b""
        self._timing: TimingStats | None = None
        self._timing_at = -math.inf

    def timing(self) -> TimingStats:
        now = time.monotonic()
        if self._timing is None or now - self._timing_at > TIMING_REFRESH_S:
            self._timing = self.loop.timing(last=TIMING_WINDOW_TICKS)
            self._timing_at = now
        return self._timing

    def render(self) -> bytes:
        snap = self.loop.snapshot
        if snap is self._snapshot:
            return self._bytes
        data = json.dumps(state_dict(snap, self.timing()), allow_nan=False, separators=(",", ":")).encode()
        self._snapshot, self._bytes = snap, data
        return data
