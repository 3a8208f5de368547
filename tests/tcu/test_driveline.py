"""Torque shaping, the driveline observer and active damping, each against a model whose
answer is known."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest

from tcu.config import TcuConfig, TcuConfigError, config_from_mapping
from tcu.config_driveline import TorqueShapingConfig
from tcu.control.driveline import (
    DrivelineObserver,
    TorqueShaper,
    damping_torque_nm,
    lash_damping_torque_nm,
    torque_rate_limit_nm_s,
)

DT_S = 0.001


def test_the_torque_rate_follows_the_wheel_side_jerk_through_each_gear() -> None:
    config = TcuConfig()
    d = config.driveline
    jerk = config.torque_shaping.shift_jerk_max_m_s3
    for ratio in (config.geometry.gear1_ratio, config.geometry.gear2_ratio):
        rate = torque_rate_limit_nm_s(config, ratio, jerk)
        # the wheel force's rate over the mass is the jerk
        wheel_force_rate_n_s = rate * ratio * d.final_drive_ratio / d.wheel_radius_m
        assert wheel_force_rate_n_s / d.vehicle_mass_kg == pytest.approx(jerk)
    # gear 1 multiplies the torque twice as much as gear 2: half the rate
    assert torque_rate_limit_nm_s(config, 2.4, jerk) == pytest.approx(
        torque_rate_limit_nm_s(config, 1.2, jerk) / 2.0
    )


def test_the_torque_rate_never_exceeds_the_ramp_rate_limit() -> None:
    config = TcuConfig()
    assert torque_rate_limit_nm_s(config, 1.2, 1000.0) == config.sequencer.torque_ramp_rate_nm_s


def _shape(shaper: TorqueShaper, goal: float, rate_max: float, steps: int) -> list[float]:
    return [shaper.update(goal, rate_max, DT_S) for _ in range(steps)]


def test_the_shaper_arrives_at_its_goal_without_overshoot_within_its_limits() -> None:
    rise_s, rate_max = 0.03, 200.0
    shaper = TorqueShaper(rise_s)
    shaper.reset(60.0)
    values = [60.0, *_shape(shaper, 0.0, rate_max, 600)]
    rates = [(b - a) / DT_S for a, b in itertools.pairwise(values)]
    assert values[-1] == 0.0 and shaper.at(0.0)
    assert min(values) >= 0.0  # no overshoot
    assert max(abs(r) for r in rates) <= rate_max + 1e-9
    accel_max = rate_max / rise_s
    changes = [abs(b - a) / DT_S for a, b in itertools.pairwise(rates)]
    # the rate changes at most at its limit, apart from the stop at the goal itself
    assert sorted(changes)[-2] <= accel_max * 1.01
    # 60 N·m at 200 N·m/s is 0.3 s, plus about one rise time for the two corners
    arrival_s = next(i for i, v in enumerate(values) if v == 0.0) * DT_S
    assert 0.3 < arrival_s < 0.3 + 2 * rise_s


def test_the_shaper_turns_round_smoothly_when_its_goal_jumps_back() -> None:
    shaper = TorqueShaper(0.03)
    _shape(shaper, 100.0, 200.0, 100)
    rising = shaper.rate
    assert rising > 0.0
    shaper.update(0.0, 200.0, DT_S)
    # the rate falls through zero within its limit instead of reversing at once
    assert rising - shaper.rate == pytest.approx(200.0 / 0.03 * DT_S)
    values = _shape(shaper, 0.0, 200.0, 1000)
    assert values[-1] == 0.0 and min(values) >= 0.0


def _observed_transmitted_nm(load_nm: float, motor_nm: float, steps: int) -> float:
    """A rigid motor side (the calibration's inertia) with a load torque, its speed sampled
    every 5 ms as INV_Status sends it."""
    config = TcuConfig()
    inertia = config.driveline.motor_side_inertia_kg_m2
    observer = DrivelineObserver(config)
    speed = 300.0
    estimate = math.nan
    for k in range(steps):
        speed += DT_S * (motor_nm - load_nm) / inertia
        estimate = observer.update_transmitted(speed, motor_nm, k % 5 == 0, k * DT_S, DT_S)
    return estimate


@pytest.mark.parametrize("load_nm", [-30.0, 0.0, 12.0, 55.0])
def test_the_observer_finds_the_torque_the_input_shaft_transmits(load_nm: float) -> None:
    assert _observed_transmitted_nm(load_nm, motor_nm=20.0, steps=300) == pytest.approx(
        load_nm, abs=0.5
    )


def test_the_observer_knows_nothing_before_its_first_sample() -> None:
    observer = DrivelineObserver(TcuConfig())
    assert math.isnan(observer.update_transmitted(300.0, 20.0, False, 0.0, DT_S))


def _twist_rates(offset: float, amplitude: float, steps: int) -> list[float]:
    """Gear 1 at 8 m/s, accelerating at 1 m/s²; the output shaft runs ``offset`` (a fraction)
    faster than the wheels say, plus a 4 Hz twist-rate oscillation of ``amplitude`` (rad/s at
    the output shaft)."""
    config = TcuConfig()
    d = config.driveline
    ratio = config.geometry.gear1_ratio
    observer = DrivelineObserver(config)
    rates = []
    for k in range(steps):
        t = k * DT_S
        v = 8.0 + 1.0 * t
        shaft = d.final_drive_ratio * v / d.wheel_radius_m * (1.0 + offset)
        shaft += amplitude * math.sin(2.0 * math.pi * 4.0 * t)
        rates.append(observer.update_twist(shaft, v, ratio, DT_S))
    return rates


def test_a_rigid_accelerating_driveline_has_no_twist_rate() -> None:
    assert max(abs(r) for r in _twist_rates(0.0, 0.0, 1000)) < 1e-9


def test_a_wrong_wheel_radius_is_washed_out_of_the_twist_rate() -> None:
    rates = _twist_rates(0.01, 0.0, 3000)  # 1 %: about 1.2 rad/s at the output shaft
    # what is left is the washout's lag behind the offset growing with the speed
    assert abs(rates[-1]) < 0.05 * abs(max(rates, key=abs))


def test_the_twist_rate_follows_a_shuffle_oscillation_through_the_gear() -> None:
    amplitude = 1.0
    rates = _twist_rates(0.0, amplitude, 2000)
    late = rates[1000:]
    # at the motor: the gear's ratio times the output shaft's oscillation, little attenuated
    ratio = TcuConfig().geometry.gear1_ratio
    assert 0.8 * ratio * amplitude < max(late) < 1.05 * ratio * amplitude


def test_damping_opposes_the_twist_rate_within_its_limit() -> None:
    config = TcuConfig()
    s = config.torque_shaping
    assert damping_torque_nm(config, 1.0) == pytest.approx(-s.damping_gain_nm_s_rad)
    assert damping_torque_nm(config, -1.0) == pytest.approx(s.damping_gain_nm_s_rad)
    assert damping_torque_nm(config, 1e6) == -s.damping_torque_max_nm
    assert damping_torque_nm(config, math.nan) == 0.0


def test_damping_switched_off_in_the_calibration_gives_no_torque() -> None:
    config = dataclasses.replace(TcuConfig(), torque_shaping=TorqueShapingConfig(damping=False))
    assert damping_torque_nm(config, 5.0) == 0.0


def test_a_damping_filter_slower_than_its_washout_is_refused_with_the_key_named() -> None:
    with pytest.raises(TcuConfigError, match=r"torque_shaping\.damping_filter_s"):
        config_from_mapping(
            {"torque_shaping": {"damping_filter_s": 0.05, "damping_washout_s": 0.04}}
        )


def _lash_rates(free_from_s: float, net_nm: float, steps: int) -> list[float]:
    """The lash rate's error, gear 2 at 10 m/s accelerating at 0.5 m/s² with the motor in
    contact; from ``free_from_s`` the motor side runs free across the backlash with ``net_nm``
    more than it transmits. Motor speed sampled every 5 ms as INV_Status sends it, the output
    shaft every 1 ms."""
    config = TcuConfig()
    d = config.driveline
    ratio = config.geometry.gear2_ratio
    observer = DrivelineObserver(config)
    relative_rad_s = 0.0
    errors = []
    for k in range(steps):
        t = k * DT_S
        v = 10.0 + 0.5 * t
        shaft = d.final_drive_ratio * v / d.wheel_radius_m
        if t >= free_from_s:
            relative_rad_s += DT_S * net_nm / d.motor_side_inertia_kg_m2
        motor = ratio * shaft + relative_rad_s
        errors.append(observer.update_lash(motor, k % 5 == 0, shaft, ratio) - relative_rad_s)
    return errors


def test_the_lash_rate_is_idle_while_the_motor_turns_with_the_output_shaft() -> None:
    errors = _lash_rates(free_from_s=10.0, net_nm=0.0, steps=1000)
    assert max(abs(e) for e in errors) < 1e-9


def test_the_lash_rate_follows_the_motor_running_free_across_the_backlash() -> None:
    # 10 N·m free on the motor side: about 60 rad/s per second of relative speed; held between
    # samples, the lash rate is at most one sample interval behind
    errors = _lash_rates(free_from_s=0.5, net_nm=10.0, steps=560)
    relative_rad_s = 10.0 / TcuConfig().driveline.motor_side_inertia_kg_m2 * 0.06
    assert max(abs(e) for e in errors[-20:]) < 0.1 * relative_rad_s


def test_the_lash_rate_is_forgotten_with_the_twist_out_of_gear() -> None:
    observer = DrivelineObserver(TcuConfig())
    observer.update_lash(300.0, True, 100.0, 2.4)
    observer.reset_twist()
    assert math.isnan(observer.lash_rate_rad_s)


def test_lash_damping_opposes_the_relative_speed_within_its_limit() -> None:
    config = TcuConfig()
    s = config.torque_shaping
    assert s.lash_damping_gain_nm_s_rad > 0.0  # shipped on
    assert lash_damping_torque_nm(config, 1.0) == pytest.approx(-s.lash_damping_gain_nm_s_rad)
    assert lash_damping_torque_nm(config, -1.0) == pytest.approx(s.lash_damping_gain_nm_s_rad)
    assert lash_damping_torque_nm(config, 1e6) == -s.lash_damping_torque_max_nm
    assert lash_damping_torque_nm(config, math.nan) == 0.0
    off = dataclasses.replace(config, torque_shaping=TorqueShapingConfig(damping=False))
    assert lash_damping_torque_nm(off, 5.0) == 0.0
