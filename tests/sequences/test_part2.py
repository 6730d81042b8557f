"""The thesis's experiments (3.4.1-3.4.3), the calibration and the campaign, on fresh simulated labs.

Sizes are cut where they only cost time (fewer trials, points and intervals than the thesis);
the behaviour each test checks does not depend on them.
"""

import json
import math
import os

import numpy as np
import pytest

from app.controller import ControllerSettings
from app.sequences.base import Progress, execute
from app.sequences.field_of_motion import (FieldOfMotionParams, Segment, average_trials, measure_field_of_motion)
from app.sequences.registry import SEQUENCES, get_sequence, parse_params
from app.sequences.spatial_update import line_deviation
from app.sequences.station import OfflineStation
from sim.arm import ArmConfig
from sim.kinematics import DEG, NOMINAL, ArmParameters, tip_and_jacobian, tip_position

PART2 = ("field_of_motion", "single_jacobian", "spatial_update", "kinematic_calibration")


def run(name, seed=0, **params):
    station = OfflineStation(seed=seed)
    steps = []
    result = execute(get_sequence(name), station, parse_params(name, params), lambda f, s: steps.append((f, s)))
    fractions = [f for f, _ in steps]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    json.dumps(result.to_json(), allow_nan=False)  # what the API and the CLI write
    return result, station


def test_every_part2_sequence_is_registered_with_the_thesis_sizes_as_defaults():
    assert set(PART2) <= set(SEQUENCES)
    fom = parse_params("field_of_motion", {})
    assert (fom.trials, fom.quiet_s, fom.trigger_spacing_in) == (8, 10.0, 0.01)
    sj = parse_params("single_jacobian", {})
    assert (sj.iterations, sj.first_desired_in, sj.shrink_fraction) == (100, [10.0, 8.0, 2.46], 0.1)
    su = parse_params("spatial_update", {})
    assert su.intervals_in[0] == 0.006 and su.intervals_in[-1] == 6.0 and len(su.intervals_in) == 23
    assert {0.5, 1.0, 2.0} <= set(su.intervals_in)
    assert parse_params("kinematic_calibration", {}).sweeps_per_joint == 5


@pytest.mark.parametrize("name, values, field", [
    ("field_of_motion", {"far_row_in": [[19.0, 5.0]]}, "far_row_in.0"),
    ("field_of_motion", {"calibration_vector": [1.0, 2.0]}, "calibration_vector"),
    ("field_of_motion", {"calibration_vector": [7.0, 6.0, -3.8, 3.2, 2.46, 0.125, 0, 0, 0, 0]}, "calibration_vector"),
    ("spatial_update", {"intervals_in": [0.5, -1.0]}, "params"),
    ("spatial_update", {"holdings": ["both"]}, "holdings.0"),
    ("spatial_update", {"run_s": 5.0, "window_s": 10.0}, "params"),
    ("single_jacobian", {"initial_pose_deg": [0, 0, 0]}, "initial_pose_deg"),
])
def test_bad_parameters_are_refused_naming_the_field(name, values, field):
    from app.sequences.base import ParamsInvalid

    with pytest.raises(ParamsInvalid) as err:
        parse_params(name, values)
    assert err.value.field == field


# -- 3.4.2 --------------------------------------------------------------------------------------
def test_single_jacobian_error_falls_quickly_as_the_distance_shrinks():
    result, station = run("single_jacobian")
    s = result.summary
    d, e = np.array(s["distance_in"]), np.array(s["error_in"])
    assert len(d) == len(e) == 100
    assert d[0] == pytest.approx(5.87, abs=0.05)  # the documented pose: P_0 ~6 in from [10, 8, 2.46]
    assert 0.5 < e[0] < 2.5  # thesis: ~1.25 in at ~6 in
    assert np.allclose(d[1:] / d[:-1], 0.9)  # equation 3.5
    assert np.all(np.diff(e) < 0)  # error falls with the distance...
    assert e[-1] < 1e-6 < d[-1]  # ...much faster than the distance: second order
    small = d < 0.5
    assert np.allclose(e[small] / d[small] ** 2, s["error_over_distance_squared_per_in"], rtol=0.2)
    assert station.state().t_s < 0.05  # pure kinematics: the arm did not move
    # One step, computed independently with numpy's pseudo-inverse, matches the first point.
    q0 = np.array(s["initial_pose_deg"]) * DEG
    p0, J = tip_and_jacobian(NOMINAL, q0)
    q1 = q0 + np.linalg.pinv(np.array(J)) @ (np.array([10.0, 8.0, 2.46]) - np.array(p0))
    assert np.linalg.norm(np.array(tip_position(NOMINAL, q1)) - [10.0, 8.0, 2.46]) == pytest.approx(e[0], rel=1e-9)
    assert len(result.charts) == 2


