"""The shipped TCU calibration and the shipped plant describe the same gearbox.

They are separate configurations on purpose (a real TCU is calibrated, not told the plant's
parameters), so nothing keeps them equal except this test.
"""

from __future__ import annotations

import pytest

from plant_sim.params import load_params
from tcu.config import load_config


def test_gear_ratios_match() -> None:
    tcu, plant = load_config(), load_params()
    assert tcu.geometry.gear1_ratio == pytest.approx(plant.powertrain.gear1_ratio)
    assert tcu.geometry.gear2_ratio == pytest.approx(plant.powertrain.gear2_ratio)


def test_sleeve_positions_match() -> None:
    tcu, plant = load_config(), load_params()
    assert tcu.geometry.sleeve_engaged_position_m == pytest.approx(plant.sleeve.engaged_position_m)
    # the TCU calls a gear engaged no later than the plant's own engaged detection
    assert tcu.geometry.engaged_threshold_m <= plant.sleeve.engaged_detect_m
    assert tcu.geometry.neutral_window_m >= plant.sleeve.neutral_band_m
