"""The real-time plant never integrates more than its step cap in one tick."""

from __future__ import annotations

import uuid

import pytest

from can_io.bus import BusConfig, BusesConfig
from plant_sim.service import REALTIME_STEP_MAX_S, PlantService, PlantServiceConfig


def test_a_stalled_plant_falls_behind_instead_of_taking_a_long_step() -> None:
    buses = BusesConfig.shared(BusConfig(interface="virtual", channel=uuid.uuid4().hex))
    plant = PlantService(PlantServiceConfig(buses=buses, time_mode="realtime"))
    try:
        plant.realtime_tick(0.0)
        plant.realtime_tick(0.001)
        assert plant.plant.time_s == pytest.approx(0.001)
        plant.realtime_tick(0.501)  # the process stalled for half a second
        assert plant.plant.time_s == pytest.approx(0.001 + REALTIME_STEP_MAX_S)
        assert plant.lag_s == pytest.approx(0.5 - REALTIME_STEP_MAX_S)
        assert plant.now_s == 0.501  # the wall time, not the three ticks' 3 ms
        plant.realtime_tick(0.502)
        assert plant.plant.time_s == pytest.approx(0.002 + REALTIME_STEP_MAX_S)
    finally:
        plant.close()