# -- 3.4.1 --------------------------------------------------------------------------------------
def _segment(t, x, target=(1.0, 0.0, 0.0), trial=0):
    t = np.asarray(t, dtype=float)
    pts = np.column_stack([x, np.zeros(len(t)), np.zeros(len(t))])
    return Segment("far", 0, trial, np.asarray(target), t, pts, float(t[-1]) + 10.0, pts[-1], np.zeros(4), False)


def test_trials_are_interpolated_to_the_trial_with_the_fewest_points_and_averaged():
    a = _segment([0.0, 1.0, 2.0, 3.0], [0.0, 0.5, 0.75, 0.875])
    b = _segment([0.0, 2.0, 4.0], [0.0, 0.6, 0.9], trial=1)  # fewest points: the base
    avg = average_trials([a, b])
    assert avg.t_s.tolist() == [0.0, 2.0, 4.0]
    assert avg.cutoff_s == b.cutoff_s
    # relative x = commanded - measured; trial a at t = 4 holds its last value (0.875)
    expected = np.mean([[1.0, 0.25, 0.125], [1.0, 0.4, 0.1]], axis=0)
    assert np.allclose(avg.relative_in[:, 0], expected)


@pytest.fixture(scope="module")
def field_of_motion_small():
    params = dict(trials=2, far_row_in=[[19.0, 5.0, 2.46], [19.0, 0.0, 2.46]],
                  near_row_in=[[10.5, 4.0, 2.46], [10.5, 0.0, 2.46]])
    return run("field_of_motion", **params)


def test_field_of_motion_steady_state_error_is_the_thesis_order(field_of_motion_small):
    result, station = field_of_motion_small
    s = result.summary
    assert s["moves"] == 8 and s["timed_out"] == 0
    for part in (s, s["far"], s["near"]):
        assert 3e-3 < part["mean_steady_state_error_in"] < 5e-2  # thesis: ~1e-2 in
    assert len(s["far"]["points"]) == len(s["near"]["points"]) == 2
    # The ideal arm follows the same path within the kinematic error (thesis: ~1e-2 in).
    assert 1e-3 < s["deviation_from_simulation_rms_in"] < 5e-2
    # The last distance-triggered point stops up to 0.01 in short of the rest position.
    assert s["mean_last_triggered_point_error_in"] > s["mean_steady_state_error_in"]
    # Charts like 3.9-3.12: the schematic, x and y per point, the error per row.
    assert len(result.charts) == 1 + 2 * 4 + 2
    sim = np.array(result.series["far_p1_x_simulated_in"], dtype=float)
    assert np.isfinite(sim).sum() > 100


def test_field_of_motion_cuts_each_move_off_after_10_s_without_a_tracker_point():
    station = OfflineStation(seed=2)
    from app.sequences.encoder_initialization import initialize_encoders

    initialize_encoders(station, Progress())
    params = FieldOfMotionParams(trials=1, far_row_in=[[19.0, 2.5, 2.46]], near_row_in=[[10.5, -2.0, 2.46]],
                                 initialize_encoders=False, simulate=False)
    data = measure_field_of_motion(station, params, Progress())
    for seg in data.segments:
        assert len(seg.t_s) > 100  # a point every 0.01 in over a move of inches
        assert np.all(np.linalg.norm(np.diff(seg.points_in, axis=0), axis=1) < 0.0105)
        assert seg.cutoff_s == pytest.approx(seg.t_s[-1] + 10.0, abs=0.03)
        # the move had finished: the final reading is within the kinematic error of the target
        assert np.linalg.norm(seg.error_in) < 0.05


