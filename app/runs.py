"""The run manager: starts test-sequence runs, follows them, stores what they produce.

- Offline runs execute in worker processes (multiprocessing 'forkserver' where the platform has
  it, else 'spawn'; never a fork of the threaded server), so a campaign cannot take the
  interpreter lock from the live control thread and a crash cannot take the server down. Each
  worker builds a fresh simulated lab, runs the sequence and sends progress and its result back
  over a pipe; a monitor thread in the manager stores them. At most `max_offline_workers` run at
  once; the rest wait as 'queued'.
- Live runs execute on a thread in this process against a station from `live_station_factory`
  (the LiveStation over the console's control loop). One at a time, and not while the arm is
  jogging, faulted or e-stopped.
- Cancel is cooperative (a token the sequence checks at every progress report and station
  call); an offline worker that does not stop within `cancel_grace_s` is terminated.
- A worker that dies (killed, out of memory, an exception) marks its run 'failed' with the
  reason; the manager and the other runs carry on.

No web framework here: the API layer maps UnknownSequence / UnknownRun to 404, ParamsInvalid (an
InvalidInput naming the field) to 422 and RunRefused (a CommandRefused) to 409.
"""

from __future__ import annotations

import logging
import multiprocessing
import signal
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import Callable

from sim.errors import InvalidInput

from .cycle import CommandRefused
from .sequences.base import CancelToken, Cancelled, execute
from .sequences.registry import UnknownSequence, get_sequence, parse_params
from .sequences.station import Station, StationAborted
from .store import Run, RunMode, RunStore

log = logging.getLogger(__name__)

REFUSED_LIVE_MODES = {"jogging": "the arm is being jogged; stop jogging first",
                      "fault": "the arm is in a fault state; reset it first",
                      "estopped": "the emergency stop is latched; reset it first"}
PROGRESS_SEND_INTERVAL_S = 0.1


class RunRefused(CommandRefused):
    """A well-formed run that cannot start now (arm jogging/faulted/e-stopped, a live run active).

    A CommandRefused, so the API's handler answers it 409 like any refused command."""


class UnknownRun(LookupError):
    def __init__(self, run_id: str):
        self.run_id = run_id
        super().__init__(f"no run with id {run_id!r}")


def default_start_method() -> str:
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


# -- the worker process ------------------------------------------------------------------------
def offline_worker(conn, cancel_event, name: str, params: dict, seed: int) -> None:
    """Entry point of an offline worker process: run one sequence on a fresh simulated lab."""
    from .sequences.station import OfflineStation

    token = CancelToken(check=cancel_event.is_set)
    last_sent = [0.0]

    def report(fraction: float, step: str) -> None:
        now = time.monotonic()
        if now - last_sent[0] >= PROGRESS_SEND_INTERVAL_S or fraction >= 1.0:
            last_sent[0] = now
            conn.send(("progress", fraction, step))

    try:
        sequence = get_sequence(name)
        values = parse_params(name, params)
        station = OfflineStation(seed=seed)
        result = execute(sequence, station, values, report, token)
        conn.send(("done", result.to_json()))
    except Cancelled:
        conn.send(("cancelled", None))
    except BaseException as exc:  # the run fails, with the reason, whatever went wrong
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        conn.send(("failed", detail))
    finally:
        conn.close()


def _exit_reason(exitcode: int | None) -> str:
    if exitcode is None:
        return "the worker process did not end"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"the worker process was killed ({name}) before it finished"
    return f"the worker process exited with code {exitcode} before it finished"


# -- the manager ----------------------------------------------------------------------------------
@dataclass
class _Active:
    run_id: str
    mode: RunMode
    token: CancelToken = field(default_factory=CancelToken)
    cancel_event: object | None = None  # multiprocessing Event for offline runs
    process: object | None = None
    thread: threading.Thread | None = None
    cancel_requested_at: float | None = None


