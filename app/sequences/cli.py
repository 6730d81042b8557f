"""`wingbox run SEQUENCE [--param name=value ...] --out DIR [--seed N]`.

Runs one sequence offline, on a fresh simulated lab stepped as fast as the CPU goes, with a
progress bar on stderr; writes result.json, data.csv and one PNG per chart into DIR and prints
the summary as JSON on stdout. A --param value is read as JSON when it parses (numbers, true,
lists such as [10, 8, 2.46]) and as a string otherwise. Kept light: sequences, numpy and
matplotlib are imported only to run.
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

USAGE_ERROR = 2


def add_run_parser(sub) -> None:
    p = sub.add_parser("run", help="run a lab test sequence offline and write its results",
                       description="Run a lab test sequence offline on a fresh simulated lab and write "
                                   "result.json, data.csv and one PNG per chart.")
    p.add_argument("sequence", nargs="?", help="sequence name (see --list)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a parameter (repeatable); VALUE is JSON (e.g. 513, true, [10,8,2.46]) or a string")
    p.add_argument("--out", type=Path, help="directory for result.json, data.csv and the chart PNGs")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated lab (default 0)")
    p.add_argument("--list", action="store_true", help="list the sequences and their parameters, then exit")
    p.add_argument("--no-charts", action="store_true", help="skip the PNGs (faster)")
    p.add_argument("--all", action="store_true", help="run the whole campaign (every sequence, defaults) into "
                                                      "--out DIR, one folder each, with one progress bar")
    p.set_defaults(func=_run)


class UsageError(Exception):
    pass


def parse_param_args(items: list[str]) -> dict:
    """['a=1', 'b=[1,2]', 'c=base2'] -> {'a': 1, 'b': [1, 2], 'c': 'base2'}."""
    values = {}
    for item in items:
        name, sep, raw = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"--param {item!r}: expected NAME=VALUE")
        try:
            values[name] = json.loads(raw)
        except json.JSONDecodeError:
            values[name] = raw
    return values


class ProgressBar:
    """A one-line text progress bar on a stream (redrawn at most every 0.1 s)."""

    def __init__(self, stream=None, width: int = 30):
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self._last = 0.0
        self._t0 = time.perf_counter()
        self._tty = getattr(stream, "isatty", lambda: False)()

    def __call__(self, fraction: float, step: str) -> None:
        now = time.perf_counter()
        if now - self._last < 0.1 and fraction < 1.0:
            return
        self._last = now
        filled = int(round(fraction * self.width))
        line = f"[{'#' * filled}{'.' * (self.width - filled)}] {fraction * 100:5.1f}% {now - self._t0:6.1f}s {step}"
        if self._tty:
            self.stream.write("\r" + line[:160].ljust(160))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self._tty:
            self.stream.write("\n")
            self.stream.flush()


def slug(text: str) -> str:
    text = re.sub(r"-(?=\d)", "m", text.lower().replace("+", "p"))  # signs of angles kept: +45 p45, -45 m45
    return re.sub(r"[^a-z0-9]+", "_", text).strip("_")[:80] or "chart"


def write_outputs(out: Path, result, meta: dict, charts: bool = True) -> list[Path]:
    """result.json (meta + result), data.csv and one PNG per chart; returns the files written."""
    from .base import series_csv

    out.mkdir(parents=True, exist_ok=True)
    written = []
    (out / "result.json").write_text(json.dumps({**meta, **result.to_json()}, indent=1, allow_nan=False))
    written.append(out / "result.json")
    (out / "data.csv").write_text(series_csv(result.series))
    written.append(out / "data.csv")
    if charts:
        from .plots import save_chart_png

        used = set()
        for i, chart in enumerate(result.charts, 1):
            name = f"{i:02d}_{slug(chart.title)}.png"
            while name in used:
                name = f"{i:02d}_{slug(chart.title)}_{len(used)}.png"
            used.add(name)
            save_chart_png(chart, result.series, out / name)
            written.append(out / name)
    return written


def _list() -> int:
    from .registry import describe_all

    for d in describe_all():
        print(f"{d['name']}  ({d['thesis_section']})  {d['description']}")
        for pname, schema in d["params_schema"].get("properties", {}).items():
            default = schema.get("default")
            shown = json.dumps(default) if default is not None and len(json.dumps(default)) < 60 else "..."
            print(f"    {pname} = {shown}   {schema.get('description', '')}")
    return 0


def _run(args) -> int:
    if args.list:
        return _list()
    if args.all:
        if args.sequence or args.param or args.out is None or args.seed < 0:
            print("wingbox run --all: give --out DIR (and optionally --seed N, --no-charts), no sequence or "
                  "--param", file=sys.stderr)
            return USAGE_ERROR
        from .campaign import run_all_command

        return run_all_command(args.out, args.seed, charts=not args.no_charts)
    from .base import ParamsInvalid, execute
    from .registry import UnknownSequence, get_sequence, parse_params
    from .station import OfflineStation

    try:
        if not args.sequence:
            raise UsageError("name a sequence (wingbox run --list shows them)")
        if args.out is None:
            raise UsageError("--out DIR is required")
        if args.seed < 0:
            raise UsageError("--seed must be a non-negative whole number")
        sequence = get_sequence(args.sequence)
        raw = parse_param_args(args.param)
        params = parse_params(args.sequence, raw)
    except (UsageError, UnknownSequence, ParamsInvalid) as exc:
        print(f"wingbox run: {exc}", file=sys.stderr)
        return USAGE_ERROR
    bar = ProgressBar()
    t0 = time.perf_counter()
    station = OfflineStation(seed=args.seed)
    try:
        result = execute(sequence, station, params, bar)
    except KeyboardInterrupt:
        bar.close()
        print("wingbox run: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        bar.close()
        print(f"wingbox run: {args.sequence} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    elapsed = time.perf_counter() - t0
    bar.close()
    meta = {"sequence": args.sequence, "mode": "offline", "seed": args.seed,
            "params": params.model_dump(mode="json"), "elapsed_s": elapsed, "arm_time_s": station.state().t_s}
    files = write_outputs(args.out, result, meta, charts=not args.no_charts)
    print(f"{args.sequence}: {elapsed:.2f} s for {meta['arm_time_s']:.0f} s of arm time; wrote "
          f"{len(files)} files to {args.out}", file=sys.stderr)
    print(json.dumps(result.summary))
    return 0
