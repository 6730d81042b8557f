import json

from app.cli import main
from app.sequences.cli import parse_param_args


def test_wingbox_run_writes_json_csv_and_a_png_per_chart(tmp_path, capsys):
    out = tmp_path / "noise"
    rc = main(["run", "tracker_noise", "--param", "points=300", "--param", "nest=base3", "--out", str(out),
               "--seed", "4"])
    assert rc == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out.strip().splitlines()[-1])
    assert summary["points"] == 300 and summary["nest"] == "base3"
    assert "%" in captured.err  # the progress bar
    saved = json.loads((out / "result.json").read_text())
    assert saved["seed"] == 4 and saved["params"] == {"nest": "base3", "points": 300}
    assert saved["summary"] == summary
    pngs = sorted(out.glob("*.png"))
    assert len(pngs) == len(saved["charts"]) == 2
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    lines = (out / "data.csv").read_text().splitlines()
    assert lines[0].split(",")[:2] == ["point", "x_in"] and len(lines) == 301


def test_unknown_sequence_or_bad_param_exits_2_with_a_clear_message(tmp_path, capsys):
    assert main(["run", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown sequence 'nope'" in capsys.readouterr().err
    assert main(["run", "tracker_noise", "--param", "points=-3", "--out", str(tmp_path)]) == 2
    assert "points" in capsys.readouterr().err
    assert main(["run", "tracker_noise", "--param", "colour=red", "--out", str(tmp_path)]) == 2
    assert "colour: unknown parameter" in capsys.readouterr().err
    assert main(["run", "tracker_noise", "--param", "points", "--out", str(tmp_path)]) == 2
    assert "NAME=VALUE" in capsys.readouterr().err
    assert main(["run", "tracker_noise"]) == 2
    assert "--out" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_param_values_are_json_or_strings():
    assert parse_param_args(["a=1", "b=[10, 8, 2.46]", "c=base2", "d=true", "e=1.5"]) == {
        "a": 1, "b": [10, 8, 2.46], "c": "base2", "d": True, "e": 1.5}


def test_list_shows_every_sequence(capsys):
    assert main(["run", "--list"]) == 0
    text = capsys.readouterr().out
    for name in ("tracker_noise", "servo_steady_state", "baseline", "encoder_initialization"):
        assert name in text
