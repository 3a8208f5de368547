"""A generic fixed-rate executive over an injected clock.

Tasks are callables with a period and an offset, both whole multiples of the base period. The
executive runs on an absolute grid of deadlines ``anchor + k·base_period`` (no accumulated
drift); in each tick it runs the due tasks in registration order, passing each the tick's
deadline in ns. No rate logic lives in the tasks.

Overrun policy (explicit, never a burst catch-up):

* ``"skip"`` (default): when a tick finishes after the next deadline(s), every tick whose
  deadline has already passed is dropped and counted in ``missed_ticks``; the executive waits
  for the next deadline still ahead on the original grid. Tasks that were due in dropped ticks
  are counted as ``skipped`` and run at their next due tick (their grid is kept).
* ``"resync"``: the grid is re-anchored so the next deadline is one base period after the end
  of the late tick; nothing is counted as missed, the phase of the grid shifts.

Either way one late tick counts as one overrun. Statistics: lateness (start of a tick minus
its deadline) median, p99 over a sliding window and the maximum over the run; overruns and
missed ticks; per task runs, skips, errors and worst execution time. A task that raises is
counted and the loop goes on.
"""

from __future__ import annotations

import statistics
from array import array
from collections.abc import Callable
from dataclasses import dataclass

from can_io.clock import NS_PER_S, Clock

TaskCallback = Callable[[int], None]
OVERRUN_POLICIES = ("skip", "resync")


@dataclass(frozen=True, slots=True)
class TaskStats:
    """Per-task counters; durations in s."""

    name: str
    period_s: float
    runs: int
    skipped: int
    errors: int
    worst_duration_s: float


@dataclass(frozen=True, slots=True)
class SchedulerStats:
    """Executive statistics; times in s."""

    ticks: int
    overruns: int
    missed_ticks: int
    lateness_median_s: float
    lateness_p99_s: float
    lateness_max_s: float
    worst_tick_duration_s: float
    tasks: tuple[TaskStats, ...]


class _Task:
    __slots__ = (
        "callback",
        "errors",
        "name",
        "next_tick",
        "period_s",
        "period_ticks",
        "runs",
        "skipped",
        "worst_ns",
    )

    def __init__(self, name: str, period_s: float, period_ticks: int, offset_ticks: int,
                 callback: TaskCallback) -> None:  # fmt: skip
        self.name = name
        self.period_s = period_s
        self.period_ticks = period_ticks
        self.next_tick = offset_ticks
        self.callback = callback
        self.runs = 0
        self.skipped = 0
        self.errors = 0
        self.worst_ns = 0


def _ticks_of(value_s: float, base_s: float, what: str) -> int:
    ticks = round(value_s / base_s)
    if ticks < 0 or abs(ticks * base_s - value_s) > 1e-9 * max(1.0, value_s / base_s):
        raise ValueError(f"{what} = {value_s!r} s is not a whole multiple of the base period "
                         f"{base_s!r} s")  # fmt: skip
    return ticks


