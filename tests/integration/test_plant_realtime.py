"""The real-time plant never integrates more than its step cap in one tick."""

from __future__ import annotations

import uuid

import pytest

from can_io.bus import BusConfig, BusesConfig
from can_io.clock import ManualClock
from plant_sim.service import REALTIME_STEP_MAX_S, PlantService, PlantServiceConfig


def test_a_stalled_plant_falls_behind_instead_of_taking_a_long_step() -> None:
    buses = BusesConfig.shared(BusConfig(interface="virtual", channel=uuid.uuid4().hex))
    clock = ManualClock()
    plant = PlantService(PlantServiceConfig(buses=buses, time_mode="realtime"), clock=clock)
    scheduler = plant.runtime.scheduler
    try:
        scheduler.run_tick()
        scheduler.run_tick()
        assert plant.plant.time_s == pytest.approx(0.001)
        clock.advance_s(0.5)  # the process stalls for half a second
        scheduler.run_tick()  # the tick due at 2 ms runs at 501 ms: one capped step
        assert plant.plant.time_s == pytest.approx(0.001 + REALTIME_STEP_MAX_S)
        assert plant.lag_s == pytest.approx(0.5 - REALTIME_STEP_MAX_S)
        assert plant.now_s() == pytest.approx(0.501)  # the wall time, not the three ticks' 3 ms
        assert scheduler.missed_ticks > 0  # the ticks due in the stall are not repeated
        scheduler.run_tick()  # the next one on the grid, 1 ms later
        assert plant.plant.time_s == pytest.approx(0.002 + REALTIME_STEP_MAX_S)
        assert plant.overruns == 1
    finally:
        plant.close()
