"""Controller, control cycle and simulated lab together, in simulated time (OfflineRunner)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.controller import ControllerSettings, StatusCode
from app.cycle import CommandRefused
from app.bench import servo_hold_std_in
from app.offline import OfflineRunner
from sim.arm import ArmConfig
from sim.errors import InvalidInput
from sim.kinematics import DEG, NOMINAL, condition_number, tip_and_jacobian, tip_position
from sim.lab import SimulatedLab
from sim.tracker import TABLE_3_1_STD_IN

START = (20 * DEG, 40 * DEG, -60 * DEG, 0.0)  # bent, well away from the singularity (condition ~8)


def ideal_at(pose, **settings) -> OfflineRunner:
    runner = OfflineRunner.ideal(settings=ControllerSettings(**settings))
    runner.zero_at_true_zero()
    runner.lab.arm.place_at(pose)
    return runner


def lab_at(pose, seed=0, **settings) -> OfflineRunner:
    runner = OfflineRunner(seed=seed, settings=ControllerSettings(**settings))
    runner.zero_at_true_zero()
    runner.lab.arm.place_at(pose)
    return runner


def tip_resolution_in(q) -> float:
    """How far one encoder count on every joint can move the tip: the encoder resolution at the tip."""
    _, J = tip_and_jacobian(NOMINAL, q)
    rad_per_count = [2 * math.pi / c for c in NOMINAL.encoder_counts_per_rev]
    return sum(math.sqrt(J[0][j] ** 2 + J[1][j] ** 2 + J[2][j] ** 2) * rad_per_count[j] for j in range(4))


# -- convergence and line tracking, ideal arm -------------------------------------------------------
@pytest.mark.parametrize("move", [(-3.0, 2.5, 0.3), (-2.0, 0.0, -1.0), (1.0, -1.5, 0.5)])
def test_ideal_move_converges_to_within_the_encoder_resolution(move):
    runner = ideal_at(START)
    target = tuple(np.add(tip_position(NOMINAL, START), move))
    runner.cycle.move_to(target)
    trace = runner.run(40.0, record=True)
    final = trace.tip_true_in[-1]
    resolution = tip_resolution_in(trace.joints_rad[-1])
    assert resolution < 1e-3  # ~6e-4 in here, joint 1's 240,000 counts dominating
    assert np.linalg.norm(final - target) <= resolution
    assert trace.status[-1] == StatusCode.TARGET_REACHED.value
    # The approach is exponential (3.4.1): monotone in distance once under way, no overshoot.
    err = np.linalg.norm(trace.tip_true_in - np.array(target), axis=1)
    assert np.all(np.diff(err[err > 10 * resolution]) < 1e-9)


@pytest.mark.parametrize("start, move, limited", [
    (START, (-4.0, 0.0, 0.0), True),
    ((0.0, 30 * DEG, -60 * DEG, 0.0), (0.0, 4.0, 0.0), False),
    ((-30 * DEG, 60 * DEG, -90 * DEG, 10 * DEG), (-4 / math.sqrt(3), 4 / math.sqrt(3), 4 / math.sqrt(3)), True),
])
def test_every_tick_update_tracks_a_4_in_line_within_1_percent(start, move, limited):
    runner = ideal_at(start)  # default settings: every-tick update, gain 0.01, 10 deg/s
    p0 = np.array(tip_position(NOMINAL, start))
    target = p0 + move
    runner.cycle.move_to(tuple(target))
    trace = runner.run(30.0, record=True)
    assert np.linalg.norm(trace.tip_true_in[-1] - target) < 1e-3
    assert max(condition_number(tip_and_jacobian(NOMINAL, q)[1]) for q in trace.joints_rad[::50]) < 30
    u = np.asarray(move) / np.linalg.norm(move)
    rel = trace.tip_true_in - p0
    off_line = np.linalg.norm(rel - np.outer(rel @ u, u), axis=1)
    assert off_line.max() <= 0.01 * 4.0
    # Where the 10 deg/s limits were in play, scaling the whole vector kept the line.
    assert ("velocity_limited" in trace.status) == limited


# -- limits, whatever the command ----------------------------------------------------------------------
def random_scenarios(seed: int, n: int):
    rng = np.random.default_rng(seed)
    lower = np.array(NOMINAL.joint_lower_rad)
    upper = np.array(NOMINAL.joint_upper_rad)
    for i in range(n):
        kind = ("move_to", "move_joints", "jog_joint", "jog_cartesian")[i % 4]
        # Half the starts within 5 deg of a limit, so commands drive into it.
        near = rng.uniform(upper - 5 * DEG, upper - 1.5 * DEG) * rng.choice([-1, 1], 4)
        start = near if i % 2 else rng.uniform(lower * 0.7, upper * 0.7)
        if kind == "move_to":
            arg = tuple(rng.uniform((-20, -20, -0.6), (20, 20, 5.5)))
        elif kind == "move_joints":
            arg = tuple(rng.uniform(lower + 1.01 * DEG, upper - 1.01 * DEG))
        elif kind == "jog_joint":
            arg = tuple(rng.choice([-1, 1], 4) * rng.uniform(0.05, 2.0, 4))
        else:
            arg = tuple(rng.normal(0, 5.0, 3))
        yield kind, tuple(start), arg


def drive(runner: OfflineRunner, kind: str, arg, seconds: float):
    """Issue one command and step; returns per-tick commanded velocities, shaft velocities, angles, stops."""
    cycle = runner.cycle
    try:
        if kind == "move_to":
            cycle.move_to(arg)
        elif kind == "move_joints":
            cycle.move_joints(arg)
        elif kind == "jog_joint":
            cycle.jog_joint(arg, timeout_s=seconds)
        else:
            cycle.jog_cartesian(arg, timeout_s=seconds)
    except InvalidInput:
        return None  # an unreachable target: refused, nothing moves (tested elsewhere)
    commanded, shaft_v, shaft_q, stops = [], [], [], []
    arm = runner.lab.arm
    for _ in range(int(seconds / cycle.period_s)):
        result = runner.tick()
        commanded.append(result.velocity_rad_s)
        shaft_v.append(arm.shaft_velocities_rad_s)
        shaft_q.append(arm.shaft_angles_rad)
        stops.append(any(arm.at_hard_stop))
    return np.array(commanded), np.array(shaft_v), np.array(shaft_q), stops


def test_velocity_and_hard_limits_hold_for_random_targets_and_jogs_ideal_plant():
    limit = 10 * DEG
    lower = np.array(NOMINAL.joint_lower_rad)
    upper = np.array(NOMINAL.joint_upper_rad)
    ran = 0
    for kind, start, arg in random_scenarios(seed=21, n=32):
        runner = ideal_at(start)
        out = drive(runner, kind, arg, seconds=4.0)
        if out is None:
            continue
        ran += 1
        commanded, shaft_v, shaft_q, stops = out
        assert np.all(np.isfinite(commanded))
        assert np.max(np.abs(commanded)) <= limit * (1 + 1e-12), (kind, start, arg)
        # The shaft follows its acceleration-limited reference with no more than a small overshoot.
        assert np.max(np.abs(shaft_v)) <= limit * 1.02, (kind, start, arg)
        assert not any(stops), (kind, start, arg)
        assert np.all(shaft_q > lower) and np.all(shaft_q < upper), (kind, start, arg)
        # The controller stops within its 1 deg soft margin.
        assert np.all(shaft_q >= lower + 0.9 * DEG) and np.all(shaft_q <= upper - 0.9 * DEG), (kind, start, arg)
    assert ran >= 24


def test_limits_hold_on_the_lab_arm_with_its_noise_and_defects():
    limit = 10 * DEG
    lower = np.array(NOMINAL.joint_lower_rad)
    upper = np.array(NOMINAL.joint_upper_rad)
    for kind, start, arg in random_scenarios(seed=22, n=16):
        runner = lab_at(start, seed=3)
        out = drive(runner, kind, arg, seconds=4.0)
        if out is None:
            continue
        commanded, shaft_v, shaft_q, stops = out
        assert np.max(np.abs(commanded)) <= limit * (1 + 1e-12)
        # The hold jitter adds a few hundredths of a degree per second of noise, no more.
        assert np.max(np.abs(shaft_v)) <= limit * 1.02 + 1.0 * DEG
        assert not any(stops) and np.all(shaft_q >= lower + 0.8 * DEG) and np.all(shaft_q <= upper - 0.8 * DEG)


def test_jogging_into_a_joint_limit_halts_there_and_says_so():
    runner = ideal_at((0.0, 0.0, 0.0, 70 * DEG))
    runner.cycle.jog_joint((0.0, 0.0, 0.0, 0.5), timeout_s=5.0)
    trace = runner.run(4.0, record=True)
    # Stops at the 79 deg soft limit, give or take the drive's ~10 ms lag at 10 deg/s.
    assert 78.8 * DEG <= trace.joints_rad[:, 3].max() <= 79.1 * DEG
    assert trace.status[-1] == StatusCode.HALT_FOR_JOINT_LIMIT.value
    assert StatusCode.DECELERATE_FOR_JOINT_LIMIT.value in trace.status
    # Jogging back out works at once.
    runner.cycle.jog_joint((0.0, 0.0, 0.0, -0.1), timeout_s=1.0)
    back = runner.run(1.0, record=True)
    assert back.joints_rad[-1, 3] < trace.joints_rad[-1, 3] - 2 * DEG


# -- bad input -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("call, args, field, words", [
    ("move_to", ((math.nan, 5.0, 2.0),), "target_in[0]", ["finite"]),
    ("move_to", ((10.0, -math.inf, 2.0),), "target_in[1]", ["finite"]),
    ("move_to", ((30.0, 0.0, 2.0),), "target_in", ["30.0000 in", "beyond the arm's reach"]),
    ("move_to", ((10.0, 5.0),), "target_in", ["expected 3 numbers, got 2"]),
    ("move_joints", ((0.0, 0.0, 0.0, 200 * DEG),), "joints_deg[3]", ["joint 4 target 200.0000 deg"]),
    ("move_joints", ((0.0, math.nan, 0.0, 0.0),), "joints_deg[1]", ["finite"]),
    ("move_joints", ((0.0, 0.0, 0.0, 0.0, 0.0),), "joints_deg", ["expected 4 numbers, got 5"]),
    ("jog_cartesian", ((0.0, 0.0, math.inf), 1.0), "velocity_in_s[2]", ["finite"]),
    ("jog_joint", ((0.0, 0.0), 1.0), "velocity_rad_s", ["expected 4 numbers, got 2"]),
    ("configure", ({"gain": 2.0},), "gain", ["less than or equal to 1", "2.0"]),
    ("configure", ({"joint_velocity_limits_deg_s": (10, 10, 10, math.nan)},), "joint_velocity_limits_deg_s", ["[3]"]),
    ("zero_encoders", ((0,),), "joints", ["joint 0 does not exist"]),
])
def test_bad_commands_raise_invalid_input_naming_the_value_and_change_nothing(call, args, field, words):
    runner = ideal_at(START)
    runner.cycle.move_to(tuple(np.add(tip_position(NOMINAL, START), (-1.0, 0.0, 0.0))))
    runner.run(0.5)
    mode_before = runner.cycle.mode
    with pytest.raises(InvalidInput) as err:
        getattr(runner.cycle, call)(*args)
    assert err.value.field == field
    for w in words:
        assert w in str(err.value)
    assert runner.cycle.mode == mode_before  # the running move carries on
    assert runner.tick().status.code in (StatusCode.MOVING, StatusCode.VELOCITY_LIMITED)


def test_nothing_non_finite_ever_reaches_the_plant():
    runner = lab_at(START, seed=1)
    arm = runner.lab.arm
    written = []
    real_write = arm.write_velocity

    def recording_write(v):
        written.append(tuple(v))
        real_write(v)

    arm.write_velocity = recording_write
    cycle = runner.cycle
    rng = np.random.default_rng(5)
    bad_values = [math.nan, math.inf, -math.inf]
    for i in range(60):
        choice = i % 6
        try:
            if choice == 0:
                cycle.move_to(tuple(rng.normal(10, 5, 3)))
            elif choice == 1:
                cycle.move_to((rng.choice(bad_values), 1.0, 2.0))
            elif choice == 2:
                cycle.jog_cartesian((0.0, rng.choice(bad_values), 0.0), timeout_s=0.5)
            elif choice == 3:
                cycle.injected_fault = "nan_encoder"
            elif choice == 4:
                cycle.configure({"gain": rng.choice(bad_values)})
            else:
                cycle.reset()
                cycle.jog_joint(tuple(rng.normal(0, 0.3, 4)), timeout_s=0.3)
        except InvalidInput:
            pass
        runner.run(0.2)
    assert len(written) >= 1000
    assert all(math.isfinite(x) for v in written for x in v)
    assert all(math.isfinite(x) for x in arm.shaft_angles_rad + arm.shaft_velocities_rad_s)


# -- the stretched-out singularity ---------------------------------------------------------------------
def test_damped_least_squares_near_the_singularity_bounded_speeds_a_reason_and_a_way_out():
    start = (0.0, 12 * DEG, -24 * DEG, 0.0)  # tip ~19.6 in out, condition ~20
    runner = ideal_at(start, inversion="damped")
    runner.cycle.jog_cartesian((1.0, 0.0, 0.0), timeout_s=10.0)  # straight out, radially
    out = runner.run(8.0, record=True)
    assert np.max(np.abs(out.velocity_rad_s)) <= 10 * DEG * (1 + 1e-12)
    # Bounded and smooth: no tick-to-tick jumps beyond the acceleration limit.
    assert np.max(np.abs(np.diff(out.velocity_rad_s, axis=0))) <= 40 * DEG * 0.01 * (1 + 1e-9)
    radius = np.hypot(out.tip_true_in[:, 0], out.tip_true_in[:, 1])
    assert radius.max() <= math.hypot(NOMINAL.reach_in, NOMINAL.tool_offset_in)
    assert StatusCode.DECELERATE_FOR_SINGULARITY.value in out.status
    assert out.status[-1] in (StatusCode.DECELERATE_FOR_SINGULARITY.value, StatusCode.HALT_FOR_SINGULARITY.value)
    assert "singularity" in runner.cycle.last.status.message
    assert np.max(np.abs(out.velocity_rad_s[-50:])) < 0.2 * 10 * DEG  # it slowed right down
    # Jogging back in works at once and is never slowed: near the stretched pose radial motion
    # needs the most joint speed, so it starts slowly with joint 3 at its limit, then gathers pace.
    runner.cycle.jog_cartesian((-1.0, 0.0, 0.0), timeout_s=3.0)
    back = runner.run(2.0, record=True)
    assert set(back.status) == {StatusCode.JOGGING.value}
    assert np.max(np.abs(back.velocity_rad_s)) == pytest.approx(10 * DEG)
    assert condition_number(tip_and_jacobian(NOMINAL, back.joints_rad[-1])[1]) < 60
    assert back.tip_true_in[-1, 0] < out.tip_true_in[-1, 0] - 0.15
    inward = -np.diff(back.tip_true_in[:, 0])
    assert inward[-10:].mean() > 3 * inward[10:20].mean() > 0


def test_a_target_at_the_edge_of_reach_says_it_slowed_for_the_singularity():
    runner = ideal_at((0.0, 12 * DEG, -24 * DEG, 0.0), inversion="damped")
    runner.cycle.move_to((19.99, 0.3, 2.46))
    trace = runner.run(20.0, record=True)
    assert StatusCode.DECELERATE_FOR_SINGULARITY.value in trace.status
    assert np.max(np.abs(trace.velocity_rad_s)) <= 10 * DEG * (1 + 1e-12)


# -- the bounce (3.4.3, Figure 3.17) ------------------------------------------------------------------
BOUNCE_MOVE = (-3.0, 2.5, 0.3)  # ~3.9 in, from START


def final_error_band(settings: dict, seconds: float = 60.0, window_s: float = 10.0):
    runner = ideal_at(START, **settings)
    target = np.add(tip_position(NOMINAL, START), BOUNCE_MOVE)
    runner.cycle.move_to(tuple(target))
    trace = runner.run(seconds, record=True)
    err = np.linalg.norm(trace.tip_true_in - target, axis=1)
    last = err[trace.t_s >= trace.t_s[-1] - window_s]
    return last.min(), last.max(), runner.cycle.controller.jacobian_updates


def test_bounce_with_the_thesis_spatial_policy_at_6_in_but_not_with_every_tick_updates():
    lo, hi, updates = final_error_band({"jacobian_update": "spatial", "spatial_interval_in": 6.0})
    assert hi > 0.01  # never settles within 0.01 in: it keeps hovering around the target
    assert updates >= 5  # and it does so by repeated overshoot and re-aim
    lo, hi, _ = final_error_band({"jacobian_update": "every_tick"})
    assert hi < 0.01


@pytest.mark.parametrize("gain", [0.01, 0.03])
@pytest.mark.parametrize("interval", [0.05, 0.5, 2.0, 6.0])
def test_holding_the_velocity_bounces_holding_the_inverse_converges(gain, interval):
    spatial = {"gain": gain, "jacobian_update": "spatial", "spatial_interval_in": interval}
    _, hi_velocity, _ = final_error_band({**spatial, "spatial_hold": "velocity"})
    _, hi_inverse, _ = final_error_band({**spatial, "spatial_hold": "inverse"})
    assert hi_velocity > 0.01 and hi_velocity > interval / 10  # the bounce grows with the interval
    assert hi_inverse < 0.001


# -- determinism ---------------------------------------------------------------------------------------
def lab_trace(seed: int):
    runner = OfflineRunner(seed=seed)
    runner.zero_at_true_zero()
    runner.cycle.move_joints((10 * DEG, 30 * DEG, -50 * DEG, 5 * DEG))
    runner.run(3.0)
    runner.cycle.move_to((14.0, 6.0, 2.2))
    return runner.run(5.0, record=True, measure_tracker=True)


def test_same_seed_same_trace_bit_for_bit_and_another_seed_another_trace():
    a, b, c = lab_trace(4), lab_trace(4), lab_trace(5)
    for name in ("t_s", "joints_rad", "counts", "tip_fk_in", "tip_true_in", "tip_tracker_in", "target_in",
                 "velocity_rad_s"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    assert a.status == b.status
    assert not np.array_equal(a.counts, c.counts)
    assert not np.array_equal(a.tip_tracker_in, c.tip_tracker_in)


def test_trace_records_every_tick():
    trace = lab_trace(0)
    assert len(trace) == 500 and np.allclose(np.diff(trace.t_s), 0.01)
    assert trace.counts.dtype == np.int64 and trace.joints_rad.shape == (500, 4)
    assert np.allclose(trace.target_in, (14.0, 6.0, 2.2))
    # The tracker sees the true tip plus Table 3.1 noise; FK of the encoders differs by the arm's defects.
    assert np.max(np.abs(trace.tip_tracker_in - trace.tip_true_in)) < 6e-4
    assert 1e-4 < np.median(np.linalg.norm(trace.tip_fk_in - trace.tip_true_in, axis=1)) < 0.05


# -- the control cycle ---------------------------------------------------------------------------------
def test_cartesian_moves_are_refused_before_zeroing():
    runner = OfflineRunner(seed=0)
    with pytest.raises(CommandRefused, match=r"joint\(s\) \[1, 2, 3, 4\] are not"):
        runner.cycle.move_to((12.0, 6.0, 2.0))
    with pytest.raises(CommandRefused, match="Cartesian jogging needs every encoder zeroed"):
        runner.cycle.jog_cartesian((1.0, 0.0, 0.0), timeout_s=1.0)
    runner.cycle.zero_encoders((1, 2, 3))
    with pytest.raises(CommandRefused, match=r"joint\(s\) \[4\]"):
        runner.cycle.move_to((12.0, 6.0, 2.0))
    runner.cycle.jog_joint((0.01, 0.0, 0.0, 0.0), timeout_s=0.2)  # joint level is fine
    runner.run(0.1)
    assert runner.cycle.mode == "jogging"


def test_estop_latches_and_reset_does_not_resume_the_old_target():
    runner = ideal_at(START)
    runner.cycle.move_to(tuple(np.add(tip_position(NOMINAL, START), (-3.0, 0.0, 0.0))))
    runner.run(1.0)
    runner.cycle.estop()
    trace = runner.run(2.0, record=True)
    assert set(trace.status) == {StatusCode.ESTOPPED.value}
    assert np.all(trace.velocity_rad_s == 0.0)
    assert np.max(np.abs(runner.lab.arm.shaft_velocities_rad_s)) < 1e-6  # the drives stopped
    for command in (lambda: runner.cycle.move_to((12.0, 6.0, 2.0)),
                    lambda: runner.cycle.move_joints((0.0, 0.0, 0.0, 0.0)),
                    lambda: runner.cycle.jog_joint((0.1, 0, 0, 0), timeout_s=1.0)):
        with pytest.raises(CommandRefused, match="emergency stop is latched"):
            command()
    runner.cycle.stop()  # a stop does not unlatch it either
    assert runner.tick().status.code == StatusCode.ESTOPPED
    runner.cycle.reset()
    q_before = runner.lab.arm.shaft_angles_rad
    trace = runner.run(2.0, record=True)
    assert set(trace.status) == {StatusCode.IDLE.value}
    assert np.all(trace.velocity_rad_s == 0.0)
    assert np.allclose(runner.lab.arm.shaft_angles_rad, q_before, atol=1e-9)
    assert runner.cycle.controller.target_in is None


def test_jog_expires_at_its_deadline():
    runner = ideal_at(START)
    runner.cycle.jog_joint((0.05, 0.0, 0.0, 0.0), timeout_s=0.5)
    trace = runner.run(1.5, record=True)
    moving = np.abs(trace.velocity_rad_s[:, 0]) > 0
    last_moving_t = trace.t_s[moving][-1]
    assert 0.49 <= last_moving_t <= 0.5 + 1e-9
    assert runner.cycle.mode == "idle"  # stopped, then settled
    assert StatusCode.STOPPING.value in trace.status


def test_renewing_a_jog_extends_it():
    runner = ideal_at(START)
    for _ in range(5):
        runner.cycle.jog_joint((0.05, 0.0, 0.0, 0.0), timeout_s=0.3)
        runner.run(0.2)
    assert runner.cycle.mode == "jogging" and runner.tick().velocity_rad_s[0] == pytest.approx(0.05)


def test_an_exception_in_update_is_a_fault_with_zero_velocity():
    runner = ideal_at(START)
    runner.cycle.jog_joint((0.1, 0.0, 0.0, 0.0), timeout_s=5.0)
    runner.run(0.5)
    runner.cycle.injected_fault = "exception"
    result = runner.tick()
    assert result.status.code == StatusCode.FAULT and result.velocity_rad_s == (0.0,) * 4
    assert "RuntimeError" in result.status.message and runner.cycle.mode == "fault"
    trace = runner.run(1.0, record=True)
    assert set(trace.status) == {StatusCode.FAULT.value} and np.all(trace.velocity_rad_s == 0.0)
    with pytest.raises(CommandRefused, match="fault"):
        runner.cycle.jog_joint((0.1, 0.0, 0.0, 0.0), timeout_s=1.0)
    runner.cycle.reset()
    assert runner.tick().status.code == StatusCode.IDLE


def test_a_non_finite_encoder_reading_is_a_fault():
    runner = ideal_at(START)
    runner.cycle.jog_joint((0.1, 0.0, 0.0, 0.0), timeout_s=5.0)
    runner.run(0.5)
    runner.cycle.injected_fault = "nan_encoder"
    result = runner.tick()
    assert result.status.code == StatusCode.FAULT and result.velocity_rad_s == (0.0,) * 4
    assert "not finite" in result.status.message
    assert runner.tick().status.code == StatusCode.FAULT  # latched, though the next reading is fine


def test_zeroing_needs_the_arm_still():
    runner = ideal_at(START)
    runner.cycle.jog_joint((0.1, 0.0, 0.0, 0.0), timeout_s=5.0)
    runner.run(0.2)
    with pytest.raises(CommandRefused, match="zeroing needs the arm still"):
        runner.cycle.zero_encoders()


def test_start_at_drives_the_joints_to_the_pose():
    runner = OfflineRunner(seed=2)
    runner.start_at(START)
    assert np.allclose(runner.cycle.q_rad, START, atol=0.005 * DEG)
    assert all(runner.cycle.zeroed)


# -- the error budget of issue 2 (order of magnitude, one seed each) ----------------------------------
def test_servo_steady_state_std_is_of_the_order_of_table_3_2():
    """3.3.2: hold a target under inverse-Jacobian control, then a tracker point every 2 s."""
    std = servo_hold_std_in(seed=0, start_rad=START)
    table_3_2 = np.array([3.39e-4, 1.837e-4, 1.187e-4])
    assert np.all(std > 3e-5) and np.all(std < 1e-3), std  # ~1e-4 in per axis
    assert np.all(np.abs(np.log10(std / table_3_2)) < 0.5), std  # within ~3x of each figure
    tracker = np.array(TABLE_3_1_STD_IN)
    assert np.all(std > 1.2 * tracker)  # the servo, not the tracker, dominates


def baseline_errors(joint: int, reps: int, seed: int = 0):
    """3.3.3: +22.5 / 0 / -22.5 / 0 deg on one joint; commanded point = nominal FK of the angles."""
    runner = OfflineRunner(seed=seed)
    runner.zero_at_true_zero()
    errors = {22.5: [], 0.0: [], -22.5: []}
    for _ in range(reps):
        for angle in (22.5, 0.0, -22.5, 0.0):
            q = [0.0] * 4
            q[joint - 1] = angle * DEG
            runner.cycle.move_joints(q)
            assert runner.run_until_settled(20.0, codes=(StatusCode.JOINT_TARGET_REACHED,), hold_s=0.3)
            errors[angle].append(runner.lab.measure(1)[0] - tip_position(NOMINAL, q))
    return {a: np.array(e) for a, e in errors.items()}


@pytest.mark.parametrize("joint", [1, 2])
def test_baseline_joint_moves_err_1e_3_to_1e_2_with_std_1e_3_to_1e_4(joint):
    for angle, e in baseline_errors(joint, reps=6).items():
        error = np.linalg.norm(e.mean(axis=0))
        std = e.std(axis=0, ddof=1)
        assert 1e-3 <= error <= 3e-2, (angle, error)
        assert np.all(std[:2] >= 3e-5) and np.all(std[:2] <= 3e-3), (angle, std)


FAR_FIELD = [(18.5, 3.0, 2.46), (18.5, 0.0, 2.46), (18.5, -3.0, 2.46)]
FIELD_START = (0.0, 45 * DEG, -90 * DEG, 0.0)


def field_errors(seed: int, params=None) -> np.ndarray:
    runner = OfflineRunner(seed=seed, params=params)
    runner.start_at(FIELD_START)
    out = []
    for point in FAR_FIELD:
        runner.cycle.move_to(point)
        runner.run(25.0)
        out.append(np.linalg.norm(runner.lab.measure(5).mean(axis=0) - point))
    return np.array(out)


def test_field_of_motion_error_is_1e_2_before_calibration_and_mostly_geometric():
    before = field_errors(seed=0)
    assert np.all(before > 3e-3) and np.all(before < 5e-2), before  # ~1e-2 in, as in 3.4.1
    # With the true geometry in the controller (what a perfect kinematic calibration would give)
    # only sag, play, jitter and tracker noise remain: under the 1e-3 in a later issue aims for.
    after = field_errors(seed=0, params=ArmConfig.lab(0).true)
    assert np.all(after < 1e-3), after
    assert np.all(after < before / 10)


def test_controlled_stop_ends_in_idle_on_the_jittery_lab_arm():
    """Joint 4's hold jitters by ~4 counts a tick: "stopping" must still end once the arm is still."""
    runner = OfflineRunner(SimulatedLab(seed=3))
    runner.zero_at_true_zero()
    runner.cycle.jog_joint((0.1, 0.1, 0.1, 0.1), timeout_s=5.0)
    runner.run(1.0)
    runner.cycle.stop()
    assert runner.cycle.mode == "stopping"
    runner.run(0.1)
    assert runner.cycle.mode == "stopping"  # still decelerating from 5.7 deg/s
    runner.run(1.5)
    assert runner.cycle.mode == "idle"
    # Really still: over half a second the shafts wander by the hold jitter only (<= 0.01 deg).
    before = runner.lab.arm.shaft_angles_rad
    runner.run(0.5)
    after = runner.lab.arm.shaft_angles_rad
    assert max(abs(a - b) for a, b in zip(after, before)) < 0.01 * DEG


def test_stopping_is_not_declared_while_the_arm_still_creeps():
    runner = OfflineRunner(SimulatedLab(seed=3))
    runner.zero_at_true_zero()
    runner.cycle.stop()
    runner.cycle.mode = "stopping"
    # A creep of 0.5 deg/s on joint 2 is motion, whatever the jitter allowance.
    for _ in range(100):
        runner.lab.arm.write_velocity((0.0, 0.5 * DEG, 0.0, 0.0))
        runner.cycle._track_stopping(runner.cycle.read(), 0.01)
        runner.lab.step(0.01)
    assert runner.cycle.mode == "stopping"