class Scheduler:
    """Fixed-rate executive; see the module docstring for deadlines and the overrun policy."""

    def __init__(
        self,
        clock: Clock,
        base_period_s: float,
        overrun_policy: str = "skip",
        stats_window: int = 100_000,
    ) -> None:
        if not base_period_s > 0.0:
            raise ValueError(f"base_period_s must be > 0, got {base_period_s!r}")
        if overrun_policy not in OVERRUN_POLICIES:
            raise ValueError(
                f"overrun_policy {overrun_policy!r} unknown; allowed: {', '.join(OVERRUN_POLICIES)}"
            )
        if stats_window < 1:
            raise ValueError(f"stats_window must be >= 1, got {stats_window!r}")
        self.clock = clock
        self.base_period_s = base_period_s
        self.period_ns = round(base_period_s * NS_PER_S)
        self.overrun_policy = overrun_policy
        self._tasks: list[_Task] = []
        self._anchor_ns: int | None = None
        self._tick = 0
        self._stop = False
        self._window = stats_window
        self._lateness_ns = array("q")
        self._lateness_index = 0
        self.ticks = 0
        self.overruns = 0
        self.missed_ticks = 0
        self.lateness_max_ns = 0
        self.worst_tick_ns = 0

    # ----------------------------------------------------------------- set-up
    def add_task(
        self, name: str, period_s: float, callback: TaskCallback, offset_s: float = 0.0
    ) -> None:
        """Register a task; period and offset must be whole multiples of the base period."""
        if any(task.name == name for task in self._tasks):
            raise ValueError(f"task {name!r} registered twice")
        period_ticks = _ticks_of(period_s, self.base_period_s, f"task {name!r} period")
        if period_ticks < 1:
            raise ValueError(f"task {name!r} period {period_s!r} s is below the base period")
        offset_ticks = _ticks_of(offset_s, self.base_period_s, f"task {name!r} offset")
        if offset_ticks >= period_ticks:
            raise ValueError(f"task {name!r} offset {offset_s!r} s must be below its period")
        self._tasks.append(_Task(name, period_s, period_ticks, self._tick + offset_ticks, callback))

    # ----------------------------------------------------------------- running
    def stop(self) -> None:
        """Ask :meth:`run` to return after the current tick (callable from a task)."""
        self._stop = True

    def run(self, ticks: int | None = None, duration_s: float | None = None) -> None:
        """Run ``ticks`` ticks, or for ``duration_s`` of clock time, or until :meth:`stop`."""
        self._stop = False
        end_ns = None
        if duration_s is not None:
            start_ns = self._anchor_ns if self._anchor_ns is not None else self.clock.now_ns()
            end_ns = start_ns + self._tick * self.period_ns + round(duration_s * NS_PER_S)
        done = 0
        while not self._stop:
            if ticks is not None and done >= ticks:
                break
            if end_ns is not None and self.next_deadline_ns() >= end_ns:
                break
            self.run_tick()
            done += 1

    def next_deadline_ns(self) -> int:
        """Deadline of the next tick (the grid starts at the first call's clock time)."""
        if self._anchor_ns is None:
            self._anchor_ns = self.clock.now_ns()
        return self._anchor_ns + self._tick * self.period_ns

    def run_tick(self) -> None:
        """Wait for the next deadline, run the tasks due in it, apply the overrun policy."""
        clock = self.clock
        deadline_ns = self.next_deadline_ns()
        clock.wait_until_ns(deadline_ns)
        start_ns = clock.now_ns()
        self._record_lateness(start_ns - deadline_ns)
        tick = self._tick
        for task in self._tasks:
            if task.next_tick <= tick:
                task_start_ns = clock.now_ns()
                try:
                    task.callback(deadline_ns)
                except Exception:
                    task.errors += 1
                duration_ns = clock.now_ns() - task_start_ns
                if duration_ns > task.worst_ns:
                    task.worst_ns = duration_ns
                task.runs += 1
                task.next_tick += task.period_ticks
        end_ns = clock.now_ns()
        if end_ns - start_ns > self.worst_tick_ns:
            self.worst_tick_ns = end_ns - start_ns
        self.ticks += 1
        self._tick = tick + 1
        next_deadline_ns = deadline_ns + self.period_ns
        if end_ns > next_deadline_ns:
            self.overruns += 1
            if self.overrun_policy == "skip":
                missed = (end_ns - next_deadline_ns) // self.period_ns + 1
                self.missed_ticks += missed
                self._tick += missed
                for task in self._tasks:
                    while task.next_tick < self._tick:
                        task.next_tick += task.period_ticks
                        task.skipped += 1
            else:  # resync: next deadline one period after the end of this tick
                assert self._anchor_ns is not None
                self._anchor_ns = end_ns + self.period_ns - self._tick * self.period_ns

    # ----------------------------------------------------------------- statistics
    def _record_lateness(self, lateness_ns: int) -> None:
        if lateness_ns > self.lateness_max_ns:
            self.lateness_max_ns = lateness_ns
        if len(self._lateness_ns) < self._window:
            self._lateness_ns.append(lateness_ns)
        else:
            self._lateness_ns[self._lateness_index] = lateness_ns
            self._lateness_index = (self._lateness_index + 1) % self._window

    def lateness_samples_s(self) -> list[float]:
        """The lateness samples of the sliding window in s (in ring-buffer order)."""
        return [value / NS_PER_S for value in self._lateness_ns]

    def stats(self) -> SchedulerStats:
        """A snapshot of the statistics (sorting the window: call it outside the hot path)."""
        samples = sorted(self._lateness_ns)
        if samples:
            median_s = statistics.median(samples) / NS_PER_S
            p99_s = samples[min(len(samples) - 1, int(0.99 * len(samples)))] / NS_PER_S
        else:
            median_s = p99_s = 0.0
        return SchedulerStats(
            ticks=self.ticks,
            overruns=self.overruns,
            missed_ticks=self.missed_ticks,
            lateness_median_s=median_s,
            lateness_p99_s=p99_s,
            lateness_max_s=self.lateness_max_ns / NS_PER_S,
            worst_tick_duration_s=self.worst_tick_ns / NS_PER_S,
            tasks=tuple(
                TaskStats(t.name, t.period_s, t.runs, t.skipped, t.errors, t.worst_ns / NS_PER_S)
                for t in self._tasks
            ),
        )
