"""Injected clocks for the scheduler: a wall clock for real time, a manual clock for lockstep.

Times are integer nanoseconds on a monotonic time base (no float drift over long runs).

:class:`WallClock` sleeps until ``spin_window_s`` before a deadline (``time.sleep`` wakes up tens
of µs late on a general-purpose kernel), then busy-waits the rest on ``time.perf_counter_ns``.
:func:`apply_realtime` optionally asks for SCHED_FIFO, pins the process to one CPU, freezes
the garbage collector and shortens the timer slack; each request falls back quietly where the
OS refuses, and the report says what applied.
"""

from __future__ import annotations

import ctypes
import gc
import os
import sys
import time
from dataclasses import dataclass
from typing import Protocol

NS_PER_S = 1_000_000_000
_PR_SET_TIMERSLACK = 29  # linux/prctl.h


class Clock(Protocol):
    """A monotonic time source that can wait for a deadline."""

    def now_ns(self) -> int:
        """Current time in ns."""

    def wait_until_ns(self, deadline_ns: int) -> None:
        """Return at (or as soon as possible after) ``deadline_ns``."""


class ManualClock:
    """Simulated time: waiting jumps straight to the deadline; tests may ``advance`` it.

    A task that wants to model its own execution time advances the clock inside its callback.
    """

    def __init__(self, start_ns: int = 0) -> None:
        self._now_ns = start_ns

    def now_ns(self) -> int:
        return self._now_ns

    def wait_until_ns(self, deadline_ns: int) -> None:
        if deadline_ns > self._now_ns:
            self._now_ns = deadline_ns

    def advance_ns(self, duration_ns: int) -> None:
        """Let ``duration_ns`` pass (negative values are ignored: time is monotonic)."""
        if duration_ns > 0:
            self._now_ns += duration_ns

    def advance_s(self, duration_s: float) -> None:
        self.advance_ns(round(duration_s * NS_PER_S))


class WallClock:
    """Real time: coarse sleep, then a short precise spin on perf_counter_ns."""

    def __init__(self, spin_window_s: float = 200e-6) -> None:
        if not spin_window_s >= 0.0:
            raise ValueError(f"spin_window_s must be >= 0, got {spin_window_s!r}")
        self.spin_window_ns = round(spin_window_s * NS_PER_S)

    def now_ns(self) -> int:
        return time.perf_counter_ns()

    def wait_until_ns(self, deadline_ns: int) -> None:
        remaining_ns = deadline_ns - time.perf_counter_ns()
        if remaining_ns > self.spin_window_ns:
            time.sleep((remaining_ns - self.spin_window_ns) / NS_PER_S)
        while time.perf_counter_ns() < deadline_ns:
            pass


@dataclass(frozen=True, slots=True)
class RealtimeReport:
    """What :func:`apply_realtime` achieved (None/False = not requested or refused)."""

    fifo_priority: int | None
    cpu: int | None
    gc_frozen: bool
    notes: tuple[str, ...]
    timer_slack_ns: int | None = None

    def summary(self) -> str:
        parts = [
            f"SCHED_FIFO {self.fifo_priority}" if self.fifo_priority else "default scheduler",
            f"pinned to CPU {self.cpu}" if self.cpu is not None else "no CPU pinning",
            "gc frozen" if self.gc_frozen else "gc on",
            f"timer slack {self.timer_slack_ns} ns"
            if self.timer_slack_ns is not None
            else "default timer slack",
        ]
        return ", ".join(parts) + "".join(f"; {note}" for note in self.notes)


def apply_realtime(
    priority: int = 0, cpu: int = -1, gc_freeze: bool = False, timer_slack_ns: int = 0
) -> RealtimeReport:
    """Request real-time settings for the calling process; never raises.

    ``priority`` > 0 asks for SCHED_FIFO at that priority, ``cpu`` ≥ 0 pins to that CPU,
    ``gc_freeze`` moves all current objects to the permanent generation and disables the
    cyclic collector (undo with :func:`release_gc`), ``timer_slack_ns`` > 0 sets the calling
    thread's timer slack (Linux prctl; the default 50 µs slack makes every sleep wake late).
    """
    notes: list[str] = []
    applied_priority: int | None = None
    applied_cpu: int | None = None
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            applied_priority = priority
        except (AttributeError, OSError, ValueError) as error:
            notes.append(f"SCHED_FIFO refused ({type(error).__name__})")
    if cpu >= 0:
        try:
            os.sched_setaffinity(0, {cpu})
            applied_cpu = cpu
        except (AttributeError, OSError, ValueError) as error:
            notes.append(f"CPU pinning refused ({type(error).__name__})")
    applied_slack: int | None = None
    if timer_slack_ns > 0:
        try:
            if not sys.platform.startswith("linux"):
                raise OSError("not Linux")
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_TIMERSLACK, timer_slack_ns, 0, 0, 0) != 0:
                raise OSError(ctypes.get_errno(), "prctl")
            applied_slack = timer_slack_ns
        except (AttributeError, OSError) as error:
            notes.append(f"timer slack refused ({type(error).__name__})")
    if gc_freeze:
        gc.collect()
        gc.freeze()
        gc.disable()
    return RealtimeReport(applied_priority, applied_cpu, gc_freeze, tuple(notes), applied_slack)


def release_gc() -> None:
    """Undo the gc part of :func:`apply_realtime`."""
    gc.unfreeze()
    gc.enable()
