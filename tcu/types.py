"""I/O types of the TCU core (SI units, the conventions below and docs/can-contract.md), and the
contract's enumerations it speaks in (defined once, beside the DBC, in can_io/contract.py).

Sign conventions: sleeve position x = 0 at neutral, positive towards gear 2, negative towards
gear 1; shift force positive pushes towards gear 2; motor speed positive driving forwards.
"""

from __future__ import annotations

from dataclasses import dataclass

from can_io.contract import (
    ActuatorState,
    FaultCode,
    Gear,
    InverterState,
    MotorMode,
    ShiftPhase,
    ShiftRequest,
)

__all__ = [
    "TIME_EPS_S",
    "ActuatorState",
    "FaultCode",
    "Gear",
    "InverterState",
    "MotorMode",
    "ShiftPhase",
    "ShiftRequest",
    "TcuInputs",
    "TcuOutputs",
]

# timers accumulate dt; comparing against budget - TIME_EPS_S keeps n·dt == budget from missing
# by a rounding error (sequencer timers, guard sample ages)
TIME_EPS_S = 1e-9


@dataclass(frozen=True, slots=True)
class TcuInputs:
    """Decoded inputs of one TCU cycle.

    Fields of a group whose ``*_valid`` flag is False carry the last valid value or 0; the core
    does not use them. Units: m, m/s, N, rad/s, N·m, m/s². Conventions as in the module docstring.
    """

    time_s: float
    # shift actuator (SAC_Status)
    sleeve_position_m: float
    sleeve_velocity_m_s: float
    shift_force_actual_n: float
    actuator_state: ActuatorState
    actuator_valid: bool
    # inverter (INV_Status)
    motor_speed_rad_s: float
    motor_torque_nm: float
    inverter_state: InverterState
    inverter_valid: bool
    # transmission sensor module (TSM_Speeds)
    output_shaft_speed_rad_s: float
    speed_valid: bool
    # vehicle control unit (VCU_Request, VCU_Vehicle)
    driver_torque_demand_nm: float
    shift_request: ShiftRequest
    vehicle_speed_m_s: float
    vehicle_accel_m_s2: float
    vehicle_valid: bool
    # age of the SAC_Status values (s): 0 when a new frame arrived for this cycle
    actuator_age_s: float = 0.0
    # age of the INV_Status values (s), likewise (INV_Status comes every 5 ms)
    inverter_age_s: float = 0.0


@dataclass(frozen=True, slots=True)
class TcuOutputs:
    """Commands and status of one TCU cycle.

    Feed TCU_ShiftCmd (force N, positive towards gear 2), TCU_MotorCmd (torque N·m, speed rad/s)
    and TCU_Status.
    """

    shift_actuator_enable: bool
    shift_force_request_n: float
    motor_mode: MotorMode
    motor_torque_request_nm: float
    motor_speed_request_rad_s: float
    phase: ShiftPhase
    current_gear: Gear
    target_gear: Gear
    fault_code: FaultCode
    shift_count: int
