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
        scheduler.run_tick()  # the tick due at 2 ms, late; the ones due in the stall are dropped
        assert plant.plant.time_s == pytest.approx(0.002)
        assert scheduler.missed_ticks > 0
        scheduler.run_tick()  # the next one on the grid, 500 ms after the last one run
        assert plant.plant.time_s == pytest.approx(0.002 + REALTIME_STEP_MAX_S)
        assert plant.lag_s == pytest.approx(0.5 - REALTIME_STEP_MAX_S)
        assert plant.now_s() == pytest.approx(0.502)  # the wall time, not the four ticks' 4 ms
        scheduler.run_tick()
        assert plant.plant.time_s == pytest.approx(0.003 + REALTIME_STEP_MAX_S)
        assert plant.overruns == 1
    finally:
        plant.close()
