import math

import numpy as np
import pytest

from app.sequences.base import CancelToken, Cancelled
from app.sequences.encoder_initialization import INIT_ORDER, correction_angle_rad
from app.sequences.station import OfflineStation, StationAborted, StationError, angle_bar_points
from sim.arm import ArmConfig, SimulatedArm
from sim.errors import InvalidInput
from sim.kinematics import DEG, NOMINAL


def test_move_joints_blocks_until_the_joints_hold_their_target():
    st = OfflineStation(seed=0)
    q0 = st.state().joints_rad
    target = (q0[0] + 2 * DEG, q0[1], q0[2] - 1 * DEG, q0[3])
    s = st.move_joints(target)
    assert s.t_s > 0.5  # it really moved, in arm time
    assert max(abs(a - b) for a, b in zip(s.joints_rad, target)) < 3e-4
    s = st.stop()
    assert s.mode in ("idle", "stopping")
    st.zero_encoders()
    assert st.state().zeroed == (True,) * 4 and st.state().counts == (0, 0, 0, 0)


def test_move_to_needs_zeroed_encoders_and_then_settles():
    st = OfflineStation(seed=0)
    with pytest.raises(StationError, match="zeroed"):
        st.move_to((12.0, 6.0, 2.0))
    st.zero_encoders()
    s = st.move_to((12.0, 6.0, 2.0))
    assert s.error_in < 0.002 and s.mode == "moving"


def test_an_estop_during_a_wait_aborts_with_a_clear_error():
    st = OfflineStation(seed=0)
    st.zero_encoders()
    st._command(lambda c: c.move_to((12.0, 6.0, 2.0)))
    st.wait(0.5)
    st._do(lambda c: c.estop())  # what the operator's e-stop does, between two ticks
    with pytest.raises(StationAborted, match="emergency stop"):
        st.wait(1.0)
    with pytest.raises(StationError):
        st.move_to((12.0, 6.0, 2.5))


def test_a_fault_during_a_move_aborts():
    st = OfflineStation(seed=0)
    st._do(lambda c: setattr(c, "injected_fault", "nan_encoder"))
    with pytest.raises(StationAborted, match="fault"):
        st.move_joints(st.state().joints_rad)


def test_cancel_token_stops_a_long_wait():
    st = OfflineStation(seed=0)
    token = CancelToken()
    st.bind_cancel(token)
    token.cancel()
    with pytest.raises(Cancelled):
        st.wait(1000.0)
    assert st.state().t_s < 1.0


def test_settle_timeout_names_the_state():
    st = OfflineStation(seed=0)
    q = list(st.state().joints_rad)
    q[0] += 90 * DEG
    with pytest.raises(StationError, match="did not settle within 0.5 s"):
        st.move_joints(q, timeout_s=0.5)


def test_tracker_calls():
    st = OfflineStation(seed=0)
    st.place_smr("base2")
    pts = st.measure(50)
    assert pts.shape == (50, 3)
    assert np.allclose(pts.mean(axis=0), (-4.0, 6.0, 0.25), atol=1e-4)
    st.place_smr("tip")
    st.zero_encoders()
    st.start_distance_trigger(0.01)
    st._command(lambda c: c.move_to((12.0, 6.0, 2.0)))
    st.wait(2.0)
    points = st.drain_tracker_points()
    assert len(points) > 10
    d = np.linalg.norm(np.diff(np.asarray(points)[:, 1:], axis=0), axis=1)
    assert np.allclose(d, 0.01, atol=1e-3)
    st.stop_distance_trigger()
    with pytest.raises(InvalidInput, match="nest"):
        st.place_smr("nowhere")


def test_angle_bar_points_are_the_nests_at_the_true_zero():
    cfg = ArmConfig.lab(3)
    pts = angle_bar_points(cfg)
    assert set(pts) == {"link1", "link2", "link3", "tip"}
    arm = SimulatedArm(cfg)
    arm.power_on_at((0.0, 0.0, 0.0, 0.0))
    for nest, p in pts.items():
        assert np.allclose(p, arm.true_point(nest))
    # the true geometry, not the nominal: the tip differs from nominal FK by the parameter errors
    assert abs(pts["tip"][0] - NOMINAL.reach_in) > 1e-4


@pytest.mark.parametrize("joint", [1, 2, 3, 4])
def test_correction_angle_recovers_a_rotation_about_the_nominal_axis(joint):
    cfg = ArmConfig.ideal_arm()
    arm = SimulatedArm(cfg)
    nest = dict((j, n) for j, n in INIT_ORDER)[joint]
    arm.power_on_at((0.0, 0.0, 0.0, 0.0))
    stored = arm.true_point(nest)
    q = [0.0] * 4
    q[joint - 1] = 1.7 * DEG
    arm.power_on_at(q)
    measured = arm.true_point(nest)
    assert math.isclose(correction_angle_rad(joint, measured, stored, NOMINAL), -1.7 * DEG, rel_tol=1e-9)
