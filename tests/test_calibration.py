"""Circle fits and least-squares identification of the kinematic parameters."""

import math

import numpy as np
import pytest

from app.calibration import fit_circle, identify_parameters, parameters_from_circles
from sim.kinematics import DEG, NOMINAL, perturbed, tip_positions


def test_circle_fit_recovers_a_tilted_circle():
    rng = np.random.default_rng(3)
    center = np.array([7.0, -2.0, 2.5])
    normal = np.array([0.1, 0.2, 1.0])
    normal /= np.linalg.norm(normal)
    u = np.cross(normal, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    t = np.linspace(-0.6, 0.7, 40)  # an arc, as a joint sweeps only part of a turn
    pts = center + 13.0 * (np.outer(np.cos(t), u) + np.outer(np.sin(t), v))
    pts += rng.normal(0, 1e-5, pts.shape)
    c = fit_circle(pts)
    assert np.allclose(c.center_in, center, atol=1e-3)
    assert abs(c.radius_in - 13.0) < 1e-3
    assert abs(abs(c.normal @ normal) - 1.0) < 1e-6
    assert c.rms_residual_in < 3e-5


def test_circle_fit_needs_three_points():
    with pytest.raises(ValueError):
        fit_circle([[0, 0, 0], [1, 0, 0]])


def _sweep(params, joint, angles):
    Q = np.zeros((len(angles), 4))
    Q[:, joint - 1] = angles
    return tip_positions(params, Q)


def test_thesis_circle_method_recovers_link_lengths():
    true = perturbed(NOMINAL, np.random.default_rng(7), length_sigma_in=0.01)
    angles = np.linspace(-30, 30, 25) * DEG
    circles = {j: fit_circle(_sweep(true, j, angles)) for j in (1, 2, 3, 4)}
    got = parameters_from_circles(NOMINAL, circles)
    assert np.allclose(got.link_lengths_in, true.link_lengths_in, atol=2e-3)
    assert got.tip_length_in == pytest.approx(true.tip_length_in, abs=1e-6)
    assert got.tool_height_in == pytest.approx(true.tool_height_in, abs=1e-6)


def test_least_squares_identifies_every_geometric_parameter():
    rng = np.random.default_rng(11)
    true = perturbed(NOMINAL, rng, length_sigma_in=0.01, offset_sigma_rad=2e-4)
    Q = np.column_stack([rng.uniform(-1.0, 1.0, 60), rng.uniform(-1.5, 1.5, 60),
                         rng.uniform(-1.5, 1.5, 60), rng.uniform(-0.8, 0.8, 60)])
    P = tip_positions(true, Q) + rng.normal(0, 5e-5, (60, 3))
    ident = identify_parameters(NOMINAL, Q, P)
    assert ident.rms_before_in > 5e-3
    assert ident.rms_after_in < 1.5e-4
    assert np.allclose(ident.params.calibration_vector(), true.calibration_vector(), atol=5e-4)
    assert len(ident.names) == len(ident.deltas) == 10
    # Held-out poses: the identified model predicts the true arm.
    Q2 = Q[:10] * 0.7
    err = np.linalg.norm(tip_positions(ident.params, Q2) - tip_positions(true, Q2), axis=1)
    assert err.max() < 2e-4
    assert math.isfinite(ident.max_after_in)


def test_identification_refuses_too_few_poses():
    with pytest.raises(ValueError, match="at least 8"):
        identify_parameters(NOMINAL, np.zeros((3, 4)), np.zeros((3, 3)))
