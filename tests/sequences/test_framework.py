import json
import math

import pytest

from app.sequences.base import (CancelToken, Cancelled, ChartSpec, ParamsInvalid, Progress, Result, json_safe,
                                series_csv, validate_params)
from app.sequences.registry import SEQUENCES, UnknownSequence, describe_all, get_sequence, parse_params


def test_every_sequence_describes_itself_with_a_json_schema():
    described = describe_all()
    assert [d["name"] for d in described] == list(SEQUENCES)
    for d in described:
        assert d["thesis_section"] and d["description"]
        props = d["params_schema"]["properties"]
        assert props, d["name"]
        assert d["params_schema"].get("additionalProperties") is False
        json.dumps(d)
    assert {"tracker_noise", "servo_steady_state", "baseline", "encoder_initialization"} <= set(SEQUENCES)


def test_defaults_are_the_thesis_values():
    assert parse_params("tracker_noise", {}).points == 1000
    servo = parse_params("servo_steady_state", {})
    assert (servo.points, servo.interval_s) == (513, 2.0)
    base = parse_params("baseline", {})
    assert base.points_per_angle == 12
    assert [(t.joint, t.angles_deg) for t in base.tests] == [
        (1, [22.5, 0.0, -22.5]), (2, [22.5, 0.0, -22.5]), (2, [45.0, 0.0, -45.0]), (3, [22.5, 0.0, -22.5]),
        (4, [22.5, 11.25, 0.0])]
    assert parse_params("encoder_initialization", {}).tolerance_in == 0.001


@pytest.mark.parametrize("values, field", [
    ({"points": "many"}, "points"),
    ({"points": 1.5}, "points"),
    ({"points": 0}, "points"),
    ({"pionts": 10}, "pionts"),
    ({"nest": "tip"}, "nest"),
])
def test_bad_params_name_the_field(values, field):
    with pytest.raises(ParamsInvalid) as err:
        parse_params("tracker_noise", values)
    assert err.value.field == field
    assert field in str(err.value)


def test_nested_params_errors_name_the_path_and_limits_are_checked():
    with pytest.raises(ParamsInvalid) as err:
        parse_params("baseline", {"tests": [{"joint": 4, "angles_deg": [90.0]}]})
    assert err.value.field.startswith("tests.0")
    assert "joint 4" in str(err.value)
    with pytest.raises(ParamsInvalid) as err:
        parse_params("servo_steady_state", {"target_in": [1.0, 2.0]})
    assert err.value.field == "target_in"
    ok = parse_params("servo_steady_state", {"target_in": [12, 6, 2.0]})
    assert ok.target_in == [12.0, 6.0, 2.0]


def test_unknown_sequence_lists_the_known_ones():
    with pytest.raises(UnknownSequence) as err:
        get_sequence("nope")
    assert "tracker_noise" in str(err.value)


def test_params_must_be_an_object():
    with pytest.raises(ParamsInvalid):
        validate_params(get_sequence("baseline").Params, [1, 2])


def test_progress_spans_map_onto_the_parent_and_cancel_raises():
    seen = []
    token = CancelToken()
    p = Progress(lambda f, s: seen.append((round(f, 6), s)), token)
    child = p.span(0.5, 1.0, "init: ")
    child(0.5, "joint 1")
    assert seen[-1] == (0.75, "init: joint 1")
    p(2.0, "over")  # clamped
    assert seen[-1][0] == 1.0
    token.cancel()
    with pytest.raises(Cancelled):
        child(0.9, "after cancel")


def test_result_is_json_safe_and_checks_its_charts():
    r = Result({"std_in": [1e-5, float("nan")]}, {"x": [0, 1, 2], "y": [1.0, math.nan, 3.0]},
               [ChartSpec("t", "x", ("y",), "x (s)", "y (in)")])
    d = r.to_json()
    assert d["summary"]["std_in"] == [1e-5, None]
    assert d["series"]["y"] == [1.0, None, 3.0]
    json.dumps(d, allow_nan=False)
    assert Result.from_json(d).to_json() == d
    with pytest.raises(ValueError, match="no series"):
        Result({}, {"x": [1]}, [ChartSpec("t", "x", ("missing",), "", "")])
    with pytest.raises(ValueError, match="values"):
        Result({}, {"x": [1, 2], "y": [1]}, [ChartSpec("t", "x", ("y",), "", "")])


def test_series_csv_pads_short_columns():
    text = series_csv({"a": [1.0, 2.0, 3.0], "b": [0.5, None]})
    assert text.splitlines() == ["a,b", "1.0,0.5", "2.0,", "3.0,"]


def test_json_safe_converts_numpy():
    import numpy as np

    assert json_safe({"a": np.float64(1.5), "b": np.arange(2), "c": np.inf}) == {"a": 1.5, "b": [0, 1], "c": None}
