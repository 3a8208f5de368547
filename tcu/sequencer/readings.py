"""What the sequencer reads its inputs by: which input groups are usable this cycle, and the
gear the sleeve position shows."""

from __future__ import annotations

from dataclasses import dataclass

from tcu.types import Gear


@dataclass(frozen=True, slots=True)
class Validity:
    """Input groups the core found usable this cycle (flag set and values finite, in range)."""

    actuator: bool
    inverter: bool
    speed: bool
    vehicle: bool


def gear_from_position(position_m: float, engaged_threshold_m: float, neutral_m: float) -> Gear:
    """Gear seen from the sleeve position (x < 0 towards gear 1)."""
    if position_m <= -engaged_threshold_m:
        return Gear.GEAR_1
    if position_m >= engaged_threshold_m:
        return Gear.GEAR_2
    if -neutral_m <= position_m <= neutral_m:
        return Gear.NEUTRAL
    return Gear.UNKNOWN
