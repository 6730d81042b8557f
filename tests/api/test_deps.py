"""run_on_loop: a command the loop does not take in time is cancelled, never applied late (503)."""

from __future__ import annotations

import asyncio

import pytest
from fastapi import HTTPException

from app.api.deps import run_on_loop
from app.cycle import ControlCycle
from app.live import LiveLoop
from sim.lab import SimulatedLab


def test_a_command_not_taken_in_time_is_503_and_never_applied():
    loop = LiveLoop(ControlCycle(SimulatedLab(seed=1)))  # not started: nothing takes commands
    applied = []
    with pytest.raises(HTTPException) as info:
        asyncio.run(run_on_loop(loop, lambda c: applied.append("late"), timeout_s=0.05))
    assert info.value.status_code == 503 and "not applied" in info.value.detail
    loop.start()
    try:
        assert asyncio.run(run_on_loop(loop, lambda c: c.mode)) == "idle"
    finally:
        loop.stop()
    assert applied == []


def test_exceptions_reach_the_caller():
    loop = LiveLoop(ControlCycle(SimulatedLab(seed=1)))
    loop.start()
    try:
        with pytest.raises(ZeroDivisionError):
            asyncio.run(run_on_loop(loop, lambda c: 1 / 0))
    finally:
        loop.stop()
