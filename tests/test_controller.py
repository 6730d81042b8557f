"""The pure controller: limit helpers at fixed poses (as MoveIt Servo's test_utils), settings, the law."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from app.controller import (STATUS_MESSAGES, Controller, ControllerSettings, StatusCode, check_joint_target,
                            damped_least_squares_direction, kinematic_step, least_squares_direction,
                            scale_for_acceleration, scale_for_joint_limits, scale_for_singularity, scale_to_velocity_limits,
                            settings_from, soft_limits_rad, transpose_direction)
from sim.errors import InvalidInput
from sim.kinematics import DEG, NOMINAL, condition_number, tip_and_jacobian, tip_position

# Fixed joint configurations, as MoveIt Servo's tests use: folded (well conditioned), bent toward
# the stretched-out singularity (condition ~100, inside the slowdown band) and nearly straight.
AWAY = (0.0, 0.9, -1.8, 0.0)
NEAR = (0.0, 0.05, -0.10, 0.0)
NEARER = (0.0, 0.02, -0.04, 0.0)
# Joint velocity that straightens NEAR (toward the singularity) and one that bends it (away).
STRAIGHTEN = (0.0, -0.05, 0.10, 0.0)
BEND = (0.0, 0.05, -0.10, 0.0)


def J_at(q):
    return tip_and_jacobian(NOMINAL, q)[1]


def steady(c: Controller, q, ticks: int = 60):
    """The command once the per-tick acceleration ramp is over, at a fixed pose."""
    for i in range(ticks):
        out = c.update(0.01 * i, 0.01, q)
    return out


def test_fixed_poses_are_where_the_tests_assume():
    assert condition_number(J_at(AWAY)) < 10
    assert 60 < condition_number(J_at(NEAR)) < 150
    assert 300 < condition_number(J_at(NEARER)) < 400


# -- inversions -----------------------------------------------------------------------------------
@pytest.mark.parametrize("q", [AWAY, NEAR, (0.3, -0.4, 1.2, 0.5)])
def test_least_squares_direction_solves_J_dq_equals_e_with_minimum_norm(q):
    J = np.array(J_at(q))
    e = np.array([0.3, -0.2, 0.1])
    d = np.array(least_squares_direction(J_at(q), tuple(e)))
    assert np.allclose(J @ d, e, atol=1e-9)
    assert np.allclose(d, np.linalg.pinv(J) @ e, rtol=1e-6, atol=1e-9)


def test_least_squares_direction_returns_zero_at_an_exactly_singular_pose():
    J = tip_and_jacobian(NOMINAL.with_changes(tool_offset_in=0.0), (0, 0, 0, 0))[1]
    assert least_squares_direction(J, (1.0, 0.0, 0.0)) == (0.0, 0.0, 0.0, 0.0)


def test_damped_least_squares_matches_its_formula_and_stays_bounded_near_the_singularity():
    e = (0.1, 0.0, 0.0)  # radial: the direction the stretched arm cannot move in
    for q in (AWAY, NEAR, NEARER):
        J = np.array(J_at(q))
        expected = J.T @ np.linalg.solve(J @ J.T + 0.05 ** 2 * np.eye(3), np.array(e))
        assert np.allclose(damped_least_squares_direction(J_at(q), e, 0.05), expected, atol=1e-12)
    # Toward an exactly straight arm (no tool offset) the least-squares speed grows without bound;
    # the damped one stays below |e| / (2 lambda) however singular J gets.
    straight = NOMINAL.with_changes(tool_offset_in=0.0)
    exact, damped = [], []
    for bend in (0.1, 0.01, 0.001):
        J = tip_and_jacobian(straight, (0.0, bend, -2 * bend, 0.0))[1]
        exact.append(np.linalg.norm(least_squares_direction(J, e)))
        damped.append(np.linalg.norm(damped_least_squares_direction(J, e, 0.05)))
    assert exact[0] < exact[1] < exact[2] and exact[2] > 10 * np.linalg.norm(e) / (2 * 0.05)
    assert max(damped) <= np.linalg.norm(e) / (2 * 0.05) + 1e-12
    # Away from the singularity damping changes little.
    a = np.array(least_squares_direction(J_at(AWAY), e))
    b = np.array(damped_least_squares_direction(J_at(AWAY), e, 0.05))
    assert np.linalg.norm(a - b) < 0.01 * np.linalg.norm(a)


def test_transpose_direction_reduces_the_error():
    for q in (AWAY, NEAR, (0.3, -0.4, 1.2, 0.5)):
        e = np.array([0.2, 0.1, -0.05])
        d = np.array(transpose_direction(J_at(q), tuple(e)))
        step = np.array(J_at(q)) @ d
        assert np.linalg.norm(e - step) < np.linalg.norm(e)


# -- limit helpers --------------------------------------------------------------------------------
def test_scale_to_velocity_limits_keeps_the_direction():
    limits = (0.1, 0.2, 0.2, 0.2)
    v, s = scale_to_velocity_limits((0.3, -0.3, 0.1, 0.0), limits)
    assert s == pytest.approx(1 / 3)
    assert v == pytest.approx((0.1, -0.1, 0.1 / 3, 0.0))
    v, s = scale_to_velocity_limits((0.05, -0.1, 0.0, 0.2), limits)
    assert s == 1.0 and v == (0.05, -0.1, 0.0, 0.2)


def test_scale_for_acceleration_ramps_along_the_direction_and_never_blocks_a_slow_down():
    step = 0.01
    # From rest, the joint that must change most sets the scale: the vector ramps, direction kept.
    v, s = scale_for_acceleration((0.2, -0.05, 0.1, 0.0), (0.0,) * 4, step)
    assert s == pytest.approx(0.05) and v == pytest.approx((0.01, -0.0025, 0.005, 0.0))
    # Already at speed along the same direction: unchanged.
    assert scale_for_acceleration((0.2, -0.05, 0.1, 0.0), (0.195, -0.049, 0.098, 0.0), step)[1] == 1.0
    # Speeding up along the direction in steps no larger than the limit.
    v, s = scale_for_acceleration((0.2, 0.0, 0.0, 0.0), (0.1, 0.0, 0.0, 0.0), step)
    assert v == pytest.approx((0.11, 0.0, 0.0, 0.0))
    # A slow-down or reversal that asks for more than the limit is passed through untouched:
    # the joint-limit and singularity scalings must always be able to stop the arm.
    assert scale_for_acceleration((0.0, 0.0, 0.0, 0.0), (0.2, 0.0, 0.0, 0.0), step) == ((0.0,) * 4, 1.0)
    assert scale_for_acceleration((-0.1, 0.0, 0.0, 0.0), (0.1, 0.0, 0.0, 0.0), step)[1] == 1.0
    # A joint that must stop while another starts: no common scale exists, so unscaled.
    assert scale_for_acceleration((0.0, 0.2, 0.0, 0.0), (0.2, 0.0, 0.0, 0.0), step)[1] == 1.0


def test_controller_limits_the_change_of_its_command_per_tick():
    c = Controller(NOMINAL, ControllerSettings(joint_accel_limit_deg_s2=40.0))
    c.jog_joint((0.0, 10 * DEG, 0.0, 0.0))
    speeds = [c.update(0.01 * i, 0.01, AWAY).velocity_rad_s[1] for i in range(30)]
    assert speeds[0] == pytest.approx(0.4 * DEG)
    assert np.allclose(np.diff(speeds[:25]), 0.4 * DEG)
    assert speeds[-1] == pytest.approx(10 * DEG)
    c.stop()
    assert c.update(0.3, 0.01, AWAY).velocity_rad_s == (0.0,) * 4  # a stop is immediate


def test_scale_for_joint_limits_slows_only_joints_moving_toward_a_limit():
    lower, upper = (-1.0,) * 4, (1.0,) * 4
    decel = 0.5
    far = (0.0, 0.0, 0.0, 0.0)
    v = (0.1, 0.2, -0.1, 0.0)
    assert scale_for_joint_limits(far, v, lower, upper, decel) == (v, 1.0, None)
    # Joint 2 is 0.01 rad from its upper limit: it may go sqrt(2 * 0.5 * 0.01) = 0.1 rad/s.
    close = (0.0, 0.99, 0.0, 0.0)
    out, s, joint = scale_for_joint_limits(close, v, lower, upper, decel)
    assert joint == 1 and s == pytest.approx(0.5)
    assert out == pytest.approx(tuple(x * 0.5 for x in v))
    # Moving away from that limit is never restricted.
    away = (0.1, -0.2, -0.1, 0.0)
    assert scale_for_joint_limits(close, away, lower, upper, decel) == (away, 1.0, None)
    # At or past the limit, motion toward it stops.
    out, s, joint = scale_for_joint_limits((0.0, 0.0, -1.0, 0.0), v, lower, upper, decel)
    assert s == 0.0 and joint == 2 and out == (0.0, 0.0, 0.0, 0.0)


def test_scale_for_singularity_at_fixed_poses():
    slow, halt = 60.0, 400.0
    # Away from the singularity nothing changes.
    c = condition_number(J_at(AWAY))
    assert scale_for_singularity(NOMINAL, AWAY, STRAIGHTEN, c, slow, halt) == (STRAIGHTEN, 1.0)
    # In the slowdown band, straightening is slowed linearly in the condition number ...
    c = condition_number(J_at(NEAR))
    v, s = scale_for_singularity(NOMINAL, NEAR, STRAIGHTEN, c, slow, halt)
    assert s == pytest.approx((halt - c) / (halt - slow))
    assert 0.0 < s < 1.0 and v == pytest.approx(tuple(x * s for x in STRAIGHTEN))
    # ... bending back out is not.
    assert scale_for_singularity(NOMINAL, NEAR, BEND, c, slow, halt) == (BEND, 1.0)
    # Past the halt threshold, straightening further stops; bending out still goes.
    c = condition_number(J_at(NEARER))
    assert scale_for_singularity(NOMINAL, NEARER, STRAIGHTEN, c, slow, 300.0) == ((0.0,) * 4, 0.0)
    assert scale_for_singularity(NOMINAL, NEARER, BEND, c, slow, 300.0) == (BEND, 1.0)


def test_soft_limits_and_joint_targets():
    s = ControllerSettings(joint_limit_margin_deg=2.0)
    lower, upper = soft_limits_rad(NOMINAL, s)
    assert lower[0] == pytest.approx(-168 * DEG) and upper[3] == pytest.approx(78 * DEG)
    assert check_joint_target(NOMINAL, s, (0.1, 0.2, 0.3, 0.4)) == (0.1, 0.2, 0.3, 0.4)
    with pytest.raises(InvalidInput, match=r"joints_deg\[3\]: joint 4 target 79.0000 deg is outside its limits "
                                           r"-78.0 to 78.0 deg"):
        check_joint_target(NOMINAL, s, (0, 0, 0, 79 * DEG))
    with pytest.raises(InvalidInput, match=r"joints_deg\[1\]: must be finite"):
        check_joint_target(NOMINAL, s, (0, math.nan, 0, 0))


# -- settings -------------------------------------------------------------------------------------
def test_default_settings_are_the_thesis_values():
    s = ControllerSettings()
    assert (s.gain, s.loop_rate_hz, s.inversion, s.jacobian_update) == (0.01, 100.0, "pseudoinverse", "every_tick")
    assert s.joint_velocity_limits_deg_s == (10.0,) * 4
    assert s.spatial_hold == "velocity"  # the holding that reproduces the thesis's bounce
    assert s.period_s == pytest.approx(0.01)


@pytest.mark.parametrize("changes, field, words", [
    ({"gain": -0.5}, "gain", ["greater than 0", "-0.5"]),
    ({"gain": math.nan}, "gain", ["finite", "nan"]),
    ({"gain": math.inf}, "gain", ["finite", "inf"]),
    ({"loop_rate_hz": 5.0}, "loop_rate_hz", ["greater than or equal to 10", "5.0"]),
    ({"joint_velocity_limits_deg_s": (10, 10, 40, 10)}, "joint_velocity_limits_deg_s", ["joint 3", "40 deg/s"]),
    ({"joint_velocity_limits_deg_s": (10, 10, 10)}, "joint_velocity_limits_deg_s", ["expected 4 numbers, got 3"]),
    ({"joint_velocity_limits_deg_s": (10, math.nan, 10, 10)}, "joint_velocity_limits_deg_s", ["[1]", "finite"]),
    ({"inversion": "svd"}, "inversion", ["'pseudoinverse'", "'svd'"]),
    ({"singularity_halt_condition": 50.0}, "singularity_halt_condition", ["(50)", "(60)"]),
    ({"spatial_interval_in": 0.0}, "spatial_interval_in", ["greater than 0", "0.0"]),
    ({"no_such_setting": 1}, "no_such_setting", ["Extra inputs"]),
])
def test_out_of_range_settings_are_refused_naming_the_field_and_value(changes, field, words):
    # Direct construction: pydantic's ValidationError (what FastAPI answers 422 with).
    with pytest.raises(ValidationError) as direct:
        ControllerSettings(**changes)
    assert field in str(direct.value) or field == "singularity_halt_condition"
    # Through the controller's own entry point: the one error type, InvalidInput, naming the field.
    with pytest.raises(InvalidInput) as err:
        settings_from(changes, ControllerSettings())
    assert err.value.field == field
    assert str(err.value).startswith(field + ":")
    for w in words:
        assert w in str(err.value)
    assert isinstance(err.value, ValueError) and isinstance(direct.value, ValueError)


def test_settings_from_merges_changes_over_the_base():
    base = ControllerSettings(gain=0.02)
    s = settings_from({"inversion": "damped"}, base)
    assert (s.gain, s.inversion) == (0.02, "damped")
    assert settings_from(base) is base


def test_every_status_code_has_a_sentence():
    for code in StatusCode:
        assert STATUS_MESSAGES[code].endswith(".") and len(STATUS_MESSAGES[code]) > 20


# -- the control law ------------------------------------------------------------------------------
def test_update_is_equation_2_13():
    s = ControllerSettings(gain=0.02)
    c = Controller(NOMINAL, s)
    q = (0.3, 0.6, -0.9, 0.1)
    tip = tip_position(NOMINAL, q)
    target = (tip[0] - 0.01, tip[1] + 0.005, tip[2])  # small: no limit applies
    c.move_to(target)
    out = c.update(0.0, 0.01, q)
    e = np.subtract(target, tip)
    expected = 0.02 / 0.01 * np.linalg.pinv(np.array(J_at(q))) @ e
    assert np.allclose(out.velocity_rad_s, expected, rtol=1e-9)
    assert out.status.code == StatusCode.MOVING
    assert out.error_in == pytest.approx(np.linalg.norm(e))
    assert out.jacobian_updated


def test_large_errors_are_velocity_limited_along_the_same_joint_direction():
    c = Controller(NOMINAL, ControllerSettings())
    q = (0.3, 0.6, -0.9, 0.1)
    c.move_to((10.0, 8.0, 2.46))
    first = c.update(0.0, 0.01, q)
    out = steady(c, q)
    assert out.status.code == StatusCode.VELOCITY_LIMITED
    # The first tick is the start of the acceleration ramp along the same direction.
    assert np.allclose(np.array(first.velocity_rad_s) / np.linalg.norm(first.velocity_rad_s),
                       np.array(out.velocity_rad_s) / np.linalg.norm(out.velocity_rad_s), atol=1e-12)
    assert max(abs(v) for v in out.velocity_rad_s) == pytest.approx(10 * DEG)
    raw = np.array(least_squares_direction(J_at(q), np.subtract((10.0, 8.0, 2.46), tip_position(NOMINAL, q))))
    assert np.allclose(np.array(out.velocity_rad_s) / np.linalg.norm(out.velocity_rad_s),
                       raw / np.linalg.norm(raw), atol=1e-12)


def test_target_reached_status_within_tolerance():
    c = Controller(NOMINAL, ControllerSettings(target_tolerance_in=0.001))
    q = (0.3, 0.6, -0.9, 0.1)
    tip = tip_position(NOMINAL, q)
    c.move_to((tip[0] + 0.0005, tip[1], tip[2]))
    assert c.update(0.0, 0.01, q).status.code == StatusCode.TARGET_REACHED
    c.move_to((tip[0] + 0.002, tip[1], tip[2]))
    assert c.update(0.0, 0.01, q).status.code == StatusCode.MOVING


def test_spatial_policy_updates_only_after_the_interval_and_holds_what_it_says():
    q0 = (0.3, 0.6, -0.9, 0.1)
    tip0 = tip_position(NOMINAL, q0)
    target = (tip0[0] - 0.002, tip0[1] + 0.002, tip0[2])
    for hold in ("velocity", "inverse"):
        c = Controller(NOMINAL, ControllerSettings(jacobian_update="spatial", spatial_interval_in=0.5, spatial_hold=hold))
        c.move_to(target)
        first = c.update(0.0, 0.01, q0)
        assert first.jacobian_updated
        q1 = (q0[0] + 1e-4, q0[1], q0[2], q0[3])  # the tip moved ~2e-3 in: less than the interval
        second = c.update(0.01, 0.01, q1)
        assert not second.jacobian_updated and c.jacobian_updates == 1
        if hold == "velocity":
            assert second.velocity_rad_s == first.velocity_rad_s
        else:  # the held inverse applied to the new error
            e = np.subtract(target, tip_position(NOMINAL, q1))
            expected = 1.0 * np.linalg.pinv(np.array(J_at(q0))) @ e
            assert np.allclose(second.velocity_rad_s, expected, rtol=1e-9)
        far = (q0[0] + 0.05, q0[1], q0[2], q0[3])  # ~0.9 in of tip travel
        assert c.update(0.02, 0.01, far).jacobian_updated and c.jacobian_updates == 2


def test_joint_moves_are_proportional_and_not_slowed_at_the_stretched_pose():
    c = Controller(NOMINAL, ControllerSettings(joint_gain_per_s=4.0))
    c.move_joints((22.5 * DEG, 0.0, 0.0, 0.0))
    out = steady(c, (0.0, 0.0, 0.0, 0.0))  # the baseline test starts stretched out
    assert out.status.code == StatusCode.VELOCITY_LIMITED
    assert out.velocity_rad_s == pytest.approx((10 * DEG, 0.0, 0.0, 0.0))
    out = c.update(0.0, 0.01, (22.5 * DEG - 0.01, 0.0, 0.0, 0.0))
    assert out.velocity_rad_s == pytest.approx((0.04, 0.0, 0.0, 0.0))
    assert c.update(0.0, 0.01, (22.5 * DEG, 0.0, 0.0, 0.0)).status.code == StatusCode.JOINT_TARGET_REACHED


def test_jogs_go_through_the_same_limits():
    c = Controller(NOMINAL, ControllerSettings())
    c.jog_joint((1.0, 0.0, 0.0, 0.0))
    assert steady(c, AWAY).velocity_rad_s == pytest.approx((10 * DEG, 0.0, 0.0, 0.0))
    c.jog_cartesian((50.0, 0.0, 0.0))
    v = steady(c, AWAY).velocity_rad_s
    assert max(abs(x) for x in v) == pytest.approx(10 * DEG)
    # Jogging joint 4 up into its limit: halted, and the status names the joint.
    c.jog_joint((0.0, 0.0, 0.0, 0.5))
    out = c.update(0.0, 0.01, (0.0, 0.9, -1.8, 79.0 * DEG))
    assert out.velocity_rad_s == (0.0, 0.0, 0.0, 0.0)
    assert out.status.code == StatusCode.HALT_FOR_JOINT_LIMIT and "(joint 4)" in out.status.message


@pytest.mark.parametrize("call, args, field", [
    ("move_to", ((math.nan, 1.0, 2.0),), "target_in[0]"),
    ("move_to", ((1.0, 2.0),), "target_in"),
    ("move_joints", ((0.0, 0.0, math.inf, 0.0),), "joints_rad[2]"),
    ("move_joints", ((0.0, 0.0, 0.0),), "joints_rad"),
    ("jog_cartesian", ((0.0, math.nan, 0.0),), "velocity_in_s[1]"),
    ("jog_joint", ((0.0, 0.0, 0.0, 0.0, 0.0),), "velocity_rad_s"),
])
def test_controller_commands_refuse_bad_vectors_naming_them(call, args, field):
    c = Controller(NOMINAL)
    with pytest.raises(InvalidInput) as err:
        getattr(c, call)(*args)
    assert err.value.field == field
    assert c.mode == "idle"  # nothing was half-applied
    assert c.update(0.0, 0.01, AWAY).velocity_rad_s == (0.0,) * 4


def test_kinematic_step_is_equation_3_2():
    q0 = (0.3, 0.6, -0.9, 0.1)
    q, p = kinematic_step(NOMINAL, q0, (10.0, 8.0, 2.46))
    expected = np.array(q0) + np.linalg.pinv(np.array(J_at(q0))) @ (np.array([10.0, 8.0, 2.46])
                                                                      - tip_position(NOMINAL, q0))
    assert np.allclose(q, expected, atol=1e-12)
    assert p == pytest.approx(tip_position(NOMINAL, q))
    # Close targets are hit almost exactly; far ones leave a first-order error (3.4.2).
    tip0 = np.array(tip_position(NOMINAL, q0))
    near_err = np.linalg.norm(np.subtract(kinematic_step(NOMINAL, q0, tip0 + [0.01, 0, 0])[1], tip0 + [0.01, 0, 0]))
    far_err = np.linalg.norm(np.subtract(kinematic_step(NOMINAL, q0, tip0 + [3.0, 0, 0])[1], tip0 + [3.0, 0, 0]))
    assert near_err < 1e-4 < far_err