def test_field_of_motion_with_the_true_parameters_in_the_controller_is_far_more_accurate():
    seed = 0
    true = ArmConfig.lab(seed).true
    station = OfflineStation(seed=seed)
    before = station.parameters()
    result = execute(get_sequence("field_of_motion"), station, parse_params("field_of_motion", {
        "trials": 1, "far_row_in": [[19.0, 0.0, 2.46]], "near_row_in": [[10.5, 0.0, 2.46]], "simulate": False,
        "calibration_vector": true.calibration_vector().tolist()}))
    assert result.summary["mean_steady_state_error_in"] < 2e-3  # the sag and the initialization remain
    assert result.summary["kinematic_parameters"] == "given"
    assert station.parameters() == before  # the controller's own parameters are back


# -- 3.4.3 --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def spatial_small():
    return run("spatial_update", intervals_in=[0.02, 0.5, 2.0], gain_sweep_intervals_in=[1.0],
               gain_sweep_gains=[0.005, 0.02])


def test_line_tracking_stays_good_at_half_an_inch(spatial_small):
    result, _ = spatial_small
    s = result.summary
    assert s["intervals_in"] == [0.02, 0.5, 2.0]
    assert len(s["max_line_deviation_in"]) == len(s["final_error_in"]) == 3
    length = s["move_length_in"]
    for holding in ("velocity", "inverse"):
        dev = dict(zip(s["intervals_in"], s["by_holding"][holding]["max_line_deviation_in"]))
        assert dev[0.5] < 0.02 * length  # thesis: minimal deviation even at 0.5 in
        assert dev[0.02] < dev[0.5]


def test_holding_the_velocity_command_produces_a_bounce_that_grows_with_the_interval(spatial_small):
    result, station = spatial_small
    s = result.summary
    assert s["bounce_holding"] == "velocity"
    amp = s["by_holding"]["velocity"]["bounce_amplitude_in"]
    assert amp[0] < amp[1] < amp[2]
    assert amp[2] > 0.3  # inches, around the target (thesis: visible to the naked eye)
    # Holding only the inverse Jacobian converges, at every interval.
    assert max(s["by_holding"]["inverse"]["bounce_amplitude_in"]) < 5e-3
    assert max(s["by_holding"]["inverse"]["final_error_fk_in"]) < 5e-3
    assert s["final_error_in"] == s["by_holding"]["velocity"]["final_error_in"]
    assert "velocity" in s["answer"]
    assert station.settings() == ControllerSettings()  # the run put the settings back


def test_the_gain_sets_how_fast_the_tip_bounces_not_how_far(spatial_small):
    result, _ = spatial_small
    sweep = result.summary["gain_sweep"]["velocity"]["1"]
    assert sweep["gains"] == [0.005, 0.02]
    amp, speed = sweep["bounce_amplitude_in"], sweep["window_speed_in_s"]
    assert max(amp) / min(amp) < 1.5
    assert speed[1] / speed[0] > 2.5


def test_line_deviation_is_the_distance_from_the_infinite_line():
    d = line_deviation([[0.0, 1.0, 0.0], [5.0, -2.0, 0.0], [12.0, 0.0, 3.0]], [0.0, 0.0, 0.0], [10.0, 0.0, 0.0])
    assert np.allclose(d, [1.0, 2.0, 3.0])


# -- calibration ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def calibration_small():
    return run("kinematic_calibration", sweeps_per_joint=2, field_of_motion_trials=1,
               identification_x_in=[10.0, 13.0, 16.0, 18.8], identification_y_in=[-4.0, 0.0, 4.0],
               reading_points=5)


