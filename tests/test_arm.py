"""The simulated arm: drives, hard stops, encoders, defects; deterministic and stepped by dt."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.arm import ArmConfig, SimulatedArm
from sim.drives import DriveTuning, disturbance_sigma
from sim.errors import InvalidInput
from sim.kinematics import DEG, NOMINAL, tip_position


def ideal_arm(**overrides) -> SimulatedArm:
    return SimulatedArm(ArmConfig.ideal_arm(**overrides))


def run(arm: SimulatedArm, seconds: float, dt: float = 0.01):
    """Step the arm, returning (t, shaft angles, shaft velocities) after each dt."""
    rows = []
    for _ in range(int(round(seconds / dt))):
        arm.step(dt)
        rows.append((arm.time_s, arm.shaft_angles_rad, arm.shaft_velocities_rad_s))
    t = np.array([r[0] for r in rows])
    return t, np.array([r[1] for r in rows]), np.array([r[2] for r in rows])


def test_drive_tracks_a_velocity_command():
    arm = ideal_arm()
    arm.write_velocity((0.1, -0.05, 0.02, 0.0))
    t, th, om = run(arm, 2.0)
    # After the acceleration ramp (0.1 rad/s at 60 deg/s^2 takes ~0.1 s) and the PI transient,
    # the shafts turn at the commanded speed.
    assert np.allclose(om[-1], (0.1, -0.05, 0.02, 0.0), atol=1e-6)
    late = t > 1.0
    rate = np.diff(th[late], axis=0) / 0.01
    assert np.allclose(rate, (0.1, -0.05, 0.02, 0.0), atol=1e-5)


def test_drive_respects_the_acceleration_limit():
    arm = ideal_arm()
    amax = NOMINAL.accel_limit_rad_s2[0]
    arm.write_velocity((NOMINAL.velocity_limit_rad_s[0], 0.0, 0.0, 0.0))
    _, _, om = run(arm, 1.5, dt=0.001)
    accel = np.diff(om[:, 0]) / 0.001
    # A textbook PI loop would overshoot its reference's acceleration (by ~18 % for one ramp
    # start); the drive ramps its reference by the loop's worst-case gain, so the shaft keeps to it.
    assert np.max(np.abs(accel)) <= amax * (1 + 1e-6)
    assert np.max(np.abs(accel)) >= amax * 0.8  # and it does accelerate nearly as hard as allowed
    # Braking from full speed is limited the same way.
    arm.write_velocity((-NOMINAL.velocity_limit_rad_s[0], 0.0, 0.0, 0.0))
    _, _, om = run(arm, 2.0, dt=0.001)
    assert np.max(np.abs(np.diff(om[:, 0]) / 0.001)) <= amax * (1 + 1e-6)
    assert om[-1, 0] == pytest.approx(-NOMINAL.velocity_limit_rad_s[0], abs=1e-6)


def test_drive_clamps_commands_to_its_own_velocity_limit():
    arm = ideal_arm()
    arm.write_velocity((5.0, -5.0, 0.0, 0.0))
    _, _, om = run(arm, 2.0)
    vmax = NOMINAL.velocity_limit_rad_s
    assert np.all(np.abs(om[:, 0]) <= vmax[0] * 1.01) and om[-1, 0] == pytest.approx(vmax[0], abs=1e-6)
    assert om[-1, 1] == pytest.approx(-vmax[1], abs=1e-6)


def test_drive_holds_position_with_about_the_configured_jitter():
    jitter = (0.6, 1.5, 1.5, 4.0)
    cfg = ArmConfig.ideal_arm(hold_jitter_counts=jitter)
    arm = SimulatedArm(cfg, seed=3)
    counts = []
    for _ in range(6000):  # 60 s at 100 Hz
        arm.step(0.01)
        counts.append(arm.read_encoders())
    counts = np.array(counts[500:], dtype=float)
    std = counts.std(axis=0)
    # The encoder adds uniform quantisation (1/12 count^2) to the shaft's jitter; samples 10 ms
    # apart are correlated over the loop's ~10 ms time constant, hence the wide band.
    expected = np.sqrt(np.square(jitter) + 1 / 12)
    assert np.all(np.abs(std / expected - 1) < 0.25), (std, expected)
    assert np.all(np.abs(counts.mean(axis=0)) < 0.5 * np.array(jitter) + 0.5)  # held, not drifting


def test_textbook_pi_loop_would_overshoot_and_its_ramp_is_slowed_to_compensate():
    assert DriveTuning(20.0, 0.8, setpoint_weight=1.0).acceleration_gain_bound == pytest.approx(1.365, abs=0.01)
    assert DriveTuning().acceleration_gain_bound == pytest.approx(1.0, abs=1e-6)


def test_drive_never_overshoots_a_commanded_velocity():
    arm = ideal_arm()
    v = 0.3 * NOMINAL.velocity_limit_rad_s[1]
    arm.write_velocity((0.0, v, 0.0, 0.0))
    _, _, om = run(arm, 1.0, dt=0.001)
    assert np.max(om[:, 1]) <= v * (1 + 1e-9)
    assert om[-1, 1] == pytest.approx(v, rel=1e-6)


def test_disturbance_sigma_gives_the_stationary_std():
    tuning = DriveTuning(20.0, 0.8)
    sigma = disturbance_sigma(tuning, 1e-5, 1e-3)
    kp, ki = tuning.gains
    assert sigma ** 2 * 1e-3 / (2 * kp * ki) == pytest.approx(1e-10)


def test_hard_limits_stop_the_shaft_whatever_is_commanded():
    arm = ideal_arm(power_on_pose_rad=(0.0, 0.0, 0.0, 75 * DEG))
    arm.write_velocity((0.0, 0.0, 0.0, 0.5))
    _, th, om = run(arm, 2.0)
    upper = NOMINAL.joint_upper_rad[3]
    assert np.max(th[:, 3]) <= upper
    assert th[-1, 3] == upper and arm.at_hard_stop[3]
    # Backing off works and leaves the stop.
    arm.write_velocity((0.0, 0.0, 0.0, -0.2))
    _, th, _ = run(arm, 2.0)
    assert th[-1, 3] < upper - 0.1 and not arm.at_hard_stop[3]


def test_encoders_read_integer_counts_from_zero_at_power_on():
    pose = (0.02, -0.03, 0.04, -0.05)
    arm = SimulatedArm(ArmConfig.ideal_arm(power_on_pose_rad=pose))
    c = arm.read_encoders()
    assert c == (0, 0, 0, 0) and all(type(x) is int for x in c)
    arm.write_velocity((0.1, 0.1, -0.1, 0.1))
    arm.step(1.0)
    arm.write_velocity((0.0,) * 4)
    arm.step(1.0)
    c = arm.read_encoders()
    assert all(type(x) is int for x in c)
    moved = np.subtract(arm.shaft_angles_rad, pose)
    cpr = np.array(NOMINAL.encoder_counts_per_rev)
    # Counts are the rounded shaft angle less the rounded angle at power-on: within one count.
    assert np.all(np.abs(np.array(c) - moved * cpr / (2 * math.pi)) <= 1.0)


def test_encoder_zeroing_is_per_joint_and_checks_the_joint_number():
    arm = SimulatedArm(ArmConfig.ideal_arm())
    arm.write_velocity((0.1, 0.1, 0.1, 0.1))
    arm.step(0.5)
    arm.write_velocity((0.0,) * 4)
    arm.step(0.5)
    before = arm.read_encoders()
    assert all(c != 0 for c in before)
    arm.zero_encoders((2, 4))
    after = arm.read_encoders()
    assert after[1] == 0 and after[3] == 0 and after[0] == before[0] and after[2] == before[2]
    with pytest.raises(InvalidInput, match="joint 5 does not exist"):
        arm.zero_encoders((5,))


def test_lab_arm_powers_on_a_few_degrees_from_the_kinematic_zero():
    poses = np.array([ArmConfig.lab(seed).power_on_pose_rad for seed in range(20)])
    assert np.all(np.abs(poses) <= 3 * DEG) and np.max(np.abs(poses)) > 1 * DEG
    arm = SimulatedArm(seed=5)
    assert arm.read_encoders() == (0, 0, 0, 0)
    assert arm.shaft_angles_rad == pytest.approx(ArmConfig.lab(5).power_on_pose_rad)


def test_lab_arm_true_geometry_differs_from_nominal_by_a_seeded_amount():
    a, b, c = ArmConfig.lab(1), ArmConfig.lab(1), ArmConfig.lab(2)
    assert a == b and a.true != c.true
    d = a.true.calibration_vector() - NOMINAL.calibration_vector()
    assert 0 < np.max(np.abs(d[:6])) < 0.02
    assert a.nominal == NOMINAL


@pytest.mark.parametrize("bad", [(math.nan, 0, 0, 0), (0, math.inf, 0, 0), (0, 0, 0), ("a", 0, 0, 0)])
def test_write_velocity_refuses_non_finite_or_wrong_length_commands(bad):
    arm = ideal_arm()
    arm.write_velocity((0.1, 0.0, 0.0, 0.0))
    with pytest.raises(InvalidInput, match="velocity_command_rad_s"):
        arm.write_velocity(bad)
    arm.step(1.0)  # the previous command stands; nothing non-finite got in
    assert all(math.isfinite(v) for v in arm.shaft_angles_rad + arm.shaft_velocities_rad_s)
    assert arm.shaft_velocities_rad_s[0] == pytest.approx(0.1, abs=1e-6)


def test_step_keeps_time_exactly_and_carries_remainders():
    a, b = ideal_arm(), ideal_arm()
    for arm in (a, b):
        arm.write_velocity((0.1, 0.2, -0.1, 0.05))
    a.step(0.01)
    for _ in range(20):
        b.step(0.0005)  # shorter than a substep: carried, not lost
    assert a.time_s == pytest.approx(b.time_s, abs=1e-12)
    assert a.shaft_angles_rad == pytest.approx(b.shaft_angles_rad, abs=1e-12)
    for bad in (-0.01, math.nan, math.inf):
        with pytest.raises(InvalidInput, match="dt"):
            a.step(bad)


def test_block_stepping_equals_substep_stepping_at_a_steady_command_with_noise():
    cfg = ArmConfig.lab(4)
    a, b = SimulatedArm(cfg, seed=4), SimulatedArm(cfg, seed=4)
    for arm in (a, b):  # holding still: the reference is steady, so chunking must not matter
        arm.write_velocity((0.0, 0.0, 0.0, 0.0))
    a.step(0.2)  # several blocks in one call
    for _ in range(200):
        b.step(0.001)
    assert np.allclose(a.shaft_angles_rad, b.shaft_angles_rad, atol=1e-12)


def test_hysteresis_the_link_lags_the_shaft_by_the_play_after_a_reversal():
    play = 1e-4
    arm = ideal_arm(hysteresis_rad=(play,) * 4)
    arm.write_velocity((0.05, 0.0, 0.0, 0.0))
    arm.step(0.5)
    assert arm.shaft_angles_rad[0] - arm.link_angles_rad[0] == pytest.approx(play, abs=1e-12)
    arm.write_velocity((-0.05, 0.0, 0.0, 0.0))
    arm.step(0.5)
    assert arm.link_angles_rad[0] - arm.shaft_angles_rad[0] == pytest.approx(play, abs=1e-12)


def test_sag_lowers_the_tip_by_the_square_of_the_reach():
    sag = 3e-6
    arm = ideal_arm(sag_in_per_in2=sag)
    x, y, z = arm.true_point("tip")
    fx, fy, fz = tip_position(NOMINAL, (0, 0, 0, 0))
    assert (x, y) == pytest.approx((fx, fy)) and fz - z == pytest.approx(sag * (fx * fx + fy * fy))


def test_true_points_of_the_nests():
    arm = ideal_arm()
    tip = arm.true_point("tip")
    assert tip == pytest.approx(tip_position(NOMINAL, (0, 0, 0, 0)))
    l1 = arm.true_point("link1")
    assert l1 == pytest.approx((4.5, 0.6, NOMINAL.tool_height_in + 0.5))
    assert arm.true_point("link3")[0] == pytest.approx(7.0 + 6.0 + 2.0)
    with pytest.raises(InvalidInput, match="nest: unknown nest 'link9'"):
        arm.true_point("link9")


def test_power_on_at_restarts_at_rest_reading_zero():
    arm = SimulatedArm(seed=0)
    arm.write_velocity((0.1, 0.1, 0.1, 0.1))
    arm.step(0.5)
    arm.power_on_at((0.1, 0.2, 0.3, 0.4))
    assert arm.read_encoders() == (0, 0, 0, 0)
    assert arm.shaft_angles_rad == (0.1, 0.2, 0.3, 0.4)
    assert arm.shaft_velocities_rad_s == (0.0,) * 4
    with pytest.raises(InvalidInput, match=r"pose_rad\[0\]"):
        arm.power_on_at((math.nan, 0, 0, 0))


def test_same_seed_same_motion_different_seed_different_motion():
    def counts(seed):
        arm = SimulatedArm(seed=seed)
        arm.write_velocity((0.02, -0.02, 0.02, 0.01))
        out = []
        for _ in range(100):
            arm.step(0.01)
            out.append(arm.read_encoders())
        return out, arm.shaft_angles_rad
    assert counts(7) == counts(7)
    assert counts(7)[1] != counts(8)[1]
