"""The node runtime both services run on: its ticks' times and steps on the scheduler's grid,
lockstep ticks between two nodes, stopping, and the collector kept out of a real-time loop."""

from __future__ import annotations

import gc
import uuid

import can
import pytest

from can_io.bus import BusConfig, BusesConfig
from can_io.clock import ManualClock
from can_io.codec import Codec
from can_io.lockstep import LockstepConfig
from can_io.node_io import NodeIo
from can_io.node_runtime import NodeRuntime, NodeTiming

CODEC = Codec()


def _buses() -> BusesConfig:
    return BusesConfig.shared(BusConfig(interface="memory", channel=uuid.uuid4().hex))


class Ticks:
    def __init__(self) -> None:
        self.seen: list[tuple[int, float, float]] = []

    def __call__(self, frames: list[can.Message], now_s: float, dt_s: float) -> None:
        self.seen.append((len(frames), now_s, dt_s))


def test_a_late_real_time_tick_is_stamped_when_it_runs_and_gets_the_whole_time_since() -> None:
    clock = ManualClock()
    io = NodeIo(CODEC, ["TCU"], _buses(), now_s=lambda: 0.0)
    ticks = Ticks()
    runtime = NodeRuntime(io, NodeTiming(0.001, first_dt_s=0.0), ticks, clock=clock)
    try:
        runtime.scheduler.run_tick()
        runtime.scheduler.run_tick()
        clock.advance_s(0.0105)  # a stall of ten periods and a half
        runtime.scheduler.run_tick()  # the tick due at 2 ms, run at 11.5 ms
        runtime.scheduler.run_tick()  # the next one still ahead on the grid: 12 ms
        times = [(round(now, 9), round(dt, 9)) for _, now, dt in ticks.seen]
        assert times == [(0.0, 0.0), (0.001, 0.001), (0.0115, 0.0105), (0.012, 0.0005)]
        assert runtime.ticks == 4
        assert runtime.now_s() == pytest.approx(0.012)
    finally:
        io.close()


def test_two_lockstep_nodes_tick_in_turn_and_each_gets_what_the_other_sent() -> None:
    buses = _buses()
    tcu_io = NodeIo(
        CODEC, ["TCU"], buses, now_s=lambda: 0.0, lockstep=LockstepConfig(peers=("SAC",))
    )
    sac_io = NodeIo(
        CODEC, ["SAC"], buses, now_s=lambda: 0.0, lockstep=LockstepConfig(peers=("TCU",))
    )
    tcu_ticks, sac_ticks = Ticks(), Ticks()

    def sac_tick(frames: list[can.Message], now_s: float, dt_s: float) -> None:
        sac_ticks(frames, now_s, dt_s)
        sac_io.send([CODEC.encode("SAC_Status", {}, timestamp_s=now_s)], now_s)

    tcu = NodeRuntime(tcu_io, NodeTiming(0.001, first_dt_s=0.001), tcu_ticks)
    sac = NodeRuntime(sac_io, NodeTiming(0.001, first_dt_s=0.0), sac_tick)
    try:
        tcu.start()
        sac.start()
        for _ in range(5):
            tcu.lockstep_tick()
            sac.lockstep_tick()
        # one tick of transport delay: tick k of the TCU holds the SAC's frame of tick k - 1
        assert [n for n, _, _ in tcu_ticks.seen] == [0, 1, 1, 1, 1]
        assert [round(now, 9) for _, now, _ in tcu_ticks.seen] == [0.0, 0.001, 0.002, 0.003, 0.004]
        assert tcu_ticks.seen[0][2] == 0.001
        assert sac_ticks.seen[0][2] == 0.0
    finally:
        tcu_io.close()
        sac_io.close()


def test_a_stop_asked_before_the_loop_begins_is_kept() -> None:
    io = NodeIo(CODEC, ["TCU"], _buses(), now_s=lambda: 0.0)
    ticks = Ticks()
    runtime = NodeRuntime(io, NodeTiming(0.001, first_dt_s=0.0), ticks, clock=ManualClock())
    try:
        runtime.request_stop()  # a SIGTERM during start-up
        runtime.run(duration_s=1.0)
        assert ticks.seen == []
    finally:
        io.close()


def test_a_real_time_run_freezes_what_start_up_made_out_of_the_collector_s_sight() -> None:
    io = NodeIo(CODEC, ["TCU"], _buses(), now_s=lambda: 0.0)
    ticks = Ticks()
    runtime = NodeRuntime(io, NodeTiming(0.001, first_dt_s=0.0), ticks, clock=ManualClock())
    gc.unfreeze()
    try:
        runtime.run(duration_s=0.01)
        assert len(ticks.seen) == 10
        assert gc.get_freeze_count() > 0
        assert gc.isenabled()  # frozen, not switched off: cycles the loop makes are collected
    finally:
        gc.unfreeze()
        io.close()


def test_after_its_run_a_node_reports_the_time_it_stopped_at_not_the_time_since() -> None:
    clock = ManualClock()
    io = NodeIo(CODEC, ["TCU"], _buses(), now_s=lambda: 0.0)
    runtime = NodeRuntime(io, NodeTiming(0.001, first_dt_s=0.0), Ticks(), clock=clock)
    try:
        runtime.run(duration_s=0.01)
        stopped_s = runtime.now_s()
        clock.advance_s(40.0)  # the plant computing its shift KPIs after the run
        assert runtime.now_s() == stopped_s
        assert stopped_s == pytest.approx(0.009, abs=0.0015)
    finally:
        gc.unfreeze()
        io.close()
