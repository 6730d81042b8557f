"""The four measurement sequences on fresh simulated labs, against the thesis's magnitudes."""

import numpy as np
import pytest

from app.sequences.base import execute
from app.sequences.registry import get_sequence, parse_params
from app.sequences.servo_steady_state import TABLE_3_2_STD_IN
from app.sequences.station import OfflineStation
from sim.tracker import TABLE_3_1_STD_IN


def run(name, seed=0, **params):
    station = OfflineStation(seed=seed)
    steps = []
    result = execute(get_sequence(name), station, parse_params(name, params), lambda f, s: steps.append((f, s)))
    fractions = [f for f, _ in steps]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    return result, station, steps


@pytest.mark.parametrize("seed", [0, 1, 4])
def test_encoder_initialization_finds_the_true_zero(seed):
    result, station, steps = run("encoder_initialization", seed=seed)
    s = result.summary
    assert s["zeroed"] == [True] * 4
    assert all(d <= 0.001 for d in s["final_distance_in"])
    # The truth the routine cannot see: every link is now at its kinematic zero, within a few
    # counts (it started a few degrees away, as the simulated arm powers on).
    start = station.lab.arm.config.power_on_pose_rad
    assert max(abs(a) for a in start) > 0.5 * np.pi / 180
    assert max(abs(a) for a in station.lab.arm.link_angles_rad) < 3e-4
    assert station.state().counts == pytest.approx((0, 0, 0, 0), abs=12)
    # and it tells the operator what it does, joint by joint
    words = " ".join(step for _, step in steps)
    for j in (1, 2, 3, 4):
        assert f"joint {j}" in words
    assert np.allclose(s["power_on_offset_deg"], np.array(start) / np.pi * 180, atol=0.02)


def test_tracker_noise_matches_table_3_1():
    result, _, _ = run("tracker_noise")
    std = np.array(result.summary["std_in"])
    assert result.summary["points"] == 1000
    assert np.allclose(std, TABLE_3_1_STD_IN, rtol=0.12)
    assert len(result.series["dx_in"]) == 1000


def test_servo_steady_state_jitter_is_of_the_thesis_order():
    result, station, _ = run("servo_steady_state", points=150)
    std = np.array(result.summary["std_in"])
    assert result.summary["points"] == 150
    assert result.summary["duration_s"] == pytest.approx(300.0)
    # Table 3.2: 1e-4 in, an order above the tracker's own noise
    assert np.all(std > 3e-5) and np.all(std < 1e-3)
    assert std.max() > 1.3 * max(TABLE_3_1_STD_IN)
    assert np.allclose(std, TABLE_3_2_STD_IN, rtol=0.8)
    # the tip holds the target it was given (to within the kinematic-parameter error)
    assert result.summary["mean_error_in"] < 0.03


def test_baseline_errors_and_repeatability():
    tests = [{"joint": 1, "angles_deg": [22.5, 0.0, -22.5]}, {"joint": 4, "angles_deg": [22.5, 11.25, 0.0]}]
    result, _, _ = run("baseline", tests=tests, points_per_angle=4)
    s = result.summary
    assert s["points"] == 2 * 3 * 4
    assert 1e-3 <= s["mean_error_in"] <= 3e-2
    assert s["mean_error_in"] <= s["max_error_in"] < 3e-2
    assert 3e-5 <= s["std_in"] <= 2e-3
    groups = s["by_joint_angle"]
    assert [(g["joint"], g["angle_deg"]) for g in groups] == [(1, 22.5), (1, 0.0), (1, -22.5), (4, 22.5),
                                                              (4, 11.25), (4, 0.0)]
    assert all(g["points"] == 4 for g in groups)
    # Figure 3.8: per angle the measured points and the command, then the x-y error per test
    titles = [c.title for c in result.charts]
    assert sum("measured and nominal command" in t for t in titles) == 6
    assert sum("x-y error" in t for t in titles) == 2
    # the commanded point is FK of the commanded angles with the nominal parameters
    from sim.kinematics import DEG, NOMINAL, tip_position

    cx = result.series["point_command_x_in"][0]
    assert cx == pytest.approx(tip_position(NOMINAL, (22.5 * DEG, 0, 0, 0))[0])
