"""AUTOSAR E2E profile 2 protection: CRC8 (polynomial 0x2F) and a 4-bit alive counter.

Frame layout (fixed by profile 2 and checked against the DBC when it is loaded):

* byte 0: CRC8-H2F (``crccheck``'s ``Crc8Autosar``: polynomial 0x2F, initial value 0xFF,
  final XOR 0xFF), computed over bytes 1..DLC-1 followed by one data-ID byte;
* byte 1, low nibble: alive counter, +1 per frame modulo 16;
* the data ID is ``data_id_list[counter]``: profile 2 selects one of 16 per-message data IDs
  with the counter, so a frame of another message (masquerade) or a frame whose counter
  nibble was corrupted fails the CRC even when its payload happens to look plausible.

This is exactly what ``cantools.autosar.end_to_end.compute_profile2_crc(payload, data_id)``
computes (over ``crccheck``'s generic CRC); the tests pin the equality. Computed here from a
256-entry table, one lookup per byte, since every frame sent and received runs it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

PROFILE2_DATA_ID_COUNT = 16
COUNTER_MODULO = 16
CRC_BYTE_INDEX = 0
COUNTER_BYTE_INDEX = 1
MIN_PROFILE2_LENGTH = 2

CRC8_H2F_POLYNOMIAL = 0x2F


def _crc8_table(polynomial: int) -> tuple[int, ...]:
    """The CRC of each single byte (MSB first, no reflection), for one lookup per byte."""
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ polynomial) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_TABLE = _crc8_table(CRC8_H2F_POLYNOMIAL)


def crc8_h2f(data: bytes | bytearray) -> int:
    """CRC8-H2F (AUTOSAR CRC8 0x2F) of ``data``; the check value of b"123456789" is 0xDF."""
    table = _TABLE
    crc = 0xFF
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ 0xFF


def profile2_crc(payload: bytes | bytearray, data_id: int) -> int:
    """The profile 2 CRC of ``payload`` (byte 0 is the CRC slot and is ignored)."""
    table = _TABLE
    crc = 0xFF
    for index in range(1, len(payload)):
        crc = table[crc ^ payload[index]]
    return table[crc ^ (data_id & 0xFF)] ^ 0xFF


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


Checker = Callable[[bytes | bytearray], bool]
Protector = Callable[[bytearray, int], None]


def _crc_lines(length: int) -> list[str]:
    """Source lines folding bytes 1..length-1 of ``d`` into ``c`` (unrolled: the loop and its
    index arithmetic cost more than the lookups)."""
    lines = ["    c = 0xFF"]
    lines += [f"    c = T[c ^ d[{index}]]" for index in range(1, length)]
    return lines


def _generated(source: str, name: str, data_id_list: Sequence[int], what: str) -> Any:
    namespace: dict[str, Any] = {"T": _TABLE, "IDS": tuple(data_id_list)}
    exec(compile(source, f"<{what}>", "exec"), namespace)
    return namespace[name]


def make_checker(length: int, data_id_list: Sequence[int]) -> Checker:
    """:func:`check` for payloads of exactly ``length`` bytes of one message, generated for
    speed (every received frame runs it); ``False`` for a payload of another length."""
    if length < MIN_PROFILE2_LENGTH:
        raise ValueError(f"E2E profile 2 needs at least {MIN_PROFILE2_LENGTH} bytes, got {length}")
    source = "\n".join(
        [
            "def check(d):",
            f"    if len(d) != {length}:",
            "        return False",
            *_crc_lines(length),
            "    return d[0] == T[c ^ IDS[d[1] & 0x0F]] ^ 0xFF",
        ]
    )
    checker: Checker = _generated(source, "check", data_id_list, f"profile 2 check, {length} B")
    return checker


def make_protector(length: int, data_id_list: Sequence[int]) -> Protector:
    """:func:`protect` for payloads of ``length`` bytes of one message, generated for speed."""
    if length < MIN_PROFILE2_LENGTH:
        raise ValueError(f"E2E profile 2 needs at least {MIN_PROFILE2_LENGTH} bytes, got {length}")
    source = "\n".join(
        [
            "def protect(d, counter):",
            "    counter &= 0x0F",
            "    d[1] = (d[1] & 0xF0) | counter",
            *_crc_lines(length),
            "    d[0] = T[c ^ IDS[counter]] ^ 0xFF",
        ]
    )
    protector: Protector = _generated(source, "protect", data_id_list, f"profile 2, {length} B")
    return protector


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
