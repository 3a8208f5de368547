"""I/O types and enumerations of the TCU core (SI units, conventions of docs/interfaces).

Numeric enum values are the CAN contract: the DBC value tables use exactly these numbers.

Sign conventions: sleeve position x = 0 at neutral, positive towards gear 2, negative towards
gear 1; shift force positive pushes towards gear 2; motor speed positive driving forwards.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

# timers accumulate dt; comparing against budget - TIME_EPS_S keeps n·dt == budget from missing
# by a rounding error (sequencer timers, guard sample ages)
TIME_EPS_S = 1e-9


class MotorMode(IntEnum):
    """Operating mode requested from the EM inverter."""

    OFF = 0  # zero torque, inverter idle
    TORQUE = 1
    SPEED = 2


class ActuatorState(IntEnum):
    """State reported by the shift actuator controller (SAC)."""

    INIT = 0
    READY = 1
    ACTIVE = 2
    SAFE_STOP = 3  # commands lost or invalid: the actuator holds force 0
    FAULT = 4


class InverterState(IntEnum):
    """State reported by the EM inverter."""

    INIT = 0
    READY = 1
    TORQUE = 2
    SPEED = 3
    FAULT = 4


class ShiftRequest(IntEnum):
    """Gear requested by the VCU or a tester."""

    NONE = 0
    GEAR_1 = 1
    GEAR_2 = 2


class Gear(IntEnum):
    """Gear as seen by the TCU (from the sleeve position)."""

    NEUTRAL = 0
    GEAR_1 = 1
    GEAR_2 = 2
    UNKNOWN = 15


class ShiftPhase(IntEnum):
    """Phase of the shift sequencer (paper Section 3.2 plus start-up and fault states)."""

    INIT = 0  # waiting for valid inputs; no commands
    IN_GEAR = 1
    TORQUE_REDUCTION = 2
    DISENGAGE = 3
    SPEED_SYNC = 4
    ENGAGE = 5
    TORQUE_RESTORE = 6
    SAFE_NEUTRAL = 7  # zero torque, sleeve to neutral
    FAULT_LATCHED = 8


class FaultCode(IntEnum):
    """Fault codes reported in TCU_Status."""

    NONE = 0
    DISENGAGE_TIMEOUT = 1  # sleeve stuck in gear
    SYNC_TIMEOUT = 2
    ENGAGE_TIMEOUT = 3  # sleeve stuck or blocked
    TORQUE_RAMP_TIMEOUT = 4
    ACTUATOR_RX_INVALID = 5
    INVERTER_RX_INVALID = 6
    SPEED_RX_INVALID = 7
    VEHICLE_RX_INVALID = 8
    POSITION_IMPLAUSIBLE = 9
    SPEED_IMPLAUSIBLE = 10
    ACTUATOR_REPORTED_FAULT = 11
    INVERTER_REPORTED_FAULT = 12
    GUARD_LIMITED = 13  # a command was clipped by the output guard (not latching)
    SHIFT_REJECTED = 14  # request invalid in the current state (not latching)
    TOOTH_BUTT = 15  # sleeve tooth on tooth in ENGAGE, being resolved (not latching)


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
