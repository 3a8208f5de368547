"""A real-time run that did not get the CPU in time says so, and what helps."""

from __future__ import annotations

import dataclasses

from can_io.scheduler import SchedulerStats
from tcu.commands.common import late_run_note

ON_TIME = SchedulerStats(
    ticks=1000,
    overruns=0,
    missed_ticks=0,
    lateness_median_s=2e-6,
    lateness_p99_s=40e-6,
    lateness_max_s=300e-6,
    worst_tick_duration_s=200e-6,
    tasks=(),
)


def test_a_run_on_time_says_nothing() -> None:
    assert late_run_note(ON_TIME, 0, 0.001) is None


def test_late_ticks_are_named_with_the_rx_faults_and_the_remedy() -> None:
    late = dataclasses.replace(ON_TIME, overruns=91, missed_ticks=276, lateness_max_s=0.0099)
    note = late_run_note(late, 3, 0.001)
    assert note is not None
    assert "91 of 1000 ticks overran their 1 ms period" in note
    assert "276 were missed" in note and "9.9 ms" in note and "3 RX faults" in note
    assert "chrt -f 20" in note and "realtime_priority" in note


def test_one_very_late_tick_alone_is_worth_the_note() -> None:
    assert late_run_note(dataclasses.replace(ON_TIME, lateness_max_s=0.02), 0, 0.001)
