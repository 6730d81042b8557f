"""The whole campaign: every registered sequence, offline, at the thesis's sizes, in parallel workers.

`run_campaign(out_dir, progress, seed)` runs each sequence of the registry with its default
parameters on its own fresh simulated lab (the same seed for each, as `wingbox run` would), in
worker processes, and reports one combined progress. Each worker writes its sequence's
result.json, data.csv and chart PNGs into out_dir/<sequence>/ (the files `wingbox run` writes);
out_dir/campaign.json gets every summary and the timings. Used by `wingbox run --all --out DIR`
and `wingbox bench --campaign`.

Why processes, and how many: the simulation is pure Python, so threads would share one core.
Two long-lived workers (the machine has 2 cores) take sequences from a queue, longest first
(by the CPU time each took here, COST_HINT_S), so the short ones fill in behind the long ones. The
workers start from the forkserver (spawn where there is none), never from a fork of the caller,
which may be the threaded console server. A sequence that fails is reported as failed with its
error; the others go on.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import queue as queue_module
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

# CPU seconds each sequence took here at its defaults, charts included (measured one at a time),
# for the order and the progress weights; only their ratios matter.
COST_HINT_S = {"spatial_update": 10.7, "field_of_motion": 9.1, "kinematic_calibration": 6.0, "baseline": 6.3,
               "servo_steady_state": 3.7, "encoder_initialization": 0.3, "tracker_noise": 0.3,
               "single_jacobian": 0.3}
DEFAULT_COST_S = 3.0
PROGRESS_SEND_INTERVAL_S = 0.1


@dataclass
class SequenceOutcome:
    name: str
    status: str  # "done" or "failed"
    summary: dict | None = None
    error: str | None = None
    elapsed_s: float = 0.0  # wall time in its worker, outputs included
    arm_time_s: float = 0.0
    files: list[str] = field(default_factory=list)
    cpu_s: float = 0.0  # CPU time of its worker for it, outputs included
    worker: int = 0  # the worker's process id

    def to_json(self) -> dict:
        return {"status": self.status, "summary": self.summary, "error": self.error, "elapsed_s": self.elapsed_s,
                "arm_time_s": self.arm_time_s, "cpu_s": self.cpu_s, "files": self.files}


@dataclass
class CampaignResult:
    outcomes: dict[str, SequenceOutcome]
    total_s: float
    workers: int
    seed: int

    @property
    def summaries(self) -> dict[str, dict | None]:
        return {name: o.summary for name, o in self.outcomes.items()}

    @property
    def cpu_s(self) -> float:
        return sum(o.cpu_s for o in self.outcomes.values())

    @property
    def busiest_worker_cpu_s(self) -> float:
        """CPU time of the busiest worker: the campaign's length on cores it has to itself."""
        per: dict[int, float] = {}
        for o in self.outcomes.values():
            per[o.worker] = per.get(o.worker, 0.0) + o.cpu_s
        return max(per.values(), default=0.0)

    @property
    def ok(self) -> bool:
        return all(o.status == "done" for o in self.outcomes.values())

    def to_json(self) -> dict:
        return {"total_s": self.total_s, "workers": self.workers, "seed": self.seed, "cpu_s": self.cpu_s,
                "busiest_worker_cpu_s": self.busiest_worker_cpu_s,
                "sequences": {name: o.to_json() for name, o in self.outcomes.items()}}


