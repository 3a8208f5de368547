"""When the dog gear is synchronous enough to engage: the speed difference the synchronisation
aims at, and the window around it that counts as synchronised (``speed_sync`` in the
calibration)."""

from __future__ import annotations

import math

from tcu.config import SpeedSyncConfig
from tcu.types import Gear


def sync_target_rad_s(
    config: SpeedSyncConfig, target_gear: Gear, output_shaft_speed_rad_s: float, speed_valid: bool
) -> float:
    """The speed difference (rad/s) the synchronisation aims at for ``target_gear``.

    ``residual_rad_s`` with the shift's natural sign: + towards gear 2, - towards gear 1; both
    flipped when the output shaft turns backwards. NaN if unknown.
    """
    if not speed_valid or target_gear not in (Gear.GEAR_1, Gear.GEAR_2):
        return math.nan
    sign = 1.0 if target_gear is Gear.GEAR_2 else -1.0
    if output_shaft_speed_rad_s < 0.0:
        sign = -sign
    return sign * config.residual_rad_s


def synchronised(
    config: SpeedSyncConfig, dw_rad_s: float, target_rad_s: float, aborting: bool
) -> bool:
    """Whether the speed difference ``dw_rad_s`` counts as synchronised to ``target_rad_s``.

    Between the least residual and the target: a normal shift comes from beyond the target, a
    retry whose engagement took the residual away is brought back to it (engaging without it
    butts; NaN never syncs).
    """
    dw = dw_rad_s
    target = target_rad_s
    tolerance = config.tolerance_rad_s
    if aborting:
        # back to the old gear: the EM may be what failed, and that gear is about synchronous
        # already; anything between it and the target will do
        return min(0.0, target) - tolerance < dw < max(0.0, target) + tolerance
    # the target's sense, at least the residual an engagement needs, at most the target
    # (widened): a synchronisation that overshoots towards zero still counts
    least = math.copysign(config.residual_min_rad_s, target)
    beyond = math.copysign(abs(target) + tolerance, target)
    return min(least, beyond) <= dw <= max(least, beyond)
