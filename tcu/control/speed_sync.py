"""EM active speed synchronisation (paper Section 3.2 step 3, Fig. 8).

Speed difference at the output shaft for target gear n: dw = motor_speed / i_n - output_shaft.
dw > 0 means the motor turns too fast for gear n, so the torque request is negative:
T = -(kp·dw + ki·∫dw dt), clamped to ±torque_limit_nm (N·m, rad/s).
"""

from __future__ import annotations

import math

from tcu.config import SpeedSyncConfig
from tcu.control.pi import PiController


def speed_difference_rad_s(motor_speed_rad_s: float, ratio: float, output_rad_s: float) -> float:
    """dw at the output shaft (rad/s) seen by the synchronizer of the gear with ``ratio``."""
    return motor_speed_rad_s / ratio - output_rad_s


class SpeedSyncController:
    """PI from dw (rad/s at the output shaft) to an EM torque request (N·m).

    Anti-windup also on the inverter's own limit: while the reported torque falls short of
    the last request by more than ``torque_shortfall_nm`` in its sense (at speed the
    inverter's power limit cuts it), the integral is held. Wound up there, it carries dw
    through the target and back only slowly."""

    def __init__(self, config: SpeedSyncConfig) -> None:
        self.pi = PiController(config.kp_nm_per_rad_s, config.ki_nm_per_rad, config.torque_limit_nm)
        self.shortfall_nm = config.torque_shortfall_nm
        self.request_nm = 0.0

    def reset(self) -> None:
        """Start from zero torque: the EM torque is zero when synchronisation begins."""
        self.pi.reset()
        self.request_nm = 0.0

    def update(
        self, speed_difference: float, dt_s: float, reported_torque_nm: float = math.nan
    ) -> float:
        """Torque request in N·m for the measured dw in rad/s; ``reported_torque_nm``: the
        inverter's reported torque (NaN: unknown, no hold)."""
        sense = 1.0 if self.request_nm >= 0.0 else -1.0
        short_nm = sense * (self.request_nm - reported_torque_nm)  # NaN: never held
        integrate = not short_nm > self.shortfall_nm
        self.request_nm = -self.pi.update(speed_difference, dt_s, integrate)
        return self.request_nm


def speed_target_rad_s(output_shaft_rad_s: float, ratio: float) -> float:
    """Motor speed (rad/s) that makes dw zero for the gear with ``ratio``."""
    return output_shaft_rad_s * ratio
