"""The generated payload code is bit for bit what cantools computes, for every signal of every
message of the contract: decode of any payload, encode of any value in range (boundaries
included), with and without scaling, signed and unsigned; the table CRC is crccheck's."""

from __future__ import annotations

import math
import os

import cantools
import pytest
from cantools.autosar.end_to_end import compute_profile2_crc
from crccheck.crc import Crc8Autosar
from hypothesis import given, settings
from hypothesis import strategies as st

from can_io import e2e
from can_io.codec import DEFAULT_DBC_PATH, Codec
from can_io.packing import EncodedSignal, SignalLayout, make_encoder, make_unpacker

DB = cantools.database.load_file(str(DEFAULT_DBC_PATH))
MESSAGES = [message.name for message in DB.messages]


@pytest.fixture(scope="module")
def codec() -> Codec:
    return Codec()


def _exact(values: dict[str, object]) -> list[tuple[str, str, str]]:
    """Values compared with their types and signs (1 == 1.0 and 0.0 == -0.0 hide a change)."""
    return [(name, type(value).__name__, repr(value)) for name, value in values.items()]


def test_every_message_of_the_contract_is_packed_by_generated_code(codec: Codec) -> None:
    # a message falling back to cantools would keep its speed, not its correctness: say so
    assert all(codec._plans[name].encoder is not None for name in MESSAGES)


@pytest.mark.parametrize("name", MESSAGES)
@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_decoding_any_payload_gives_what_cantools_gives(
    codec: Codec, name: str, data: st.DataObject
) -> None:
    message = DB.get_message_by_name(name)
    payload = data.draw(st.binary(min_size=message.length, max_size=message.length))
    expected = message.decode(payload, decode_choices=False, scaling=True)
    assert _exact(codec.decode_payload(name, payload)) == _exact(expected)


def _is_integer(spec: object, name: str) -> bool:
    return next(s.is_integer for s in spec.signals if s.name == name)  # type: ignore[attr-defined]


def _value_strategy(codec: Codec, name: str) -> st.SearchStrategy[dict[str, float | int]]:
    """Physical values of every application signal, anywhere in its range and at its ends."""
    spec = codec.message(name)
    fields = {}
    for signal in spec.signals:
        if signal.name not in spec.application_signal_names:
            continue
        lo, hi = signal.minimum, signal.maximum
        if signal.is_integer:
            fields[signal.name] = st.integers(int(lo), int(hi))
        else:
            fields[signal.name] = st.one_of(
                st.sampled_from([lo, hi, 0.0 if lo <= 0.0 <= hi else lo]),
                st.floats(lo, hi, allow_nan=False, allow_infinity=False),
                st.integers(math.ceil(lo), math.floor(hi)),  # an int where a float is due
            )
    return st.fixed_dictionaries(fields)


@pytest.mark.parametrize("name", MESSAGES)
@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_encoding_any_value_in_range_gives_the_bytes_cantools_gives(
    codec: Codec, name: str, data: st.DataObject
) -> None:
    spec = codec.message(name)
    values = data.draw(_value_strategy(codec, name))
    counter = data.draw(st.integers(0, 15))
    payload = codec.encode_payload(name, values, counter=counter)
    merged: dict[str, object] = {s.name: s.initial for s in spec.signals}
    merged |= {  # what the contract's clamp hands cantools: integers rounded, others float
        name: value if _is_integer(spec, name) else float(value) for name, value in values.items()
    }
    if spec.e2e is not None:
        merged[spec.e2e.crc_signal] = 0
        merged[spec.e2e.counter_signal] = counter
    message = DB.get_message_by_name(name)
    expected = bytearray(message.encode(merged, scaling=True, padding=False, strict=False))
    if spec.e2e is not None:
        expected[0] = compute_profile2_crc(bytes(expected), spec.e2e.data_id_list[counter])
    assert payload == expected
    # and it reads back as cantools reads it
    assert _exact(codec.decode_payload(name, payload)) == _exact(
        message.decode(bytes(payload), decode_choices=False, scaling=True)
    )


def _encoded(layouts: list[SignalLayout]) -> list[EncodedSignal]:
    wide = 1e9
    return [EncodedSignal(layout, -wide, wide, 0.0) for layout in layouts]


def test_signed_scaled_signals_round_trip_at_their_raw_limits() -> None:
    layout = [
        SignalLayout("A", 0, 12, True, 0.5, -3.0, identity=False),
        SignalLayout("B", 12, 4, False, 1, 0, identity=True),
        SignalLayout("C", 16, 16, True, 1, 0, identity=True),
    ]
    encode = make_encoder("T", 4, _encoded(layout))
    unpack = make_unpacker("T", 4, layout)
    for a_raw, b, c in ((-2048, 15, -32768), (2047, 0, 32767), (0, 7, -1)):
        a = a_raw * 0.5 - 3.0
        encoded = encode({"A": a, "B": b, "C": c}, 0)
        assert encoded is not None
        assert unpack(encoded[0]) == {"A": a, "B": b, "C": c}


def test_the_encoder_clamps_counts_and_refuses_an_unknown_name() -> None:
    layout = SignalLayout("A", 0, 8, False, 0.5, 0, identity=False)
    encode = make_encoder("T", 1, [EncodedSignal(layout, 0.0, 100.0, 10.0)])
    assert encode({"A": 500.0}, 0) == (bytearray([200]), 1)  # clamped to 100
    assert encode({"A": float("nan")}, 0) == (bytearray([20]), 1)  # the initial 10
    assert encode({"A": "not a number"}, 0) == (bytearray([20]), 1)
    assert encode({}, 0) == (bytearray([20]), 0)
    assert encode({"A": 1.0, "B": 2.0}, 0) is None


def test_a_layout_that_overlaps_or_overflows_is_refused_at_generation() -> None:
    with pytest.raises(ValueError, match="overlaps"):
        make_encoder("T", 2, _encoded([SignalLayout("A", 0, 8, False, 1, 0, True),
                                       SignalLayout("B", 4, 8, False, 1, 0, True)]))  # fmt: skip
    with pytest.raises(ValueError, match="does not fit"):
        make_unpacker("T", 1, [SignalLayout("A", 4, 8, False, 1, 0, True)])


def test_the_table_crc_is_crccheck_s_crc8_autosar() -> None:
    assert e2e.crc8_h2f(b"123456789") == 0xDF
    for size in range(0, 64):
        data = os.urandom(size)
        assert e2e.crc8_h2f(data) == Crc8Autosar.calc(data)
        if size >= 2:
            data_id = size * 7 & 0xFF
            assert e2e.profile2_crc(data, data_id) == Crc8Autosar.calc(data[1:] + bytes([data_id]))


def test_nan_and_out_of_range_values_still_encode_as_their_clamps(codec: Codec) -> None:
    spec = codec.message("TCU_ShiftCmd")
    signal = next(s for s in spec.signals if not s.is_integer)
    high = codec.encode_payload(spec.name, {signal.name: math.inf}, counter=3)
    at_max = codec.encode_payload(spec.name, {signal.name: signal.maximum}, counter=3)
    assert high == at_max
    nan = codec.encode_payload(spec.name, {signal.name: math.nan}, counter=3)
    assert nan == codec.encode_payload(spec.name, {}, counter=3)
