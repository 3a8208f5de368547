"""Each side's map between its I/O types and the DBC's signals covers every signal of the
messages it maps: the numbers through the map, the value tables through the contract's enums."""

from __future__ import annotations

import dataclasses

import pytest

from can_io.codec import Codec
from can_io.contract import BOOLEAN_SIGNALS, SIGNAL_ENUMS
from plant_sim.nodes import STATUS_SIGNALS
from plant_sim.plant import PlantOutputs
from tcu.node import COMMAND_SIGNALS, INPUT_SIGNALS
from tcu.types import TcuInputs, TcuOutputs

TABLES = set(SIGNAL_ENUMS) | set(BOOLEAN_SIGNALS)
MAPS = [
    ("TCU inputs", INPUT_SIGNALS, TcuInputs),
    ("TCU commands", COMMAND_SIGNALS, TcuOutputs),
    ("plant status", STATUS_SIGNALS, PlantOutputs),
]


@pytest.mark.parametrize(("name", "signal_map", "io_type"), MAPS, ids=[m[0] for m in MAPS])
def test_the_map_and_the_value_tables_cover_every_signal_of_its_messages(
    name: str, signal_map: dict[str, dict[str, str]], io_type: type
) -> None:
    codec = Codec()
    fields = {field.name for field in dataclasses.fields(io_type)}
    for message, signals in signal_map.items():
        carried = set(codec.message(message).application_signal_names)
        assert set(signals) | (carried & TABLES) == carried, (name, message)
        assert set(signals.values()) <= fields, (name, message)