def test_calibration_cuts_the_field_of_motion_error_tenfold(calibration_small):
    result, _ = calibration_small
    s = result.summary
    assert 5e-3 < s["error_before_in"] < 5e-2  # thesis: ~1e-2 in
    assert s["error_after_in"] < s["error_before_in"] / 10
    assert s["error_after_in"] < 1e-3
    assert s["improvement_factor"] == pytest.approx(s["error_before_in"] / s["error_after_in"])
    # The thesis's circle fits alone already help; least squares does better, also on the
    # final points of the field-of-motion moves, which it never saw.
    r = s["fk_residuals"]
    for where in ("identification_poses", "field_of_motion_final_points"):
        assert r["identified"][where]["rms_in"] < r["circle_fit"][where]["rms_in"] < r["controller"][where]["rms_in"]


def test_identified_parameters_are_closer_to_the_truth_and_round_trip(calibration_small):
    result, station = calibration_small
    s = result.summary
    vector = s["identified_parameters"]["calibration_vector"]
    assert s["identified_parameters"]["names"] == list(ArmParameters.CALIBRATION_NAMES)
    params = station.parameters().from_calibration_vector(vector)
    assert params.calibration_vector().tolist() == vector
    true = station.lab.arm.config.true.calibration_vector()
    nominal = NOMINAL.calibration_vector()
    lengths = slice(0, 6)
    assert np.abs(np.array(vector)[lengths] - true[lengths]).max() < 1e-3
    assert np.abs(np.array(vector)[lengths] - true[lengths]).max() < np.abs(nominal[lengths] - true[lengths]).max()
    assert station.parameters() == NOMINAL  # applying them is the operator's decision
    for j in ("1", "2", "3", "4"):
        c = s["circle_fit"]["circles"][j]
        assert c["sweeps"] == 2 and c["rms_residual_in"] < 5e-3


# -- the campaign ---------------------------------------------------------------------------------
def test_campaign_runs_sequences_in_workers_with_one_progress(tmp_path):
    from app.sequences.campaign import run_campaign

    seen = []
    result = run_campaign(tmp_path, lambda f, s: seen.append((f, s)), seed=0,
                          names=["single_jacobian", "tracker_noise", "encoder_initialization"])
    assert result.ok and result.workers == min(2, os.cpu_count() or 1)
    assert set(result.summaries) == {"single_jacobian", "tracker_noise", "encoder_initialization"}
    assert len(result.summaries["single_jacobian"]["error_in"]) == 100
    assert result.outcomes["encoder_initialization"].arm_time_s > 1.0
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions) and fractions[-1] == pytest.approx(1.0)
    saved = json.loads((tmp_path / "campaign.json").read_text())
    assert saved["sequences"]["tracker_noise"]["status"] == "done"
    assert (tmp_path / "single_jacobian" / "result.json").exists()
    assert list((tmp_path / "single_jacobian").glob("*.png"))
    assert result.total_s > 0


def test_campaign_refuses_an_unknown_sequence_before_starting(tmp_path):
    from app.sequences.campaign import run_campaign
    from app.sequences.registry import UnknownSequence

    with pytest.raises(UnknownSequence):
        run_campaign(tmp_path, names=["single_jacobian", "no_such_sequence"])
    assert not (tmp_path / "campaign.json").exists()


def test_wingbox_run_all_runs_the_registry_with_one_progress_bar(tmp_path, monkeypatch, capsys):
    from app.cli import main
    from app.sequences import registry

    # The workers look the names up in their own registry; the parent decides which run.
    monkeypatch.setattr(registry, "SEQUENCES", {n: registry.SEQUENCES[n] for n in ("single_jacobian",
                                                                                     "tracker_noise")})
    assert main(["run", "--all", "--out", str(tmp_path), "--no-charts"]) == 0
    out = capsys.readouterr()
    printed = json.loads(out.out)
    assert set(printed["summaries"]) == {"single_jacobian", "tracker_noise"}
    assert "100.0%" in out.err
    assert not list((tmp_path / "tracker_noise").glob("*.png"))
    assert math.isfinite(printed["total_s"])


@pytest.mark.parametrize("argv", [["run", "--all"], ["run", "baseline", "--all", "--out", "x"],
                                  ["run", "--all", "--out", "x", "--param", "points=3"]])
def test_wingbox_run_all_refuses_a_sequence_name_params_or_no_out(argv, capsys):
    from app.cli import main

    assert main(argv) == 2
    assert "--all" in capsys.readouterr().err
