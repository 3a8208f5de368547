"""The Plant object the CAN nodes use: exact time advance, actuators, limits, robustness."""

from __future__ import annotations

import math

import pytest

from can_io.contract import MotorMode
from plant_sim.params import ParameterError, load_params, with_overrides
from plant_sim.plant import Plant, PlantInputs, PlantOutputs


@pytest.fixture(scope="module")
def params():
    return load_params()


def test_step_advances_exactly_dt(params) -> None:
    plant = Plant(params, "spring", initial_gear=1, vehicle_speed_m_s=10.0)
    out = None
    for _ in range(7):
        out = plant.step(PlantInputs(), 1e-3)
    assert isinstance(out, PlantOutputs)
    assert out.time_s == pytest.approx(7e-3)
    plant.step(PlantInputs(), 0.37e-3)  # not a multiple of the internal step
    assert plant.time_s == pytest.approx(7.37e-3)


def test_nan_inputs_do_not_raise_and_are_ignored(params) -> None:
    plant = Plant(params, "cone", initial_gear=2, vehicle_speed_m_s=15.0)
    bad = PlantInputs(math.nan, True, 7, math.inf, math.nan)
    for _ in range(20):
        out = plant.step(bad, 1e-3)
    assert math.isfinite(out.vehicle_speed_m_s)
    assert out.shift_force_actual_n == pytest.approx(0.0, abs=1e-9)
    assert out.engaged_gear == 2


def test_actuator_lag_limit_and_decay_when_disabled(params) -> None:
    plant = Plant(params, "spring", initial_gear=0, vehicle_speed_m_s=10.0)
    tau = params.actuator.time_constant_s
    out = plant.step(PlantInputs(10_000.0, True), tau)
    limit = params.actuator.force_limit_n
    assert out.shift_force_actual_n == pytest.approx(limit * (1 - math.exp(-1)), rel=0.02)
    for _ in range(30):
        out = plant.step(PlantInputs(10_000.0, True), 1e-3)
    assert out.shift_force_actual_n <= limit + 1e-9
    for _ in range(40):
        out = plant.step(PlantInputs(10_000.0, False), 1e-3)
    assert abs(out.shift_force_actual_n) < 0.01 * limit


def test_inverter_torque_and_power_limits(params) -> None:
    plant = Plant(params, "spring", initial_gear=1, vehicle_speed_m_s=5.0)
    for _ in range(50):
        out = plant.step(
            PlantInputs(motor_mode=MotorMode.TORQUE, motor_torque_request_nm=1e4), 1e-3
        )
    assert out.motor_torque_nm == pytest.approx(params.inverter.torque_limit_nm, rel=0.01)
    fast = Plant(params, "spring", initial_gear=1, vehicle_speed_m_s=25.0)
    for _ in range(50):
        out = fast.step(PlantInputs(motor_mode=MotorMode.TORQUE, motor_torque_request_nm=1e4), 1e-3)
    power = out.motor_torque_nm * out.motor_speed_rad_s
    assert power == pytest.approx(params.inverter.power_limit_w, rel=0.02)
    off = Plant(params, "spring", initial_gear=1, vehicle_speed_m_s=10.0, motor_torque_nm=50.0)
    for _ in range(50):
        out = off.step(PlantInputs(motor_mode=MotorMode.OFF), 1e-3)
    assert abs(out.motor_torque_nm) < 0.1


def test_speed_mode_tracks_the_request_in_neutral(params) -> None:
    plant = Plant(
        params, "spring", initial_gear=0, vehicle_speed_m_s=10.0, speed_difference_rad_s=20.0
    )
    target = plant.outputs().motor_speed_rad_s - 30.0
    for _ in range(400):
        out = plant.step(
            PlantInputs(motor_mode=MotorMode.SPEED, motor_speed_request_rad_s=target), 1e-3
        )
    assert out.motor_speed_rad_s == pytest.approx(target, abs=0.5)
    assert out.engaged_gear == 0


def test_in_gear_start_is_steady(params) -> None:
    plant = Plant(params, "spring", initial_gear=2, vehicle_speed_m_s=20.0, motor_torque_nm=40.0)
    first = plant.step(PlantInputs(motor_mode=MotorMode.TORQUE, motor_torque_request_nm=40.0), 1e-3)
    accels = [
        plant.step(
            PlantInputs(motor_mode=MotorMode.TORQUE, motor_torque_request_nm=40.0), 1e-3
        ).vehicle_accel_m_s2
        for _ in range(100)
    ]
    assert first.engaged_gear == 2 and first.sync_stage == 6
    assert max(accels) - min(accels) < 0.02 * abs(first.vehicle_accel_m_s2) + 1e-3


def test_bad_construction_is_a_one_line_parameter_error(params) -> None:
    with pytest.raises(ParameterError, match="synchronizer"):
        Plant(params, "magic")
    with pytest.raises(ParameterError, match="vehicle_speed_m_s"):
        Plant(params, "spring", vehicle_speed_m_s=math.nan)
    with pytest.raises(ParameterError, match="initial_gear"):
        Plant(params, "spring", initial_gear=3)


def test_rk4_integrator_option_runs(params) -> None:
    p = with_overrides(params, {"sim.integrator": "rk4"})
    plant = Plant(p, "spring", initial_gear=1, vehicle_speed_m_s=10.0, motor_torque_nm=30.0)
    out = plant.step(PlantInputs(motor_mode=MotorMode.TORQUE, motor_torque_request_nm=30.0), 5e-3)
    assert out.engaged_gear == 1 and math.isfinite(out.vehicle_accel_m_s2)


def test_named_constructors(params) -> None:
    geared = Plant.in_gear(params, "cone", gear=2, vehicle_speed_m_s=20.0, motor_torque_nm=30.0)
    assert geared.outputs().engaged_gear == 2
    neutral = Plant.in_neutral(params, "spring", target_gear=1, speed_difference_rad_s=2.0)
    out = neutral.outputs()
    assert out.engaged_gear == 0 and out.sleeve_position_m == 0.0
    ratio = params.powertrain.gear1_ratio
    dw = out.motor_speed_rad_s / ratio - out.output_shaft_speed_rad_s
    assert dw == pytest.approx(2.0, rel=1e-6)
