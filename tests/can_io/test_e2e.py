"""E2E profile 2: the CRC library, equality with cantools.autosar, and the frame layout."""

from __future__ import annotations

import cantools
import crccheck
import pytest
from cantools.autosar.end_to_end import check_profile2_crc, compute_profile2_crc

from can_io import Codec, e2e


def test_crc8_h2f_gives_the_standard_check_value() -> None:
    assert crccheck.crc.Crc8Autosar.calc(b"123456789") == 0xDF
    assert e2e.crc8_h2f(b"123456789") == 0xDF


def test_profile2_crc_equals_cantools_autosar_for_every_message_and_counter(codec: Codec) -> None:
    checked = 0
    for spec in codec.messages.values():
        if spec.e2e is None:
            continue
        for counter in range(16):
            frame = codec.encode(spec.name, {}, counter=counter)
            data_id = spec.e2e.data_id_list[counter]
            assert frame.data[0] == compute_profile2_crc(bytes(frame.data), data_id)
            assert check_profile2_crc(bytes(frame.data), data_id)
            assert e2e.counter_of(frame.data) == counter
            checked += 1
    assert checked == 8 * 16


def test_crc_and_counter_signals_decode_with_plain_cantools(codec: Codec) -> None:
    db = cantools.database.load_file(str(codec.path))
    frame = codec.encode("SAC_Status", {"SleevePosition_m": 0.005}, counter=9)
    decoded = db.decode_message(frame.arbitration_id, bytes(frame.data))
    assert decoded["SAC_Status_Counter"] == 9
    assert decoded["SAC_Status_CRC"] == frame.data[0]


def test_protect_then_check_and_single_bit_flips_fail() -> None:
    data_ids = tuple(range(100, 116))
    payload = bytearray(b"\x00\x00\x12\x34\x56\x78")
    e2e.protect(payload, 5, data_ids)
    assert e2e.check(payload, data_ids)
    for bit in range(len(payload) * 8):
        corrupted = bytearray(payload)
        corrupted[bit // 8] ^= 1 << (bit % 8)
        assert not e2e.check(corrupted, data_ids), bit


def test_data_id_list_parsing_rejects_bad_lists() -> None:
    assert e2e.parse_data_id_list(",".join(str(i) for i in range(16))) == tuple(range(16))
    assert e2e.parse_data_id_list(",".join(hex(i) for i in range(16))) == tuple(range(16))
    with pytest.raises(ValueError, match="16 data IDs"):
        e2e.parse_data_id_list("1,2,3")
    with pytest.raises(ValueError, match="outside"):
        e2e.parse_data_id_list(",".join(["300"] * 16))
    with pytest.raises(ValueError, match="not an integer"):
        e2e.parse_data_id_list(",".join(["x"] * 16))
