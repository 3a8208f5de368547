"""Fixed-rate executive with the manual clock (exact) and a short wall-clock smoke run."""

from __future__ import annotations

import itertools

import pytest

from can_io.clock import ManualClock, WallClock, apply_realtime
from can_io.scheduler import Scheduler

MS = 1_000_000


def test_exact_ordering_and_counts_over_10000_ticks() -> None:
    clock = ManualClock()
    scheduler = Scheduler(clock, 0.001)
    log: list[tuple[str, int]] = []
    for name, period_s, offset_s in (
        ("actuator", 0.001, 0.0),
        ("motor", 0.005, 0.001),
        ("status", 0.010, 0.002),
        ("health", 0.100, 0.0),
    ):
        scheduler.add_task(name, period_s, lambda d, n=name: log.append((n, d)), offset_s)
    scheduler.run(ticks=10_000)

    counts = {
        name: sum(1 for n, _ in log if n == name)
        for name in ("actuator", "motor", "status", "health")
    }
    assert counts == {"actuator": 10_000, "motor": 2_000, "status": 1_000, "health": 100}
    expected: list[tuple[str, int]] = []
    for tick in range(10_000):
        deadline = tick * MS
        expected.append(("actuator", deadline))
        if tick % 5 == 1:
            expected.append(("motor", deadline))
        if tick % 10 == 2:
            expected.append(("status", deadline))
        if tick % 100 == 0:
            expected.append(("health", deadline))
    assert log == expected
    stats = scheduler.stats()
    assert stats.ticks == 10_000
    assert stats.overruns == stats.missed_ticks == 0
    assert stats.lateness_max_s == 0.0
    assert clock.now_ns() == 9_999 * MS


def test_skip_policy_drops_and_counts_missed_ticks() -> None:
    clock = ManualClock()
    scheduler = Scheduler(clock, 0.001, overrun_policy="skip")
    seen: list[int] = []

    def actuator(deadline_ns: int) -> None:
        seen.append(deadline_ns)
        if deadline_ns == 100 * MS:
            clock.advance_ns(2 * MS + MS // 2)  # this tick takes 2.5 periods

    status: list[int] = []
    scheduler.add_task("actuator", 0.001, actuator)
    scheduler.add_task("status", 0.002, status.append, offset_s=0.001)
    scheduler.run(ticks=200)
    stats = scheduler.stats()
    assert stats.overruns == 1
    assert stats.missed_ticks == 2  # deadlines 101 and 102 ms had passed at 102.5 ms
    assert 101 * MS not in seen and 102 * MS not in seen
    assert seen[100:102] == [100 * MS, 103 * MS]  # no burst: next tick on the original grid
    assert stats.tasks[1].skipped == 1  # status was due at 101 ms
    assert 103 * MS in status  # status keeps its odd-ms grid
    assert all(d % (2 * MS) == MS for d in status)
    assert stats.tasks[0].worst_duration_s == pytest.approx(0.0025)


def test_resync_policy_reanchors_the_grid() -> None:
    clock = ManualClock()
    scheduler = Scheduler(clock, 0.001, overrun_policy="resync")
    seen: list[int] = []

    def actuator(deadline_ns: int) -> None:
        seen.append(deadline_ns)
        if deadline_ns == 10 * MS:
            clock.advance_ns(MS + MS // 2)

    scheduler.add_task("actuator", 0.001, actuator)
    scheduler.run(ticks=13)
    assert scheduler.stats().overruns == 1
    assert scheduler.stats().missed_ticks == 0
    assert seen[10:13] == [10 * MS, 12 * MS + MS // 2, 13 * MS + MS // 2]


def test_lateness_statistics_with_a_late_clock() -> None:
    class LateClock(ManualClock):
        def wait_until_ns(self, deadline_ns: int) -> None:
            super().wait_until_ns(deadline_ns + (50_000 if deadline_ns % (200 * MS) else 300_000))

    scheduler = Scheduler(LateClock(), 0.001)
    scheduler.add_task("a", 0.001, lambda d: None)
    scheduler.run(ticks=1000)
    stats = scheduler.stats()
    assert stats.lateness_median_s == pytest.approx(50e-6)
    assert stats.lateness_p99_s == pytest.approx(50e-6)  # 0.5 % of ticks are 300 µs late
    assert stats.lateness_max_s == pytest.approx(300e-6)


def test_duration_stop_and_task_errors() -> None:
    clock = ManualClock()
    scheduler = Scheduler(clock, 0.001)
    calls: list[int] = []

    def failing(deadline_ns: int) -> None:
        raise RuntimeError("boom")

    def counting(deadline_ns: int) -> None:
        calls.append(deadline_ns)
        if len(calls) == 50:
            scheduler.stop()

    scheduler.add_task("failing", 0.001, failing)
    scheduler.add_task("counting", 0.001, counting)
    scheduler.run(duration_s=1.0)
    assert len(calls) == 50
    assert scheduler.stats().tasks[0].errors == 50
    scheduler.run(duration_s=0.010)  # continues on the same grid
    assert len(calls) == 60


@pytest.mark.parametrize(
    ("period_s", "offset_s", "message"),
    [
        (0.0015, 0.0, "not a whole multiple"),
        (0.005, 0.0005, "not a whole multiple"),
        (0.005, 0.005, "must be below its period"),
    ],
)
def test_task_validation(period_s: float, offset_s: float, message: str) -> None:
    scheduler = Scheduler(ManualClock(), 0.001)
    with pytest.raises(ValueError, match=message):
        scheduler.add_task("t", period_s, lambda d: None, offset_s)


def test_construction_errors() -> None:
    scheduler = Scheduler(ManualClock(), 0.001)
    scheduler.add_task("t", 0.001, lambda d: None)
    with pytest.raises(ValueError, match="registered twice"):
        scheduler.add_task("t", 0.001, lambda d: None)
    with pytest.raises(ValueError, match="overrun_policy 'burst' unknown"):
        Scheduler(ManualClock(), 0.001, overrun_policy="burst")
    with pytest.raises(ValueError, match="base_period_s"):
        Scheduler(ManualClock(), 0.0)


def test_wall_clock_runs_on_real_time() -> None:
    """A 20 ms real-time run: exact tick count, deadlines on the grid, never early."""
    clock = WallClock(spin_window_s=200e-6)
    scheduler = Scheduler(clock, 0.001)
    starts: list[tuple[int, int]] = []
    scheduler.add_task("t", 0.001, lambda d: starts.append((d, clock.now_ns())))
    scheduler.run(ticks=20)
    assert len(starts) == 20
    deadlines = [d for d, _ in starts]
    assert [b - a for a, b in itertools.pairwise(deadlines)] == [MS] * 19 or (
        scheduler.stats().missed_ticks > 0
    )
    assert all(now >= deadline for deadline, now in starts)


def test_apply_realtime_falls_back_quietly() -> None:
    report = apply_realtime(priority=0, cpu=-1, gc_freeze=False)
    assert report.fifo_priority is None and report.cpu is None and not report.gc_frozen
    report = apply_realtime(priority=1, cpu=10_000)  # probably refused here; must not raise
    assert report.cpu is None
    assert isinstance(report.summary(), str)


def test_timer_slack_is_applied_or_reported() -> None:
    report = apply_realtime(timer_slack_ns=1000)
    try:
        assert report.timer_slack_ns == 1000 or any("timer slack" in n for n in report.notes)
    finally:
        apply_realtime(timer_slack_ns=50_000)  # the Linux default
