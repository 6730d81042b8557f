"""The live control loop: the shared ControlCycle on a dedicated real-time thread.

Each tick, at an absolute deadline (t0 + k * period, so nothing drifts):
1. advance the simulated lab by the real time that passed since the previous tick, under the
   velocity command written then (the command that was really in force; a late tick therefore
   still gives the right physics, the plant in its own 1 ms substeps);
2. run the commands that arrived since the last tick (a queue.SimpleQueue, never blocked on);
3. `cycle.tick(t, dt)`: read the encoders, update the controller, write the joint velocities,
   with t the monotonic time since start and dt the nominal period the gain is defined for;
4. measure the tip SMR with the tracker every `tracker_interval_s`, extend the traced paths;
5. publish an immutable `Snapshot` by swapping one reference. Readers never lock.

Timing (period, lateness, compute) goes into preallocated ring buffers; the statistics are
computed by whoever asks (`timing()`), never per tick. Nothing is logged per tick.

Commands are functions of the cycle run on this thread between two ticks: `call(fn)` returns a
concurrent.futures.Future resolved with fn(cycle)'s result or exception. Slow validation
(check_reachable's IK search) belongs in the caller's thread, before `call`.

An exception anywhere in a tick is a protective stop: zero velocity, mode "fault", the message
in the snapshot; the thread keeps running until `stop()`. So is a tick whose compute took longer
than `watchdog_s` (the watchdog): the velocity command written then may have been in force for
too long, so zero velocity is written as soon as the tick ends.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Callable, TypeVar

import numpy as np

from sim.kinematics import ArmParameters, tip_position

from .controller import ZERO4, ControllerSettings
from .cycle import ControlCycle

T = TypeVar("T")

TIMING_CAPACITY = 16384  # ticks kept for the timing figures (164 s at 100 Hz, 16 s at 1 kHz)
PATH_CAPACITY = 5000  # points kept per traced path
PATH_SPACING_IN = 0.005  # a new path point once the tip has moved this far (0.006 in is 100 Hz's floor)
MAX_STEP_S = 1.0  # a stall longer than this is simulated as this long (the lab cannot catch up)
STOP_TIMEOUT_S = 2.0  # how long stop() lets the arm decelerate before writing zero velocity
STOP_MARGIN_S = 0.1  # ticks run at shutdown beyond the drives' own deceleration time
# Above this machine's scheduling stalls (10-150 ms), which are not faults of the controller.
DEFAULT_WATCHDOG_S = 0.25


@dataclass(frozen=True, slots=True)
class Snapshot:
    """The state after one tick. Immutable: readers on any thread take it as is."""

    tick: int  # ticks run since start
    t_s: float  # loop time of the tick (monotonic, since start)
    mode: str
    status_code: str
    status_message: str
    fault_message: str | None
    fault_kind: str | None  # one of cycle.FAULT_KINDS while mode is "fault"
    joints_rad: tuple[float, float, float, float]  # encoder angles; tool_fk_in is their FK
    encoder_counts: tuple[int, int, int, int]
    encoders_zeroed: tuple[bool, bool, bool, bool]
    tool_fk_in: tuple[float, float, float]
    tool_tracker_in: tuple[float, float, float] | None  # latest tracker point of the tip SMR
    tracker_t_s: float | None  # loop time of that measurement
    smr_nest: str
    target_in: tuple[float, float, float] | None
    joint_target_rad: tuple[float, float, float, float] | None
    error_in: float | None
    velocity_rad_s: tuple[float, float, float, float]  # the command written this tick
    condition: float  # condition number of J at the encoder angles
    jog_remaining_s: float | None
    settings: ControllerSettings
    params: ArmParameters
    path_version: int  # changes whenever a traced path gains a point or is cleared


@dataclass(frozen=True, slots=True)
class TimingStats:
    """Loop timing over a window of ticks; milliseconds."""

    samples: int
    rate_hz: float
    period_ms_p50: float
    period_ms_p99: float
    period_ms_max: float
    lateness_ms_p50: float
    lateness_ms_p90: float
    lateness_ms_p99: float
    lateness_ms_max: float
    compute_ms_p50: float
    compute_ms_p99: float
    compute_ms_max: float
    compute_ms_mean: float
    cpu_ms_p50: float  # CPU time of the control thread per tick (compute less time spent waiting)
    cpu_ms_p99: float
    cpu_ms_max: float
    overruns: int  # ticks whose work ended after the next deadline
    skipped_deadlines: int  # deadlines dropped after a stall longer than a period


class _Ring:
    """Preallocated float ring with a total counter; one writer, lock-free readers."""

    def __init__(self, capacity: int, width: int = 1):
        self.capacity = capacity
        self.data = np.zeros((capacity, width)) if width > 1 else np.zeros(capacity)
        self.total = 0  # entries ever written; entry i lives at i % capacity
        self.start = 0  # entries before this were cleared

    def read(self, last: int | None = None) -> np.ndarray:
        """The entries since the last clear (or the `last` most recent), oldest first.

        Lock-free: the writer may keep writing; whatever it may have overwritten during the copy
        is dropped.
        """
        start, end = self.start, self.total  # entries [start, end) are complete
        copy = self.data.copy()
        # While copying, the writer may have written up to entry `self.total` (the one in
        # progress included), each overwriting the entry `capacity` before it.
        lo = max(start, self.total - self.capacity + 1)
        if last is not None:
            lo = max(lo, end - last)
        if end <= lo:
            return copy[:0]
        idx = np.arange(lo, end) % self.capacity
        return copy[idx]


class _PathRing(_Ring):
    """Points [t_s, x_in, y_in, z_in], a new one only once the tip has moved PATH_SPACING_IN."""

    def __init__(self, capacity: int = PATH_CAPACITY):
        super().__init__(capacity, 4)
        self._last = None

    def add(self, t: float, p) -> bool:
        last = self._last
        if last is not None:
            dx, dy, dz = p[0] - last[0], p[1] - last[1], p[2] - last[2]
            if dx * dx + dy * dy + dz * dz < PATH_SPACING_IN * PATH_SPACING_IN:
                return False
        row = self.data[self.total % self.capacity]
        row[0], row[1], row[2], row[3] = t, p[0], p[1], p[2]
        self._last = (p[0], p[1], p[2])
        self.total += 1
        return True

    def clear(self) -> None:
        self.start = self.total
        self._last = None


class _Command:
    __slots__ = ("fn", "future", "received_tick")

    def __init__(self, fn, future: Future, received_tick: int):
        self.fn = fn
        self.future = future
        self.received_tick = received_tick


def _finite3(p) -> bool:
    return math.isfinite(p[0]) and math.isfinite(p[1]) and math.isfinite(p[2])


def warm_plant(lab) -> None:
    """Build the plant's per-block matrices for every block size before the first tick.

    The simulated drives cache one lifted matrix per block length (1-64 substeps), built on
    first use in up to a few ms: inside a tick that would turn one late tick into an overrun.
    Real-time practice is to allocate at configure time, so the loop builds them all up front.
    (A public SimulatedArm.prepare() would be the clean hook; until then this reaches in.)
    """
    bank = getattr(lab.arm, "_bank", None)
    lifted = getattr(bank, "lifted", None)
    if lifted is None:
        return
    from sim.arm import MAX_BLOCK_SUBSTEPS

    for n in range(1, MAX_BLOCK_SUBSTEPS + 1):
        lifted(n)


class LiveLoop:
    """The ControlCycle on its own thread at an absolute-deadline rate.

    The rate follows the controller setting loop_rate_hz (the gain is defined per nominal tick),
    so `configure()` through `call()` changes both at once.
    """

    def __init__(self, cycle: ControlCycle, tracker_interval_s: float = 0.05,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
                 watchdog_s: float | None = DEFAULT_WATCHDOG_S):
        self.cycle = cycle
        self.watchdog_s = watchdog_s  # None: no watchdog
        self.watchdog_trips = 0
        self.injected_stall_s = 0.0  # test hook: the next tick stalls this long inside its compute
        self.lab = cycle.lab
        self.tracker_interval_s = tracker_interval_s
        self._clock = clock
        self._sleep = sleep
        self._queue: queue.SimpleQueue[_Command] = queue.SimpleQueue()
        self._resolved: list = []  # (future, result, exception) of this tick's commands
        self._thread: threading.Thread | None = None
        self._running = False
        self.ticks_started = 0  # incremented at the start of each tick, before its commands run
        self.command_errors = 0  # commands whose function raised (their futures carry it)
        # timing rings (seconds)
        self._period = _Ring(TIMING_CAPACITY)
        self._lateness = _Ring(TIMING_CAPACITY)
        self._compute = _Ring(TIMING_CAPACITY)
        self._cpu = _Ring(TIMING_CAPACITY)
        self._overrun_flags = _Ring(TIMING_CAPACITY)
        self._skipped = 0
        self._skipped_at_reset = 0
        self.fk_path = _PathRing()
        self.tracker_path = _PathRing()
        self._path_version = 0
        self._tracker_point: tuple[float, float, float] | None = None
        self._tracker_t: float | None = None
        self._next_tracker = 0.0
        self._t0 = 0.0
        self._snapshot: Snapshot = self._make_snapshot(0, 0.0, None)

    # -- public, any thread --------------------------------------------------------------------
    @property
    def snapshot(self) -> Snapshot:
        """The latest published state (one reference read; never blocks)."""
        return self._snapshot

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def call(self, fn: Callable[[ControlCycle], T]) -> "Future[T]":
        """Run fn(cycle) on the control thread between two ticks; the future gets its result.

        fn runs after the lab has been advanced and before the tick's read(), so a command
        takes effect in the same tick; the future is resolved once that tick's snapshot is
        published, so `snapshot` then shows the command's effect. It must be quick (well under
        a period): no sleeping, no I/O, no IK searches. Its exception (InvalidInput,
        CommandRefused, ...) is set on the future and the loop carries on. A future cancelled
        before its turn is never run, so a caller that gives up waiting (future.cancel()) knows
        the command was not applied if the cancel succeeds. Works before start() too: the
        command waits for the first tick.

        Example (ten tracker points of the link-1 nest; the snapshot's tool_tracker_in is null
        until the SMR is back in the tip nest):
            fut = loop.call(lambda c: (c.lab.place_smr("link1"), c.lab.measure(10))[1])
            points = fut.result(timeout=1.0)
            loop.run(lambda c: c.lab.place_smr("tip"))
        """
        future: Future[T] = Future()
        self._queue.put(_Command(fn, future, self.ticks_started))
        return future

    def run(self, fn: Callable[[ControlCycle], T], timeout_s: float = 2.0) -> T:
        """call(fn) and wait for its result; TimeoutError (and the command dropped if it had
        not started) when the loop does not get to it in time."""
        future = self.call(fn)
        try:
            return future.result(timeout=timeout_s)
        except TimeoutError:
            future.cancel()
            raise

    def wait_until(self, predicate: Callable[[Snapshot], bool], timeout_s: float,
                   poll_s: float | None = None) -> Snapshot | None:
        """Poll snapshots until predicate(snapshot) is true; that snapshot, or None on timeout."""
        poll = poll_s if poll_s is not None else max(self.cycle.period_s, 0.002)
        end = time.monotonic() + timeout_s
        while True:
            snap = self._snapshot
            if predicate(snap):
                return snap
            if time.monotonic() >= end:
                return None
            time.sleep(poll)

    def start(self) -> None:
        if self.running:
            return
        warm_plant(self.lab)
        self._running = True
        self._thread = threading.Thread(target=self._run, name="wingbox-control", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = STOP_TIMEOUT_S + 1.0) -> None:
        """Stop the arm (controlled stop, then zero velocity), then end the thread."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None

    def timing(self, last: int | None = None) -> TimingStats:
        """Timing figures over the ticks since the last reset_timing() (or the `last` ticks)."""
        period = self._period.read(last)[1:]  # the first period after a reset spans the reset
        late = self._lateness.read(last)
        comp = self._compute.read(last)
        cpu = self._cpu.read(last)
        over = self._overrun_flags.read(last)
        ms = 1e3

        def pct(a, q):
            return float(np.percentile(a, q)) * ms if len(a) else 0.0

        return TimingStats(
            samples=len(late), rate_hz=self.cycle.controller.settings.loop_rate_hz,
            period_ms_p50=pct(period, 50), period_ms_p99=pct(period, 99),
            period_ms_max=float(period.max()) * ms if len(period) else 0.0,
            lateness_ms_p50=pct(late, 50), lateness_ms_p90=pct(late, 90), lateness_ms_p99=pct(late, 99),
            lateness_ms_max=float(late.max()) * ms if len(late) else 0.0,
            compute_ms_p50=pct(comp, 50), compute_ms_p99=pct(comp, 99),
            compute_ms_max=float(comp.max()) * ms if len(comp) else 0.0,
            compute_ms_mean=float(comp.mean()) * ms if len(comp) else 0.0,
            cpu_ms_p50=pct(cpu, 50), cpu_ms_p99=pct(cpu, 99), cpu_ms_max=float(cpu.max()) * ms if len(cpu) else 0.0,
            overruns=int(over.sum()), skipped_deadlines=self._skipped - self._skipped_at_reset)

    def reset_timing(self) -> "Future[None]":
        """Start a new timing window (queued: the loop thread is the rings' only writer)."""
        return self.call(self.timing_reset)

    def clear_path(self) -> "Future[None]":
        """Forget the traced paths (queued, like reset_timing)."""
        return self.call(self.path_clear)

    def timing_reset(self, _cycle: ControlCycle | None = None) -> None:
        """reset_timing's work; only on the loop thread (pass it to call())."""
        for ring in (self._period, self._lateness, self._compute, self._cpu, self._overrun_flags):
            ring.start = ring.total
        self._skipped_at_reset = self._skipped

    def path_clear(self, _cycle: ControlCycle | None = None) -> None:
        """clear_path's work; only on the loop thread (pass it to call())."""
        self.fk_path.clear()
        self.tracker_path.clear()
        self._path_version += 1

    # -- the thread ---------------------------------------------------------------------------
    def _run(self) -> None:
        clock, sleep = self._clock, self._sleep
        thread_time = time.thread_time
        period = self.cycle.period_s
        t0 = clock()
        self._t0 = t0
        self._next_tracker = 0.0
        deadline = t0
        last_start = t0
        prev_start = None
        while self._running:
            remaining = deadline - clock()
            if remaining > 0.0:
                sleep(remaining)
            start = clock()
            cpu_start = thread_time()
            self._tick(start, last_start, period)
            end = clock()
            cpu_end = thread_time()
            watchdog = self.watchdog_s
            if watchdog is not None and end - start > watchdog and self.cycle.mode != "fault":
                self.watchdog_trips += 1
                self._fault(self.cycle.watchdog_message(end - start, watchdog), start, watchdog=True)
            i = self._lateness.total % TIMING_CAPACITY
            self._lateness.data[i] = start - deadline
            self._compute.data[i] = end - start
            self._cpu.data[i] = cpu_end - cpu_start
            self._period.data[i] = start - prev_start if prev_start is not None else period
            deadline += period
            self._overrun_flags.data[i] = 1.0 if end > deadline else 0.0
            for ring in (self._lateness, self._compute, self._cpu, self._period, self._overrun_flags):
                ring.total += 1
            if end - deadline > period:  # a stall: resume on the grid after it rather than burst
                missed = math.floor((end - deadline) / period) + 1
                deadline += missed * period
                self._skipped += missed
            prev_start, last_start = start, start
            new_period = self.cycle.period_s
            if new_period != period:  # loop_rate_hz changed: new grid from the next deadline on
                period = new_period
                deadline = start + period
        self._shutdown(clock, sleep, period, last_start)

    def _tick(self, start: float, last_start: float, period: float) -> None:
        cycle = self.cycle
        self.ticks_started += 1
        try:
            self.lab.step(min(start - last_start, MAX_STEP_S))
            self._drain()
            if self.injected_stall_s:
                stall, self.injected_stall_s = self.injected_stall_s, 0.0
                time.sleep(stall)
            t = start - self._t0
            result = cycle.tick(t, period)
            out = result.output
            q = result.q_rad if _finite3(result.q_rad) and math.isfinite(result.q_rad[3]) else cycle.q_rad
            if out is not None and _finite3(out.tip_in):
                tip, condition, error = out.tip_in, out.condition, out.error_in
            else:
                tip, condition, error = tip_position(cycle.controller.params, q), math.nan, None
            grew = self.fk_path.add(t, tip)
            if self.lab.smr_nest != "tip":  # the SMR was moved: no tip reading, measure once it is back
                self._tracker_point = self._tracker_t = None
                self._next_tracker = t
            elif t >= self._next_tracker:
                self._next_tracker = t + self.tracker_interval_s
                m = self.lab.measure(1)[0]
                self._tracker_point = (float(m[0]), float(m[1]), float(m[2]))
                self._tracker_t = t
                grew = self.tracker_path.add(t, self._tracker_point) or grew
            if grew:
                self._path_version += 1
            self._snapshot = self._make_snapshot(self.ticks_started, t, result, q, tip, condition, error)
        except Exception as exc:  # noqa: BLE001 -- the loop must survive anything in a tick
            self._fault(f"Exception in the control loop: {type(exc).__name__}: {exc}. The arm was "
                        "stopped; reset to continue.", start)
        finally:
            if self._resolved:
                self._resolve()

    def _drain(self) -> None:
        get = self._queue.get_nowait
        done = self._resolved
        while True:
            try:
                cmd = get()
            except queue.Empty:
                return
            if not cmd.future.set_running_or_notify_cancel():
                continue  # the caller gave up before its turn: never applied
            try:
                done.append((cmd.future, cmd.fn(self.cycle), None))
            except BaseException as exc:  # noqa: BLE001 -- handed to the caller
                self.command_errors += 1
                done.append((cmd.future, None, exc))

    def _resolve(self) -> None:
        """Resolve this tick's command futures, after its snapshot is out: a caller that reads
        the state once its future is done sees the command's effect."""
        done = self._resolved
        for future, result, exc in done:
            if exc is None:
                future.set_result(result)
            else:
                future.set_exception(exc)
        done.clear()

    def _fault(self, message: str, start: float, watchdog: bool = False) -> None:
        cycle = self.cycle
        try:
            cycle.protective_stop(message, "watchdog" if watchdog else "loop_exception")
            cycle.write(ZERO4)
        except Exception:  # noqa: BLE001 -- the drives refusing zero is beyond our reach
            pass
        try:
            self._snapshot = self._make_snapshot(self.ticks_started, start - self._t0, None)
        except Exception:  # noqa: BLE001
            pass

    def _shutdown(self, clock, sleep, period: float, last_start: float) -> None:
        """Stop the arm under control (zero velocity command, drives decelerating while the loop
        still ticks), then write zero velocity; commands left in the queue are cancelled."""
        cycle = self.cycle
        try:
            cycle.stop()
            # cycle.mode stays "stopping" while the drives jitter about their hold position, so
            # the loop runs for the time the drives need to decelerate at their limit, plus margin.
            arm = self.lab.arm
            accel = arm.config.true.accel_limit_rad_s2
            settle_s = max(abs(w) / a for w, a in zip(arm.shaft_velocities_rad_s, accel)) + STOP_MARGIN_S
            end = clock() + min(settle_s, STOP_TIMEOUT_S)
            deadline = clock()
            while clock() < end:
                deadline += period
                remaining = deadline - clock()
                if remaining > 0:
                    sleep(remaining)
                start = clock()
                self._tick(start, last_start, period)
                last_start = start
        finally:
            cycle.write(ZERO4)
            while True:
                try:
                    self._queue.get_nowait().future.cancel()
                except queue.Empty:
                    break

    def _make_snapshot(self, tick: int, t: float, result, q=None, tip=None, condition=math.nan,
                       error=None) -> Snapshot:
        cycle = self.cycle
        ctrl = cycle.controller
        if q is None:
            q = cycle.q_rad
        if tip is None:
            tip = tip_position(ctrl.params, q)
        if result is not None:
            status_code, status_message = result.status.code.value, result.status.message
            velocity = result.velocity_rad_s
        else:
            status_code = "fault" if cycle.mode == "fault" else ("estopped" if cycle.mode == "estopped" else "idle")
            status_message = cycle.fault_message or ""
            velocity = ZERO4
        deadline = cycle.jog_deadline
        return Snapshot(
            tick=tick, t_s=t, mode=cycle.mode, status_code=status_code, status_message=status_message,
            fault_message=cycle.fault_message, fault_kind=cycle.fault_kind, joints_rad=tuple(q), encoder_counts=tuple(cycle.counts),
            encoders_zeroed=tuple(cycle.zeroed), tool_fk_in=tuple(tip),
            tool_tracker_in=self._tracker_point, tracker_t_s=self._tracker_t, smr_nest=self.lab.smr_nest,
            target_in=ctrl.target_in, joint_target_rad=ctrl.joint_target_rad, error_in=error,
            velocity_rad_s=tuple(velocity), condition=condition,
            jog_remaining_s=max(0.0, deadline - t) if deadline is not None and cycle.mode == "jogging" else None,
            settings=ctrl.settings, params=ctrl.params, path_version=self._path_version)


__all__ = ["LiveLoop", "Snapshot", "TimingStats", "PATH_CAPACITY", "PATH_SPACING_IN"]
