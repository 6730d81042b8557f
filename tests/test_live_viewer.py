"""The viser view follows the loop's snapshots: arm from joint_origins, tip, target, bounded paths."""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.cycle import ControlCycle
from app.live import LiveLoop
from app.viewer import VIEW_PATH_POINTS, ArmViewer, polyline_segments
from sim.kinematics import joint_origins
from sim.lab import SimulatedLab


def wait_for(predicate, timeout_s=5.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.02)
    return False


@pytest.fixture
def viewed():
    loop = LiveLoop(ControlCycle(SimulatedLab(seed=5)))
    loop.start()
    viewer = ArmViewer(loop, host="127.0.0.1", port=0)
    viewer.start()
    try:
        yield loop, viewer
    finally:
        viewer.stop()
        loop.stop()


def test_polyline_segments_join_neighbours():
    pts = np.arange(12.0).reshape(4, 3)
    seg = polyline_segments(pts)
    assert seg.shape == (3, 2, 3)
    assert np.array_equal(seg[:, 0], pts[:-1]) and np.array_equal(seg[:, 1], pts[1:])
    assert polyline_segments(np.zeros((0, 3))).shape == (1, 2, 3)


def test_the_scene_follows_the_arm(viewed):
    loop, viewer = viewed
    assert viewer.port and viewer.port > 0 and viewer.host == "127.0.0.1"
    loop.run(lambda c: c.jog_joint((0.0, 0.15, 0.0, 0.0), 0.8))
    time.sleep(1.0)
    snap = loop.snapshot

    def drawn_at_snapshot():
        s = loop.snapshot
        pts = joint_origins(s.params, s.joints_rad)
        return np.allclose(viewer.tip.position, pts[5], atol=1e-3) and np.allclose(
            viewer.links.points[:, 0], pts[:-1], atol=1e-3)

    assert wait_for(drawn_at_snapshot)
    assert snap.joints_rad[1] > 0.05  # it really moved, so the check above is not of the start pose
    for j, handle in enumerate(viewer.joints, start=1):
        assert np.allclose(handle.position, joint_origins(loop.snapshot.params, loop.snapshot.joints_rad)[j],
                           atol=1e-2)
    assert wait_for(lambda: viewer.fk_path.visible and viewer.tracker_path.visible)
    assert len(viewer.fk_path.points) <= VIEW_PATH_POINTS
    assert viewer.target.visible is False
    assert viewer.frames_sent > 5


def test_the_target_is_shown_while_there_is_one(viewed):
    loop, viewer = viewed
    loop.run(lambda c: c.zero_encoders())
    target = (14.0, 5.0, 2.46)
    loop.run(lambda c: c.move_to(target))
    assert wait_for(lambda: viewer.target.visible and np.allclose(viewer.target.position, target))
    loop.run(lambda c: c.stop())
    assert wait_for(lambda: not viewer.target.visible)


def test_the_view_never_commands_the_arm(viewed):
    loop, viewer = viewed
    tick = loop.snapshot.tick
    loop.wait_until(lambda s: s.tick > tick + 30, timeout_s=5)
    assert loop.snapshot.mode == "idle" and loop.command_errors == 0
    assert loop.lab.arm._command == [0.0, 0.0, 0.0, 0.0]
