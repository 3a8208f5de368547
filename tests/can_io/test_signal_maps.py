"""Each side's plain-number signals, read from the DBC (can_io/contract.py), are attributes of
the I/O types it maps them to, and with the value tables they are every signal the message has."""

from __future__ import annotations

import dataclasses

import pytest

from can_io.codec import Codec
from can_io.contract import TABLE_SIGNALS, attribute_name, number_signals
from plant_sim.nodes import STATUS_MESSAGES
from plant_sim.plant import PlantOutputs
from tcu.node import COMMAND_MESSAGES, INPUT_MESSAGES
from tcu.types import TcuInputs, TcuOutputs

MAPS = [
    ("TCU inputs", INPUT_MESSAGES, TcuInputs),
    ("TCU commands", COMMAND_MESSAGES, TcuOutputs),
    ("plant status", STATUS_MESSAGES, PlantOutputs),
]


def test_a_signal_names_its_attribute_by_its_words_and_its_unit() -> None:
    assert attribute_name("SleevePosition_m") == "sleeve_position_m"
    assert attribute_name("ShiftForceActual_N") == "shift_force_actual_n"
    assert attribute_name("VehicleAccel_m_s2") == "vehicle_accel_m_s2"
    assert attribute_name("ShiftCount") == "shift_count"


@pytest.mark.parametrize(("name", "messages", "io_type"), MAPS, ids=[m[0] for m in MAPS])
def test_every_number_a_side_maps_is_an_attribute_of_its_io_type(
    name: str, messages: tuple[str, ...], io_type: type
) -> None:
    codec = Codec()
    fields = {field.name for field in dataclasses.fields(io_type)}
    for message in messages:
        numbers = number_signals(codec, message)
        carried = set(codec.message(message).application_signal_names)
        assert set(numbers) | (carried & TABLE_SIGNALS) == carried, (name, message)
        assert set(numbers.values()) <= fields, (name, message, set(numbers.values()) - fields)
