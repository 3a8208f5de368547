"""docs/shift-quality.md states the calibration's values: they are the shipped ones."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tcu.config import TcuConfig
from tcu.control.driveline import torque_rate_limit_nm_s

DOC = (Path(__file__).resolve().parents[2] / "docs" / "shift-quality.md").read_text()
CONFIG = TcuConfig()
SCALE = {"ms": 1e-3, "s": 1.0, "m/s³": 1.0, "N·m": 1.0, "rad/s": 1.0, "N·m per rad/s": 1.0}
# `key` (value unit ...): a calibration key with the value the text gives it
STATED = re.findall(r"`(\w+)` \((\d+(?:\.\d+)?) (ms|s|m/s³|N·m per rad/s|N·m|rad/s)\b", DOC)


def _shipped(key: str) -> float:
    for section in (CONFIG.torque_shaping, CONFIG.driveline, CONFIG.sequencer, CONFIG.speed_sync):
        if hasattr(section, key):
            return float(getattr(section, key))
    raise AssertionError(f"docs/shift-quality.md names `{key}`, which no section has")


def test_the_doc_states_values_for_the_torque_shaping_keys() -> None:
    keys = {key for key, _, _ in STATED}
    assert {"shift_jerk_max_m_s3", "in_gear_jerk_max_m_s3", "jerk_rise_s"} <= keys
    assert {"transmitted_zero_nm", "damping_gain_nm_s_rad", "damping_torque_max_nm"} <= keys
    assert {"lash_damping_gain_nm_s_rad", "lash_damping_torque_max_nm"} <= keys


@pytest.mark.parametrize(("key", "value", "unit"), STATED)
def test_each_value_the_doc_states_is_the_shipped_one(key: str, value: str, unit: str) -> None:
    assert float(value) * SCALE[unit] == pytest.approx(_shipped(key))


def test_the_torque_rates_the_doc_states_follow_from_the_shipped_jerk() -> None:
    jerk = CONFIG.torque_shaping.shift_jerk_max_m_s3
    gear1 = torque_rate_limit_nm_s(CONFIG, CONFIG.geometry.gear1_ratio, jerk)
    gear2 = torque_rate_limit_nm_s(CONFIG, CONFIG.geometry.gear2_ratio, jerk)
    assert f"gear 1:\n{round(gear1)} N·m/s" in DOC or f"gear 1: {round(gear1)} N·m/s" in DOC
    assert f"gear 2: {round(gear2)} N·m/s" in DOC


def test_the_sport_calibration_is_the_shipped_one_with_faster_torque_phases() -> None:
    import dataclasses

    from tcu.config import load_config

    sport = load_config(Path(__file__).resolve().parents[2] / "tcu" / "data" / "tcu_sport.toml")
    faster = sport.torque_shaping.shift_jerk_max_m_s3
    assert faster > CONFIG.torque_shaping.shift_jerk_max_m_s3
    shaping = dataclasses.replace(
        sport.torque_shaping, shift_jerk_max_m_s3=CONFIG.torque_shaping.shift_jerk_max_m_s3
    )
    assert dataclasses.replace(sport, torque_shaping=shaping) == CONFIG
    assert f"sport calibration (`tcu/data/tcu_sport.toml`, {faster:g} m/s³)" in DOC