class RunManager:
    def __init__(self, store: RunStore, live_station_factory: Callable[[], Station] | None = None,
                 max_offline_workers: int = 1, start_method: str | None = None, cancel_grace_s: float = 5.0,
                 default_seed: int = 0):
        self.store = store
        self.live_station_factory = live_station_factory
        self.max_offline_workers = max(1, int(max_offline_workers))
        self.cancel_grace_s = cancel_grace_s
        self.default_seed = default_seed
        self._ctx = multiprocessing.get_context(start_method or default_start_method())
        self._lock = threading.Lock()
        self._active: dict[str, _Active] = {}
        self._queue: list[tuple[str, str, dict, int]] = []  # offline runs waiting for a worker
        self._closed = False

    # -- submitting -------------------------------------------------------------------------------
    def submit(self, name: str, mode: RunMode = "offline", params: dict | None = None,
               seed: int | None = None) -> Run:
        """Validate and start (or queue) a run; returns the run object.

        Raises UnknownSequence, ParamsInvalid (naming the field), InvalidInput for a bad mode, or
        RunRefused when a live run cannot start now.
        """
        sequence = get_sequence(name)
        values = parse_params(name, params)
        stored_params = values.model_dump(mode="json")
        if self._closed:
            raise RunRefused("mode", "the run manager is shutting down")
        if mode == "offline":
            seed = self.default_seed if seed is None else seed
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise InvalidInput("seed", f"must be a non-negative whole number, got {seed!r}")
            run = self.store.create(name, "offline", stored_params, seed=seed)
            with self._lock:
                self._queue.append((run.id, name, stored_params, seed))
            self._dispatch()
            return self.store.get(run.id)
        if mode == "live":
            return self._submit_live(sequence, values, stored_params)
        raise InvalidInput("mode", f"must be 'live' or 'offline', got {mode!r}")

    def _submit_live(self, sequence, values, stored_params) -> Run:
        if self.live_station_factory is None:
            raise RunRefused("mode", "live runs are not available: no live station (is the console serving?)")
        with self._lock:
            if any(a.mode == "live" for a in self._active.values()):
                raise RunRefused("mode", "another live run is in progress; wait for it or cancel it")
            station = self.live_station_factory()
            state = station.state()
            if state.mode in REFUSED_LIVE_MODES:
                raise RunRefused("mode", f"a live run cannot start: {REFUSED_LIVE_MODES[state.mode]}")
            run = self.store.create(sequence.name, "live", stored_params, status="queued")
            active = _Active(run.id, "live")
            self._active[run.id] = active
            self.store.mark_running(run.id)
            active.thread = threading.Thread(target=self._live_main, args=(active, sequence, values, station),
                                             name=f"wingbox-run-{run.id}", daemon=True)
            active.thread.start()
        return self.store.get(run.id)

    # -- offline workers ----------------------------------------------------------------------------
    def _dispatch(self) -> None:
        with self._lock:
            while self._queue and not self._closed and sum(
                    a.mode == "offline" for a in self._active.values()) < self.max_offline_workers:
                run_id, name, params, seed = self._queue.pop(0)
                active = _Active(run_id, "offline", cancel_event=self._ctx.Event())
                self._active[run_id] = active
                active.thread = threading.Thread(target=self._offline_main, args=(active, name, params, seed),
                                                 name=f"wingbox-run-{run_id}", daemon=True)
                active.thread.start()

    def _offline_main(self, active: _Active, name: str, params: dict, seed: int) -> None:
        status, error, result = "failed", None, None
        try:
            status, error, result = self._follow_worker(active, name, params, seed)
        except BaseException as exc:  # the manager must outlive anything a worker does
            log.exception("offline run %s", active.run_id)
            status, error = "failed", f"the run manager lost the worker: {type(exc).__name__}: {exc}"
        finally:
            self._finish(active, status, error, result)
            self._dispatch()

    def _follow_worker(self, active: _Active, name: str, params: dict, seed: int):
        parent, child = self._ctx.Pipe(duplex=False)
        proc = self._ctx.Process(target=offline_worker, args=(child, active.cancel_event, name, params, seed),
                                 name=f"wingbox-run-{active.run_id}", daemon=True)
        self.store.mark_running(active.run_id)
        proc.start()
        active.process = proc
        child.close()
        try:
            while True:
                if active.cancel_requested_at is not None and \
                        time.monotonic() - active.cancel_requested_at > self.cancel_grace_s:
                    proc.terminate()
                    proc.join(1.0)
                    if proc.is_alive():  # stopped or wedged: SIGTERM cannot reach it
                        proc.kill()
                    return "cancelled", "cancelled; the worker did not stop by itself and was terminated", None
                try:
                    ready = parent.poll(0.1)
                    message = parent.recv() if ready else None
                except (EOFError, OSError):
                    proc.join(5.0)
                    return "failed", _exit_reason(proc.exitcode), None
                if message is None:
                    if not proc.is_alive() and not parent.poll(0):
                        proc.join(1.0)
                        return "failed", _exit_reason(proc.exitcode), None
                    continue
                kind = message[0]
                if kind == "progress":
                    self.store.update_progress(active.run_id, message[1], message[2])
                elif kind == "done":
                    return "done", None, message[1]
                elif kind == "cancelled":
                    return "cancelled", "cancelled by the operator", None
                elif kind == "failed":
                    return "failed", message[1], None
        finally:
            parent.close()
            proc.join(5.0)
            if proc.is_alive():
                proc.kill()
                proc.join(1.0)

    # -- live runs --------------------------------------------------------------------------------
    def _live_main(self, active: _Active, sequence, values, station: Station) -> None:
        status, error, result = "failed", None, None
        last = [0.0]

        def report(fraction: float, step: str) -> None:
            now = time.monotonic()
            if now - last[0] >= PROGRESS_SEND_INTERVAL_S or fraction >= 1.0:
                last[0] = now
                self.store.update_progress(active.run_id, fraction, step)

        try:
            result = execute(sequence, station, values, report, active.token).to_json()
            status = "done"
        except Cancelled:
            status, error = "cancelled", "cancelled by the operator"
            self._stop_arm(station)
        except StationAborted as exc:
            status, error = "failed", str(exc)
        except BaseException as exc:
            log.exception("live run %s", active.run_id)
            status, error = "failed", f"{type(exc).__name__}: {exc}"
            self._stop_arm(station)
        finally:
            try:
                station.close()
            finally:
                self._finish(active, status, error, result)

    @staticmethod
    def _stop_arm(station: Station) -> None:
        """Leave the arm still after a cancelled or failed live run (best effort)."""
        try:
            station.bind_cancel(CancelToken())
            if station.state().mode not in ("estopped", "fault"):
                station.stop()
        except Exception:
            log.exception("stopping the arm after a live run")

    # -- common -----------------------------------------------------------------------------------
    def _finish(self, active: _Active, status: str, error: str | None, result: dict | None) -> None:
        if status == "cancelled" and self._closed:
            status, error = "interrupted", "the server stopped during this run"
        try:
            self.store.finish(active.run_id, status, error, result)
        finally:
            with self._lock:
                self._active.pop(active.run_id, None)

    def cancel(self, run_id: str) -> Run:
        """Cancel a queued or running run (cooperative, then terminate an offline worker)."""
        run = self.get(run_id)
        with self._lock:
            for i, queued in enumerate(self._queue):
                if queued[0] == run_id:
                    del self._queue[i]
                    self.store.finish(run_id, "cancelled", "cancelled before it started")
                    return self.store.get(run_id)
            active = self._active.get(run_id)
            if active is not None and active.cancel_requested_at is None:
                active.cancel_requested_at = time.monotonic()
                active.token.cancel()
                if active.cancel_event is not None:
                    active.cancel_event.set()
        return self.store.get(run_id) if active is not None else run

    def live_run_id(self) -> str | None:
        """The id of the live run driving the arm now, or None (motion commands are refused then)."""
        with self._lock:
            for active in self._active.values():
                if active.mode == "live":
                    return active.run_id
        return None

    def get(self, run_id: str) -> Run:
        run = self.store.get(run_id)
        if run is None:
            raise UnknownRun(run_id)
        return run

    def list(self, limit: int = 200) -> list[Run]:
        """Runs, newest first."""
        return self.store.list(limit)

    def result(self, run_id: str) -> dict | None:
        """The result JSON, or None while the run has none (not done, failed, cancelled)."""
        self.get(run_id)
        return self.store.result(run_id)

    def csv(self, run_id: str) -> str | None:
        self.get(run_id)
        return self.store.csv(run_id)

    def worker_pid(self, run_id: str) -> int | None:
        """The process id of an offline run's worker while it runs (for operators and tests)."""
        with self._lock:
            active = self._active.get(run_id)
            proc = active.process if active is not None else None
        return proc.pid if proc is not None else None

    def wait(self, run_id: str, timeout_s: float = 60.0) -> Run:
        """Block until the run has a final status (or the timeout passes); returns the run."""
        end = time.monotonic() + timeout_s
        while True:
            run = self.get(run_id)
            if run.status not in ("queued", "running") or time.monotonic() >= end:
                return run
            time.sleep(0.05)

    def shutdown(self, timeout_s: float = 10.0) -> None:
        """Stop every run and wait for them: they end 'interrupted' (queued ones 'cancelled').

        What does not end in time is marked interrupted when the store is next opened."""
        with self._lock:
            self._closed = True
            queued = [q[0] for q in self._queue]
            self._queue.clear()
            active = list(self._active.values())
        for run_id in queued:
            self.store.finish(run_id, "cancelled", "the server stopped before this run started")
        for a in active:
            self.cancel(a.run_id)
        end = time.monotonic() + timeout_s
        for a in active:
            if a.thread is not None:
                a.thread.join(max(0.0, end - time.monotonic()))


__all__ = ["RunManager", "RunRefused", "UnknownRun", "UnknownSequence", "offline_worker", "default_start_method"]
