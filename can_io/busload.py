"""Bus load from the DBC cycle times with worst-case bit stuffing.

Classic CAN, 11-bit identifier, ``n`` data bytes: a frame has 47 + 8n bits including the
3-bit interframe space, of which the 34 + 8n bits from SOF to the CRC are subject to stuffing;
in the worst case one stuff bit follows every 4 bits after the first, giving
``floor((34 + 8n - 1) / 4)`` stuff bits (Davis, Burns, Bril, Lukkien 2007). So an 8-byte
frame is 135 bits at most. Event messages (no cycle time) and the simulation-only SIM_*
lockstep frames (no real-time cycle) are listed with zero load.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from can_io.codec import ALL_BUSES, LOGICAL_BUSES, Codec

FRAME_OVERHEAD_BITS_STANDARD = 47
STUFFABLE_OVERHEAD_BITS_STANDARD = 34
FRAME_OVERHEAD_BITS_EXTENDED = 67
STUFFABLE_OVERHEAD_BITS_EXTENDED = 54
BUSLOAD_LIMIT_FRACTION = 0.5
"""Design limit of the total load on one channel (leaves room for retransmissions)."""


def worst_case_frame_bits(data_bytes: int, *, extended_id: bool = False) -> int:
    """Bits of one classic CAN frame with worst-case stuffing, interframe space included."""
    if not 0 <= data_bytes <= 8:
        raise ValueError(f"classic CAN carries 0..8 data bytes, got {data_bytes}")
    overhead = FRAME_OVERHEAD_BITS_EXTENDED if extended_id else FRAME_OVERHEAD_BITS_STANDARD
    stuffable = (
        STUFFABLE_OVERHEAD_BITS_EXTENDED if extended_id else STUFFABLE_OVERHEAD_BITS_STANDARD
    )
    return overhead + 8 * data_bytes + (stuffable + 8 * data_bytes - 1) // 4


@dataclass(frozen=True)
class BusloadRow:
    message_name: str
    frame_id: int
    logical_bus: str
    data_bytes: int
    cycle_time_s: float | None
    frame_bits: int
    load_fraction: float
    """Share of the channel's bit time, 0..1."""


@dataclass(frozen=True)
class BusloadReport:
    bitrate_bit_s: int
    rows: tuple[BusloadRow, ...]

    @property
    def total_fraction(self) -> float:
        return sum(row.load_fraction for row in self.rows)

    def bus_fraction(self, logical_bus: str) -> float:
        """Load of one logical bus when it has a channel of its own."""
        return sum(
            row.load_fraction for row in self.rows if row.logical_bus in (logical_bus, ALL_BUSES)
        )

    def format(self) -> str:
        lines = [
            f"Bus load at {self.bitrate_bit_s} bit/s (worst-case bit stuffing, classic CAN)",
            f"{'message':<22} {'id':>5} {'bus':>4} {'DLC':>3} {'cycle':>9} {'bits':>5} {'load':>7}",
        ]
        for row in self.rows:
            cycle = f"{row.cycle_time_s * 1000:g} ms" if row.cycle_time_s else "event"
            lines.append(
                f"{row.message_name:<22} {row.frame_id:>#5x} {row.logical_bus:>4} "
                f"{row.data_bytes:>3} {cycle:>9} {row.frame_bits:>5} {row.load_fraction:>7.2%}"
            )
        for bus in LOGICAL_BUSES:
            lines.append(
                f"{'subtotal ' + bus + ' (own channel)':<48} {self.bus_fraction(bus):>7.2%}"
            )
        lines.append(f"{'total (act and pt on one channel)':<48} {self.total_fraction:>7.2%}")
        return "\n".join(lines)


def compute_busload(
    codec: Codec, bitrate_bit_s: int, message_names: Iterable[str] | None = None
) -> BusloadReport:
    """Load of each message and the total at ``bitrate_bit_s`` (default: all messages)."""
    if bitrate_bit_s <= 0:
        raise ValueError(f"bitrate must be positive, got {bitrate_bit_s}")
    specs = (
        codec.messages_named(message_names)
        if message_names is not None
        else tuple(codec.messages.values())
    )
    rows = []
    for spec in specs:
        bits = worst_case_frame_bits(spec.length)
        cycle = spec.cycle_time_s
        fraction = bits / (cycle * bitrate_bit_s) if cycle else 0.0
        rows.append(
            BusloadRow(
                message_name=spec.name,
                frame_id=spec.frame_id,
                logical_bus=spec.logical_bus,
                data_bytes=spec.length,
                cycle_time_s=cycle,
                frame_bits=bits,
                load_fraction=fraction,
            )
        )
    return BusloadReport(bitrate_bit_s=bitrate_bit_s, rows=tuple(rows))