def _worker(tasks, events, seed: int, out_dir: str | None, charts: bool) -> None:
    """A worker process: run sequences from `tasks` until None; send progress and outcomes to `events`."""
    from .base import execute
    from .cli import write_outputs
    from .registry import get_sequence, parse_params
    from .station import OfflineStation

    while True:
        name = tasks.get()
        if name is None:
            return
        t0, c0 = time.perf_counter(), time.process_time()
        last = [0.0]

        def report(fraction: float, step: str, name=name) -> None:
            now = time.monotonic()
            if now - last[0] >= PROGRESS_SEND_INTERVAL_S or fraction >= 1.0:
                last[0] = now
                events.put(("progress", name, fraction, step))

        try:
            sequence = get_sequence(name)
            params = parse_params(name, {})
            station = OfflineStation(seed=seed)
            result = execute(sequence, station, params, report)
            arm_time = station.state().t_s
            files = []
            if out_dir is not None:
                meta = {"sequence": name, "mode": "offline", "seed": seed, "params": params.model_dump(mode="json"),
                        "elapsed_s": time.perf_counter() - t0, "arm_time_s": arm_time}
                files = [str(p) for p in write_outputs(Path(out_dir) / name, result, meta, charts=charts)]
            events.put(("done", name, result.summary, time.perf_counter() - t0, arm_time, files,
                        time.process_time() - c0, os.getpid()))
        except BaseException as exc:  # one failed sequence must not stop the campaign
            detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
            events.put(("failed", name, detail, time.perf_counter() - t0, time.process_time() - c0, os.getpid()))
            if isinstance(exc, KeyboardInterrupt):
                return


PRELOAD = ["app.sequences.registry", "app.sequences.cli", "app.sequences.plots", "matplotlib"]


def _context():
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        # Imported once in the fork server, so each worker starts with them loaded (no effect if
        # the server already runs, e.g. started by the run manager).
        ctx.set_forkserver_preload(PRELOAD)
        return ctx
    return multiprocessing.get_context("spawn")


def campaign_order(names) -> list[str]:
    """Longest first, so the short sequences fill in behind the long ones."""
    return sorted(names, key=lambda n: -COST_HINT_S.get(n, DEFAULT_COST_S))


def run_campaign(out_dir: Path | str | None, progress: Callable[[float, str], None] | None = None, seed: int = 0,
                 workers: int | None = None, charts: bool = True, names: list[str] | None = None
                 ) -> CampaignResult:
    """Run every registered sequence (or `names`) offline with default parameters; see the module doc."""
    from .registry import SEQUENCES, UnknownSequence

    names = list(SEQUENCES) if names is None else list(names)
    for n in names:
        if n not in SEQUENCES:
            raise UnknownSequence(n)
    workers = max(1, min(workers or min(2, os.cpu_count() or 1), len(names)))
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
    weights = {n: COST_HINT_S.get(n, DEFAULT_COST_S) for n in names}
    total_weight = sum(weights.values())
    fractions = {n: 0.0 for n in names}
    outcomes: dict[str, SequenceOutcome] = {}

    def overall() -> float:
        return sum(weights[n] * f for n, f in fractions.items()) / total_weight

    ctx = _context()
    tasks, events = ctx.Queue(), ctx.Queue()
    for n in campaign_order(names):
        tasks.put(n)
    for _ in range(workers):
        tasks.put(None)
    t0 = time.perf_counter()
    procs = [ctx.Process(target=_worker, args=(tasks, events, seed, None if out_dir is None else str(out_dir), charts),
                         daemon=True) for _ in range(workers)]
    for p in procs:
        p.start()
    if progress is not None:
        progress(0.0, f"{len(names)} sequences on {workers} workers")
    try:
        while len(outcomes) < len(names):
            try:
                event = events.get(timeout=0.5)
            except queue_module.Empty:
                if not any(p.is_alive() for p in procs):
                    for n in names:  # a worker died without a word (killed, out of memory)
                        if n not in outcomes:
                            outcomes[n] = SequenceOutcome(n, "failed", error="its worker process died")
                    break
                continue
            kind, name = event[0], event[1]
            if kind == "progress":
                fractions[name] = event[2]
                if progress is not None:
                    progress(overall(), f"{name}: {event[3]}")
            elif kind == "done":
                _, _, summary, elapsed, arm_time, files, cpu, pid = event
                outcomes[name] = SequenceOutcome(name, "done", summary, None, elapsed, arm_time, files, cpu, pid)
                fractions[name] = 1.0
                if progress is not None:
                    progress(overall(), f"{name}: done in {elapsed:.1f} s ({len(outcomes)} of {len(names)})")
            else:
                _, _, detail, elapsed, cpu, pid = event
                outcomes[name] = SequenceOutcome(name, "failed", None, detail, elapsed, cpu_s=cpu, worker=pid)
                fractions[name] = 1.0
                if progress is not None:
                    progress(overall(), f"{name}: FAILED: {detail}")
    finally:
        for p in procs:
            p.join(timeout=5.0)
            if p.is_alive():
                p.terminate()
                p.join(timeout=5.0)
    total = time.perf_counter() - t0
    result = CampaignResult({n: outcomes[n] for n in names}, total, workers, seed)
    if out_dir is not None:
        (Path(out_dir) / "campaign.json").write_text(json.dumps(result.to_json(), indent=1, allow_nan=False))
    return result


