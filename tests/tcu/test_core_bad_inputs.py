"""TcuCore with a toy gearbox fed values no sensor should give: non-finite and huge readings,
garbage enums and time steps never raise and count as invalid input."""

from __future__ import annotations

import dataclasses
import math

import pytest
from tcu_toy_plant import (
    run,
    run_until,
    started,
)

from tcu.types import (
    ActuatorState,
    FaultCode,
    MotorMode,
    ShiftPhase,
    ShiftRequest,
)

P = ShiftPhase


BAD_VALUES = [float("nan"), float("inf"), -float("inf"), 1e300]


@pytest.mark.parametrize("value", BAD_VALUES)
@pytest.mark.parametrize(
    "field",
    [
        "sleeve_position_m",
        "sleeve_velocity_m_s",
        "shift_force_actual_n",
        "motor_speed_rad_s",
        "motor_torque_nm",
        "output_shaft_speed_rad_s",
        "driver_torque_demand_nm",
    ],
)
def test_bad_values_never_raise_and_count_as_invalid(field: str, value: float) -> None:
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    run_until(core, toy, P.SPEED_SYNC)
    run(core, toy, 0.02)
    out = core.step(dataclasses.replace(toy.inputs(), **{field: value}), float("nan"))
    assert core.internal_error_count == 0
    for number in (out.shift_force_request_n, out.motor_torque_request_nm):
        assert math.isfinite(number)
    assert out.phase in (P.SAFE_NEUTRAL, P.SPEED_SYNC)  # vehicle data is not needed in sync
    assert not (field != "driver_torque_demand_nm" and out.phase is P.SPEED_SYNC)


def test_garbage_enums_and_dt_never_raise() -> None:
    core, toy = started()
    garbage = dataclasses.replace(
        toy.inputs(),
        actuator_state=99,  # type: ignore[arg-type]
        inverter_state=-1,  # type: ignore[arg-type]
        shift_request=5,  # type: ignore[arg-type]
    )
    for dt in (0.0, -1.0, float("inf"), 10.0):
        out = core.step(garbage, dt)
        assert math.isfinite(out.shift_force_request_n)
    assert core.internal_error_count == 0
    assert core.step(None, 0.001).motor_mode is MotorMode.OFF  # type: ignore[arg-type]
    assert core.internal_error_count == 1  # the last line of defence, counted


def test_actuator_state_values_are_read() -> None:
    core, toy = started()
    out = core.step(dataclasses.replace(toy.inputs(), actuator_state=ActuatorState.FAULT), 0.001)
    assert out.fault_code is FaultCode.ACTUATOR_REPORTED_FAULT and out.phase is P.IN_GEAR
