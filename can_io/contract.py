"""The contract as both sides' code speaks it, derived from the DBC where it can be.

The value tables are enums, defined once (tests/can_io/test_dbc.py checks each against the DBC,
names and values). Every other application signal is a plain number, and the I/O types of
both sides name its attribute after it by one rule (``SleevePosition_m`` ->
``sleeve_position_m``): :func:`number_signals` reads a message's map from the DBC.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from enum import IntEnum
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from can_io.codec import Codec


class MotorMode(IntEnum):
    """Operating mode requested from the EM inverter (TCU_MotorCmd.MotorModeRequest)."""

    OFF = 0  # zero torque, inverter idle
    TORQUE = 1
    SPEED = 2


class ActuatorState(IntEnum):
    """State reported by the shift actuator controller (SAC_Status.ActuatorState)."""

    INIT = 0
    READY = 1
    ACTIVE = 2
    SAFE_STOP = 3  # commands lost or invalid: the actuator holds force 0
    FAULT = 4


class InverterState(IntEnum):
    """State reported by the EM inverter (INV_Status.InverterState)."""

    INIT = 0
    READY = 1
    TORQUE = 2
    SPEED = 3
    FAULT = 4


class ShiftRequest(IntEnum):
    """Gear requested by the VCU or a tester (VCU_Request.ShiftRequest,
    TESTER_ShiftRequest.RequestedGear)."""

    NONE = 0
    GEAR_1 = 1
    GEAR_2 = 2


class Gear(IntEnum):
    """Gear as the TCU sees it from the sleeve position (TCU_Status.CurrentGear, TargetGear)."""

    NEUTRAL = 0
    GEAR_1 = 1
    GEAR_2 = 2
    UNKNOWN = 15


class ShiftPhase(IntEnum):
    """Phase of the shift sequencer (paper Section 3.2 plus start-up and fault states;
    TCU_Status.ShiftPhase)."""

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
    """Fault codes reported in TCU_Status.FaultCode (docs/faults.md)."""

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


# every signal of the DBC with a value table, and the enum it carries; the two-valued flags
# are plain booleans and the lockstep barrier's NodeId is read from the DBC itself
# (can_io/lockstep.py)
SIGNAL_ENUMS: dict[str, type[IntEnum]] = {
    "MotorModeRequest": MotorMode,
    "ActuatorState": ActuatorState,
    "InverterState": InverterState,
    "ShiftRequest": ShiftRequest,
    "RequestedGear": ShiftRequest,
    "CurrentGear": Gear,
    "TargetGear": Gear,
    "ShiftPhase": ShiftPhase,
    "FaultCode": FaultCode,
}
BOOLEAN_SIGNALS = ("ShiftActuatorEnable", "ClearLatchedFaults")

TABLE_SIGNALS = frozenset(SIGNAL_ENUMS) | frozenset(BOOLEAN_SIGNALS)


def attribute_name(signal: str) -> str:
    """The I/O types' attribute for a plain-number signal: the words of its name in lower case,
    then its unit (``ShiftForceActual_N`` -> ``shift_force_actual_n``)."""
    name, _, unit = signal.partition("_")
    words = [word.lower() for word in re.findall(r"[A-Z][a-z0-9]*", name)]
    return "_".join(words + ([unit.lower()] if unit else []))


def number_signals(codec: Codec, message: str) -> dict[str, str]:
    """``message``'s plain-number signals (all its application signals but the value
    tables), each with the attribute that carries it."""
    names = codec.message(message).application_signal_names
    return {signal: attribute_name(signal) for signal in names if signal not in TABLE_SIGNALS}


def signal_values(fields: Mapping[str, str], values: object) -> dict[str, float]:
    """The signals of ``fields`` (signal name -> attribute name), each the attribute of
    ``values`` it names: one message's plain numbers out of a side's I/O type."""
    return {signal: getattr(values, field) for signal, field in fields.items()}
