"""EM active speed synchronisation (paper Section 3.2 step 3, Fig. 8).

Speed difference at the output shaft for target gear n: dw = motor_speed / i_n - output_shaft.
dw > 0 means the motor turns too fast for gear n, so the torque request is negative. Two laws
request the torque (N·m, rad/s): the time-optimal approach at a limited torque rate (the
default), and the paper's PI, T = -(kp·dw + ki·∫dw dt) within ±torque_limit_nm.
"""

from __future__ import annotations

import math
from typing import Protocol

from tcu.config import SpeedSyncConfig
from tcu.control.pi import PiController


class SpeedSyncLaw(Protocol):
    """What the core asks of a speed-synchronisation law."""

    request_nm: float

    def reset(self) -> None: ...

    def update(
        self,
        speed_difference: float,
        dt_s: float,
        reported_torque_nm: float = math.nan,
        ratio: float = 1.0,
    ) -> float: ...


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
        self,
        speed_difference: float,
        dt_s: float,
        reported_torque_nm: float = math.nan,
        ratio: float = 1.0,
    ) -> float:
        """Torque request in N·m for the measured dw in rad/s; ``reported_torque_nm``: the
        inverter's reported torque (NaN: unknown, no hold); ``ratio`` is not needed here."""
        sense = 1.0 if self.request_nm >= 0.0 else -1.0
        short_nm = sense * (self.request_nm - reported_torque_nm)  # NaN: never held
        integrate = not short_nm > self.shortfall_nm
        self.request_nm = -self.pi.update(speed_difference, dt_s, integrate)
        return self.request_nm


class TimeOptimalSpeedSync:
    """The motor's whole torque until the speed left to take equals what a ramp down to zero
    removes, then down that ramp: the time-optimal approach of a torque whose rate is limited.

    At the motor, J·de/dt = T. A ramp from torque T down to zero at rate R, begun after a delay
    t_d (the speed's age, the inverter's lag, a cycle), still takes J·|e| = T·t_d + T²/(2R); so
    the torque allowed at speed error e is its root, T(e) = -R·t_d + √((R·t_d)² + 2·R·J·|e|),
    within the torque limit, and the request moves towards it at no more than R. Near the target
    T(e) is J·|e|/t_d: a proportional loop whose crossover 1/t_d leaves the delay its margin. No
    integral: the request follows the state, so a torque the inverter cuts at its power limit
    only delays the ramp down (it begins where T(e) meets the torque delivered).
    """

    def __init__(self, config: SpeedSyncConfig, motor_side_inertia_kg_m2: float) -> None:
        self.limit_nm = config.torque_limit_nm
        self.rate_nm_s = config.torque_rate_max_nm_s
        self.delay_s = config.approach_delay_s
        self.inertia_kg_m2 = motor_side_inertia_kg_m2
        self.request_nm = 0.0

    def reset(self) -> None:
        """Start from zero torque: the EM torque is zero when synchronisation begins."""
        self.request_nm = 0.0

    def allowed_torque_nm(self, motor_speed_error_rad_s: float) -> float:
        """The largest torque (N·m) from which the delayed ramp down ends at the target."""
        rate_delay_nm = self.rate_nm_s * self.delay_s
        taken_nm2 = 2.0 * self.rate_nm_s * self.inertia_kg_m2 * abs(motor_speed_error_rad_s)
        root_nm = math.sqrt(rate_delay_nm * rate_delay_nm + taken_nm2) - rate_delay_nm
        return min(self.limit_nm, root_nm)

    def update(
        self,
        speed_difference: float,
        dt_s: float,
        reported_torque_nm: float = math.nan,
        ratio: float = 1.0,
    ) -> float:
        """Torque request in N·m for dw less its target in rad/s at the output shaft, through
        the target gear's ``ratio`` (the motor turns ``ratio`` times the speed difference)."""
        motor_error_rad_s = speed_difference * ratio
        goal_nm = -math.copysign(self.allowed_torque_nm(motor_error_rad_s), motor_error_rad_s)
        step_nm = self.rate_nm_s * dt_s
        self.request_nm = max(self.request_nm - step_nm, min(self.request_nm + step_nm, goal_nm))
        return self.request_nm


class EngageAssist:
    """The motor's help in ENGAGE, once the sleeve is through to the synchronizer: it takes the
    residual away with the synchronizer, -engage_kp·dw within ±engage_torque_max_nm (N·m,
    rad/s), none within ``engage_deadband_rad_s`` of synchronism."""

    def __init__(self, config: SpeedSyncConfig) -> None:
        self.kp = config.engage_kp_nm_per_rad_s
        self.limit_nm = config.engage_torque_max_nm
        self.deadband_rad_s = config.engage_deadband_rad_s
        self.last_dw_rad_s: float | None = None  # last cycle's dw within this help

    def reset(self) -> None:
        """The help ends: the rate of dw is taken only within one help."""
        self.last_dw_rad_s = None

    def torque_nm(self, dw_rad_s: float, dt_s: float, speed_age_s: float) -> float:
        """The help's torque for dw measured ``speed_age_s`` ago."""
        previous_rad_s = self.last_dw_rad_s
        self.last_dw_rad_s = dw_rad_s
        rate_rad_s2 = 0.0 if previous_rad_s is None else (dw_rad_s - previous_rad_s) / dt_s
        # the motor speed is up to its frame's age old and the torque acts a cycle
        # on: where dw at its present rate crosses zero within that, help would
        # push past synchronism (teeth that took the speed difference at once)
        horizon_s = speed_age_s + dt_s
        crossing = (dw_rad_s + rate_rad_s2 * horizon_s) * dw_rad_s <= 0.0
        beyond_rad_s = 0.0 if crossing else max(0.0, abs(dw_rad_s) - self.deadband_rad_s)
        assist_nm = -self.kp * math.copysign(beyond_rad_s, dw_rad_s)
        return max(-self.limit_nm, min(self.limit_nm, assist_nm))
