"""Kinematics of the four-joint arm: FK, the analytic Jacobian, conditioning, reachability."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.errors import InvalidInput
from sim.kinematics import (DEG, NOMINAL, ArmParameters, check_reachable, condition_number, joint_origins,
                            manipulability, perturbed, solve_ik, symmetric_eigenvalues, gram,
                            tip_and_jacobian, tip_position, tip_positions, vertical_range_in)

# A "true" arm far enough from nominal that a wrong parameter anywhere would show.
SKEWED = ArmParameters(link_lengths_in=(7.013, 5.991, 3.807), tip_length_in=3.196, tool_height_in=2.471,
                       tool_offset_in=0.118, joint_offsets_rad=(0.002, -0.003, 0.001, 0.004))


def random_poses(n: int, seed: int, params: ArmParameters = NOMINAL) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(params.joint_lower_rad, params.joint_upper_rad, size=(n, 4))


def jacobians(params: ArmParameters, Q: np.ndarray) -> np.ndarray:
    return np.array([tip_and_jacobian(params, q)[1] for q in Q])


@pytest.mark.parametrize("params", [NOMINAL, SKEWED], ids=["nominal", "skewed"])
def test_analytic_jacobian_equals_central_differences_at_2000_poses(params):
    Q = random_poses(2000, seed=1, params=params)
    h = 1e-6
    numeric = np.empty((len(Q), 3, 4))
    for j in range(4):
        step = np.zeros(4)
        step[j] = h
        numeric[:, :, j] = (tip_positions(params, Q + step) - tip_positions(params, Q - step)) / (2 * h)
    analytic = jacobians(params, Q)
    # Central differences are accurate to ~h^2 * |p'''| + eps * |p| / h, i.e. ~1e-8 in/rad here.
    assert np.max(np.abs(analytic - numeric)) < 1e-6
    # And the fast path's tip is the plain FK.
    tips = np.array([tip_and_jacobian(params, q)[0] for q in Q])
    assert np.allclose(tips, tip_positions(params, Q), rtol=0, atol=1e-12)


def test_vectorised_fk_equals_scalar_fk():
    Q = random_poses(300, seed=2, params=SKEWED)
    scalar = np.array([tip_position(SKEWED, q) for q in Q])
    assert np.allclose(tip_positions(SKEWED, Q), scalar, rtol=0, atol=1e-12)


def test_fk_at_zero_pose_is_reach_offset_height():
    assert tip_position(NOMINAL, (0, 0, 0, 0)) == pytest.approx((20.0, NOMINAL.tool_offset_in, 2.46), abs=1e-12)
    p = ArmParameters(link_lengths_in=(7.1, 5.9, 3.7), tip_length_in=3.3, tool_height_in=2.0, tool_offset_in=-0.2)
    assert tip_position(p, (0, 0, 0, 0)) == pytest.approx((20.0, -0.2, 2.0), abs=1e-12)


def test_fk_of_simple_poses():
    # Joint 1 a quarter turn: the straight arm points along +y, the offset now along -x.
    assert tip_position(NOMINAL, (math.pi / 2, 0, 0, 0)) == pytest.approx((-0.125, 20.0, 2.46), abs=1e-12)
    # Joint 4 pitches the 3.2 in tool down by +90 deg about y.
    assert tip_position(NOMINAL, (0, 0, 0, math.pi / 2)) == pytest.approx((16.8, 0.125, 2.46 - 3.2), abs=1e-12)
    # Joint offsets add to the encoder angles.
    shifted = NOMINAL.with_changes(joint_offsets_rad=(0.1, 0.0, 0.0, 0.0))
    assert tip_position(shifted, (0.2, 0, 0, 0)) == pytest.approx(tip_position(NOMINAL, (0.3, 0, 0, 0)), abs=1e-12)


def test_joint_origins_chain_ends_at_the_tip():
    q = (0.4, -0.7, 1.1, 0.3)
    pts = joint_origins(SKEWED, q)
    assert pts.shape == (6, 3)
    assert np.allclose(pts[5], tip_position(SKEWED, q), atol=1e-12)
    assert np.allclose(pts[0], 0.0) and np.allclose(pts[1], (0, 0, SKEWED.tool_height_in))
    a1 = q[0] + SKEWED.joint_offsets_rad[0]
    assert np.linalg.norm(pts[2] - pts[1]) == pytest.approx(SKEWED.link_lengths_in[0])
    assert math.atan2(pts[2][1], pts[2][0]) == pytest.approx(a1)
    assert np.linalg.norm(pts[3] - pts[2]) == pytest.approx(SKEWED.link_lengths_in[1])


def test_conditioning_matches_numpy_svd():
    Q = random_poses(500, seed=3)
    for q in Q:
        _, J = tip_and_jacobian(NOMINAL, q)
        s = np.linalg.svd(np.array(J), compute_uv=False)
        assert manipulability(J) == pytest.approx(float(np.prod(s)), rel=1e-7, abs=1e-9)
        assert condition_number(J) == pytest.approx(float(s[0] / s[-1]), rel=1e-6)
        eig = symmetric_eigenvalues(gram(J))
        assert eig == pytest.approx(sorted(np.linalg.eigvalsh(np.array(J) @ np.array(J).T), reverse=True),
                                    rel=1e-9, abs=1e-9)


def test_condition_number_grows_toward_the_stretched_out_pose():
    folded = condition_number(tip_and_jacobian(NOMINAL, (0.0, 0.9, -1.8, 0.0))[1])
    bent = condition_number(tip_and_jacobian(NOMINAL, (0.0, 0.3, -0.6, 0.0))[1])
    straight = condition_number(tip_and_jacobian(NOMINAL, (0.0, 0.0, 0.0, 0.0))[1])
    assert folded < 10 < bent < 60 < straight
    # Exactly collinear links (no tool offset): rank drops and the number is infinite.
    assert condition_number(tip_and_jacobian(NOMINAL.with_changes(tool_offset_in=0.0), (0, 0, 0, 0))[1]) > 1e6


try:
    import roboticstoolbox  # noqa: F401
    HAVE_RTB = True
except ImportError:  # pragma: no cover - it is in the test extra
    HAVE_RTB = False
needs_rtb = pytest.mark.skipif(not HAVE_RTB, reason="roboticstoolbox-python is not importable; "
                                                     "pip install '.[test]' to compare against it")


@needs_rtb
@pytest.mark.parametrize("params", [NOMINAL, SKEWED.with_changes(joint_offsets_rad=(0.0,) * 4)],
                         ids=["nominal", "skewed"])
def test_fk_and_jacobian_agree_with_roboticstoolbox(params):
    from app.bench import rtb_robot

    robot = rtb_robot(params)
    for q in random_poses(200, seed=4, params=params):
        tip, J = tip_and_jacobian(params, q)
        assert np.allclose(robot.fkine(q).t, tip, rtol=0, atol=1e-10)
        J0 = robot.jacob0(q)
        assert J0.shape == (6, 4)
        assert np.allclose(J0[:3], np.array(J), rtol=0, atol=1e-10)


def test_solve_ik_round_trip_within_limits():
    for q in random_poses(40, seed=5) * 0.6:
        target = tip_position(NOMINAL, q)
        sol = solve_ik(NOMINAL, target)
        assert sol is not None
        assert np.allclose(tip_position(NOMINAL, sol), target, atol=1e-7)
        assert all(NOMINAL.joint_lower_rad[j] <= sol[j] <= NOMINAL.joint_upper_rad[j] for j in range(4))


def test_check_reachable_returns_reachable_targets():
    assert check_reachable(NOMINAL, [12, 6, 2]) == (12.0, 6.0, 2.0)
    lo, hi = vertical_range_in(NOMINAL)
    assert lo == pytest.approx(2.46 - 3.2 * math.sin(80 * DEG)) and hi == pytest.approx(2.46 + 3.2 * math.sin(80 * DEG))


@pytest.mark.parametrize("target, words", [
    ((math.nan, 0.0, 2.0), ["target_in[0]", "finite"]),
    ((10.0, math.inf, 2.0), ["target_in[1]", "finite"]),
    ((10.0, 0.0), ["target_in", "expected 3 numbers, got 2"]),
    ((10.0, 0.0, 2.0, 1.0), ["target_in", "got 4"]),
    (("ten", 0.0, 2.0), ["target_in[0]", "str"]),
    ((25.0, 0.0, 2.0), ["target_in", "25.0000 in", "beyond the arm's reach"]),
    ((10.0, 0.0, 9.0), ["target_in", "z = 9.0000", "vertical range"]),
    # Within the radius and the z range, but the tool pitch that high leaves too short a reach.
    ((19.0, 0.0, 5.6), ["target_in", "(19.0000, 0.0000, 5.6000)", "joint limits"]),
])
def test_check_reachable_refuses_bad_targets_naming_the_value(target, words):
    with pytest.raises(InvalidInput) as err:
        check_reachable(NOMINAL, target)
    for w in words:
        assert w in str(err.value)
    assert err.value.field.startswith("target_in")


def test_parameters_refuse_bad_values_naming_the_field():
    with pytest.raises(InvalidInput, match=r"link_lengths_in\[1\]: must be finite"):
        ArmParameters(link_lengths_in=(7.0, math.nan, 3.8))
    with pytest.raises(InvalidInput, match="tool_height_in"):
        ArmParameters(tool_height_in=math.inf)
    with pytest.raises(InvalidInput, match="joint_offsets_rad: expected 4 numbers, got 3"):
        ArmParameters(joint_offsets_rad=(0.0, 0.0, 0.0))
    with pytest.raises(InvalidInput, match="link_lengths_in: link lengths must be positive"):
        ArmParameters(link_lengths_in=(7.0, -6.0, 3.8))
    with pytest.raises(InvalidInput, match=r"joint_lower_rad\[2\]"):
        ArmParameters(joint_lower_rad=(-1.0, -1.0, 3.0, -1.0))


def test_calibration_vector_round_trip():
    v = SKEWED.calibration_vector()
    assert len(v) == len(ArmParameters.CALIBRATION_NAMES) == 10
    assert NOMINAL.from_calibration_vector(v) == SKEWED


def test_perturbed_is_seeded_and_of_the_requested_size():
    a = perturbed(NOMINAL, np.random.default_rng(7), length_sigma_in=0.004)
    b = perturbed(NOMINAL, np.random.default_rng(7), length_sigma_in=0.004)
    assert a == b
    diffs = np.array([perturbed(NOMINAL, np.random.default_rng(s), 0.004).calibration_vector()
                      - NOMINAL.calibration_vector() for s in range(400)])
    assert np.std(diffs[:, :6]) == pytest.approx(0.004, rel=0.1)
