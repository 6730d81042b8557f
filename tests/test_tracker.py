"""The simulated laser tracker: Table 3.1 noise, N-point and distance-triggered sampling, nests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.arm import ArmConfig
from sim.errors import InvalidInput
from sim.lab import SimulatedLab
from sim.tracker import BASE_NESTS, TABLE_3_1_STD_IN, LaserTracker


def test_noise_std_matches_table_3_1_within_sampling_error():
    n = 20_000
    tracker = LaserTracker(seed=11)
    point = (12.0, -3.0, 2.46)
    pts = tracker.measure(point, n)
    assert pts.shape == (n, 3)
    std = pts.std(axis=0, ddof=1)
    # The sample std of n normal points has a relative standard error of 1 / sqrt(2 (n - 1)):
    # 0.5 % here; allow 4 of them.
    rel = 4.0 / math.sqrt(2 * (n - 1))
    assert np.all(np.abs(std / np.array(TABLE_3_1_STD_IN) - 1) < rel), std
    # Unbiased: the mean is within 4 standard errors of the true point.
    assert np.all(np.abs(pts.mean(axis=0) - point) < 4 * np.array(TABLE_3_1_STD_IN) / math.sqrt(n))


def test_1000_points_on_a_fixed_nest_as_in_3_3_1():
    lab = SimulatedLab(seed=2)
    lab.place_smr("base3")
    pts = lab.measure(1000)
    assert np.allclose(pts.mean(axis=0), BASE_NESTS["base3"], atol=2e-5)
    assert np.all(pts.std(axis=0) / np.array(TABLE_3_1_STD_IN) > 0.85)
    assert np.all(pts.std(axis=0) / np.array(TABLE_3_1_STD_IN) < 1.15)


def test_a_noiseless_tracker_reports_the_true_point():
    tracker = LaserTracker((0.0, 0.0, 0.0))
    assert np.array_equal(tracker.measure((1.0, 2.0, 3.0), 3), np.tile((1.0, 2.0, 3.0), (3, 1)))


def test_same_seed_same_noise():
    a = LaserTracker(seed=5).measure((0, 0, 0), 10)
    b = LaserTracker(seed=5).measure((0, 0, 0), 10)
    c = LaserTracker(seed=6).measure((0, 0, 0), 10)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.parametrize("kwargs, match", [
    ({"noise_std_in": (1e-5, -1e-5, 1e-5)}, "noise_std_in: standard deviations must not be negative"),
    ({"noise_std_in": (1e-5, math.nan, 1e-5)}, r"noise_std_in\[1\]: must be finite"),
    ({"noise_std_in": (1e-5, 1e-5)}, "noise_std_in: expected 3 numbers, got 2"),
])
def test_bad_tracker_settings_are_refused(kwargs, match):
    with pytest.raises(InvalidInput, match=match):
        LaserTracker(**kwargs)


def test_bad_sampling_requests_are_refused():
    tracker = LaserTracker()
    for n in (0, -1, 2.5, True):
        with pytest.raises(InvalidInput, match="n: must be a positive whole number"):
            tracker.measure((0, 0, 0), n)
    for spacing in (0.0, -0.01, math.nan, math.inf):
        with pytest.raises(InvalidInput, match="spacing_in"):
            tracker.start_distance_trigger((0, 0, 0), spacing)


def test_distance_trigger_on_a_straight_segment_emits_exact_spacing():
    tracker = LaserTracker((0.0, 0.0, 0.0))
    tracker.start_distance_trigger((0.0, 0.0, 0.0), 0.01)
    tracker.observe(0.0, (0.0, 0.0, 0.0), 1.0, (0.0355, 0.0, 0.0))
    pts = tracker.drain()
    assert [round(p[1], 12) for p in pts] == [0.01, 0.02, 0.03]
    assert [p[0] for p in pts] == pytest.approx([0.01 / 0.0355, 0.02 / 0.0355, 0.03 / 0.0355])
    # The next segment continues from the last reported point, not from the segment's start.
    tracker.observe(1.0, (0.0355, 0.0, 0.0), 2.0, (0.0455, 0.0, 0.0))
    assert [round(p[1], 12) for p in tracker.drain()] == [0.04]
    assert tracker.stop_distance_trigger() == []
    tracker.observe(2.0, (0.0455, 0.0, 0.0), 3.0, (1.0, 0.0, 0.0))  # stopped: nothing more
    assert tracker.drain() == []


def test_distance_trigger_on_the_moving_arm_every_001_in_with_increasing_timestamps():
    lab = SimulatedLab(ArmConfig.ideal_arm())  # noiseless tracker and arm: exact spacing
    lab.start_distance_trigger(0.01)
    lab.arm.write_velocity((0.02, -0.03, 0.05, 0.02))
    for _ in range(300):
        lab.step(0.01)
    pts = np.array(lab.tracker.drain())
    assert len(pts) > 100
    t, xyz = pts[:, 0], pts[:, 1:]
    assert np.all(np.diff(t) > 0)
    assert 0 < t[0] and t[-1] <= lab.time_s
    gaps = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    assert np.allclose(gaps, 0.01, atol=1e-9)


def test_distance_trigger_with_tracker_noise_keeps_the_spacing_to_the_noise():
    lab = SimulatedLab(seed=3)
    lab.start_distance_trigger(0.01)
    lab.arm.write_velocity((0.02, -0.03, 0.05, 0.02))
    for _ in range(150):
        lab.step(0.01)
    pts = np.array(lab.tracker.drain())
    gaps = np.linalg.norm(np.diff(pts[:, 1:], axis=0), axis=1)
    assert np.all(np.diff(pts[:, 0]) > 0)
    assert abs(gaps.mean() - 0.01) < 2e-5 and gaps.std() < 3 * max(TABLE_3_1_STD_IN)


def test_a_still_arm_triggers_nothing():
    lab = SimulatedLab(ArmConfig.ideal_arm())
    lab.start_distance_trigger(0.01)
    for _ in range(100):
        lab.step(0.01)
    assert lab.tracker.drain() == []


def test_smr_nests_on_links_tip_and_base():
    lab = SimulatedLab(ArmConfig.ideal_arm())
    for nest in ("tip", "link1", "link2", "link3"):
        lab.place_smr(nest)
        assert np.allclose(lab.measure(1)[0], lab.arm.true_point(nest))
    lab.place_smr("base1")
    assert np.allclose(lab.measure(1)[0], BASE_NESTS["base1"])
    with pytest.raises(InvalidInput, match="nest: unknown nest 'elbow'"):
        lab.place_smr("elbow")
