"""AUTOSAR E2E profile 2 protection: CRC8 (polynomial 0x2F) and a 4-bit alive counter.

Frame layout (fixed by profile 2 and checked against the DBC when it is loaded):

* byte 0: CRC8-H2F (``crccheck``'s ``Crc8Autosar``: polynomial 0x2F, initial value 0xFF,
  final XOR 0xFF), computed over bytes 1..DLC-1 followed by one data-ID byte;
* byte 1, low nibble: alive counter, +1 per frame modulo 16;
* the data ID is ``data_id_list[counter]``: profile 2 selects one of 16 per-message data IDs
  with the counter, so a frame of another message (masquerade) or a frame whose counter
  nibble was corrupted fails the CRC even when its payload happens to look plausible.

This is exactly what ``cantools.autosar.end_to_end.compute_profile2_crc(payload, data_id)``
computes; the tests pin the equality. Implemented over ``crccheck`` directly so that only
:mod:`can_io.codec` imports cantools.
"""

from __future__ import annotations

from collections.abc import Sequence

from crccheck.crc import Crc8Autosar

PROFILE2_DATA_ID_COUNT = 16
COUNTER_MODULO = 16
CRC_BYTE_INDEX = 0
COUNTER_BYTE_INDEX = 1
MIN_PROFILE2_LENGTH = 2

_crc8_h2f = Crc8Autosar.calc


def crc8_h2f(data: bytes | bytearray) -> int:
    """CRC8-H2F (AUTOSAR CRC8 0x2F) of ``data``; the check value of b"123456789" is 0xDF."""
    return int(_crc8_h2f(data))


def profile2_crc(payload: bytes | bytearray, data_id: int) -> int:
    """The profile 2 CRC of ``payload`` (byte 0 is the CRC slot and is ignored)."""
    return int(_crc8_h2f(bytes(payload[1:]) + bytes((data_id & 0xFF,))))


def counter_of(payload: bytes | bytearray) -> int:
    """The alive counter carried in the low nibble of byte 1."""
    return payload[COUNTER_BYTE_INDEX] & 0x0F


def protect(payload: bytearray, counter: int, data_id_list: Sequence[int]) -> None:
    """Write ``counter`` into byte 1 (low nibble) and the CRC into byte 0, in place."""
    counter &= 0x0F
    payload[COUNTER_BYTE_INDEX] = (payload[COUNTER_BYTE_INDEX] & 0xF0) | counter
    payload[CRC_BYTE_INDEX] = profile2_crc(payload, data_id_list[counter])


def check(payload: bytes | bytearray, data_id_list: Sequence[int]) -> bool:
    """True when byte 0 holds the profile 2 CRC for the counter in byte 1."""
    if len(payload) < MIN_PROFILE2_LENGTH:
        return False
    return payload[CRC_BYTE_INDEX] == profile2_crc(payload, data_id_list[payload[1] & 0x0F])


def parse_data_id_list(text: str) -> tuple[int, ...]:
    """Parse the DBC attribute ``E2EDataIdList``: 16 comma-separated integers 0..255.

    Decimal or ``0x`` hex. Raises ``ValueError`` naming the problem.
    """
    items = [item.strip() for item in text.split(",") if item.strip()]
    if len(items) != PROFILE2_DATA_ID_COUNT:
        raise ValueError(
            f"E2EDataIdList needs {PROFILE2_DATA_ID_COUNT} data IDs, got {len(items)}: {text!r}"
        )
    ids = []
    for item in items:
        try:
            value = int(item, 0)
        except ValueError:
            raise ValueError(f"E2EDataIdList entry {item!r} is not an integer") from None
        if not 0 <= value <= 0xFF:
            raise ValueError(f"E2EDataIdList entry {value} is outside 0..255")
        ids.append(value)
    return tuple(ids)