# -- `wingbox run --all` and `wingbox bench --campaign` ---------------------------------------------
def format_outcomes(result: CampaignResult) -> str:
    lines = [f"{'sequence':24s} {'status':7s} {'wall s':>7s} {'cpu s':>7s} {'arm s':>7s}"]
    for name, o in result.outcomes.items():
        lines.append(f"{name:24s} {o.status:7s} {o.elapsed_s:7.1f} {o.cpu_s:7.1f} {o.arm_time_s:7.0f}"
                     + (f"  {o.error}" if o.error else ""))
    lines.append(f"campaign: {result.total_s:.1f} s on {result.workers} workers ({result.cpu_s:.1f} s of CPU, "
                 f"{result.busiest_worker_cpu_s:.1f} s in the busiest worker)")
    return "\n".join(lines)


def run_all_command(out: Path, seed: int, charts: bool = True) -> int:
    """`wingbox run --all --out DIR`: the campaign with one progress bar; summaries as JSON on stdout."""
    import sys

    from .cli import ProgressBar

    bar = ProgressBar()
    try:
        result = run_campaign(out, bar, seed=seed, charts=charts)
    except KeyboardInterrupt:
        bar.close()
        print("wingbox run --all: interrupted", file=sys.stderr)
        return 130
    bar.close()
    print(format_outcomes(result), file=sys.stderr)
    print(f"wrote {out}/campaign.json and one folder per sequence", file=sys.stderr)
    print(json.dumps({"total_s": result.total_s, "summaries": result.summaries}))
    return 0 if result.ok else 1


def bench_campaign(seed: int = 0) -> dict:
    """campaign_s: the whole campaign as `wingbox run --all` runs it (charts included), into a temp dir."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="wingbox-campaign-") as tmp:
        result = run_campaign(Path(tmp), None, seed=seed)
    return {"campaign_s": result.total_s, "workers": result.workers, "cpu_count": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0], "all_done": result.ok,
            # On cores of its own the campaign would take about the busiest worker's CPU time:
            # quoted beside campaign_s because the machine is shared.
            "cpu_s": result.cpu_s, "busiest_worker_cpu_s": result.busiest_worker_cpu_s,
            "sequences": {n: {"status": o.status, "elapsed_s": o.elapsed_s, "cpu_s": o.cpu_s,
                              "arm_time_s": o.arm_time_s} for n, o in result.outcomes.items()},
            "arm_time_s": sum(o.arm_time_s for o in result.outcomes.values()),
            "target_s": 30.0}


def format_campaign(figures: dict) -> str:
    lines = [f"{n:24s} {s['status']:7s} {s['elapsed_s']:7.1f} s wall {s['cpu_s']:7.1f} s CPU "
             f"{s['arm_time_s']:7.0f} s arm" for n, s in figures["sequences"].items()]
    lines.append(f"whole campaign: {figures['campaign_s']:.1f} s on {figures['workers']} workers "
                 f"({figures['arm_time_s']:.0f} s of arm time; target < {figures['target_s']:g} s); "
                 f"{figures['cpu_s']:.1f} s of CPU, {figures['busiest_worker_cpu_s']:.1f} s in the busiest worker; "
                 f"load average {figures['load_average_1min']:.1f} on {figures['cpu_count']} cores")
    return "\n".join(lines)
