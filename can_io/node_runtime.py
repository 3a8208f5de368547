"""One node's time and loop, owned once for both services: the clock of its time mode, the
fixed-rate scheduler on it, the lockstep ticks, and running until a duration, SIGINT or SIGTERM.

* ``realtime``: a :class:`~can_io.clock.WallClock` drives the scheduler at the node's period;
  each tick takes whatever frames have arrived on its buses.
* ``lockstep``: a :class:`~can_io.clock.ManualClock` drives the same scheduler; before each tick
  the node's :class:`~can_io.lockstep.LockstepPort` waits until every peer finished the previous
  tick and hands over exactly the frames they sent in it. Simulated time advances one period
  per tick, so a run is reproducible bit for bit whatever the machine speed.

Either way the node's tick gets the tick's frames, its time (s since the first tick: in
lockstep the deadline itself, in real time the moment the tick starts, its deadline plus its
lateness) and the time since the previous tick; a service is its configuration, its node and
that tick.
"""

from __future__ import annotations

import gc
from collections.abc import Callable
from dataclasses import dataclass

import can

from can_io.clock import NS_PER_S, Clock, ManualClock, RealtimeReport, WallClock, apply_realtime
from can_io.node_io import NodeIo
from can_io.scheduler import Scheduler, TaskCallback
from can_io.service_support import stop_on_signals

NodeTick = Callable[[list[can.Message], float, float], None]
"""A node's tick: the frames received since the last one, the time (s) and dt (s)."""


@dataclass(frozen=True)
class RealtimeSettings:
    """What a real-time run asks of the operating system (:func:`can_io.clock.apply_realtime`)."""

    priority: int = 0
    cpu_affinity: int = -1
    gc_freeze: bool = False
    timer_slack_ns: int = 0


@dataclass(frozen=True)
class NodeTiming:
    """A node's loop: its period, the dt of its first tick (there is no previous one) and, in
    real time, the scheduler's overrun policy, statistics window and the clock's spin window."""

    period_s: float
    first_dt_s: float
    overrun_policy: str = "skip"
    stats_window: int = 100_000
    spin_window_s: float = 200e-6
    realtime: RealtimeSettings = RealtimeSettings()


class NodeRuntime:
    """Runs ``tick`` every ``timing.period_s`` on ``io``'s buses, in lockstep when ``io`` has a
    lockstep port, else in real time. ``clock`` replaces the time mode's own (tests)."""

    def __init__(
        self, io: NodeIo, timing: NodeTiming, tick: NodeTick, *, clock: Clock | None = None
    ) -> None:
        self.io = io
        self.timing = timing
        self.clock: Clock = clock or (
            ManualClock() if io.lockstep else WallClock(timing.spin_window_s)
        )
        self.scheduler = Scheduler(
            self.clock,
            timing.period_s,
            overrun_policy=timing.overrun_policy,
            stats_window=timing.stats_window,
        )
        self.realtime_report: RealtimeReport | None = None
        self.ticks = 0  # ticks run
        self._tick = tick
        self._pending: list[can.Message] = []
        self._anchor_ns: int | None = None
        self._last_tick_ns: int | None = None
        self._stopped = False
        self._ended_ns: int | None = None
        self.scheduler.add_task("tick", timing.period_s, self._run_tick)

    def add_task(self, name: str, period_s: float, callback: TaskCallback) -> None:
        """Another task on the node's scheduler (a periodic report), after the tick."""
        self.scheduler.add_task(name, period_s, callback)

    def now_s(self) -> float:
        """The node's time (s) since its first tick; once :meth:`run` has returned, the time
        it stopped at (what a service reports after its run, not the time its report took)."""
        if self._anchor_ns is None:
            return 0.0
        now_ns = self._ended_ns if self._ended_ns is not None else self.clock.now_ns()
        return (now_ns - self._anchor_ns) / NS_PER_S

    def _run_tick(self, deadline_ns: int) -> None:
        if self._anchor_ns is None:
            self._anchor_ns = deadline_ns
        # stamped with the time it runs at: a tick late by a few periods gets the frames of
        # those periods and the whole time since the last one, not one period's dt with
        # several periods' movement in its inputs (a TCU then took a sleeve's travel for an
        # implausible step). In lockstep the clock stands at the deadline: the grid exactly.
        tick_ns = max(self.clock.now_ns(), deadline_ns)
        now_s = (tick_ns - self._anchor_ns) / NS_PER_S
        last_ns = self._last_tick_ns
        dt_s = self.timing.first_dt_s if last_ns is None else (tick_ns - last_ns) / NS_PER_S
        self._last_tick_ns = tick_ns
        if self.io.port is None:
            frames = self.io.pending()
        else:
            frames, self._pending = self._pending, []
        self.ticks += 1
        self._tick(frames, now_s, dt_s)

    def start(self) -> None:
        """Announce this node to its lockstep peers (no-op in real time)."""
        if self.io.port is not None:
            self.io.port.announce()

    def lockstep_tick(self) -> None:
        """One lockstep tick: wait for the peers' previous tick, run, tell the peers."""
        port = self.io.port
        assert port is not None, "lockstep_tick needs time_mode = lockstep"
        k = self.ticks
        self._pending = port.begin_tick(k)
        self.scheduler.run_tick()
        port.end_tick(k)

    def run(self, duration_s: float | None = None) -> None:
        """Run for ``duration_s`` (None: until stopped) or until SIGINT/SIGTERM."""
        try:
            self._run(duration_s)
        finally:
            self._ended_ns = self.clock.now_ns()

    def _run(self, duration_s: float | None) -> None:
        with stop_on_signals(self.request_stop):
            if self._stopped:
                return  # stopped before the loop began (a signal during start-up)
            if self.io.port is None:
                settings = self.timing.realtime
                self.realtime_report = apply_realtime(
                    settings.priority,
                    settings.cpu_affinity,
                    settings.gc_freeze,
                    settings.timer_slack_ns,
                )
                if not settings.gc_freeze:
                    # what start-up made (modules, the contract, the calibration) leaves the
                    # collector's sight: a full collection would walk it all inside a tick
                    # (13 ms for the TCU's 32 000 objects, 52 ms for the plant's 105 000)
                    gc.collect()
                    gc.freeze()
                self.scheduler.run(duration_s=duration_s)
            else:
                self.start()
                period_s = self.timing.period_s
                ticks = None if duration_s is None else round(duration_s / period_s)
                while not self._stopped and (ticks is None or self.ticks < ticks):
                    self.lockstep_tick()

    def request_stop(self) -> None:
        """Ask the loop to end after the current tick (signal-safe)."""
        self._stopped = True
        self.scheduler.stop()
