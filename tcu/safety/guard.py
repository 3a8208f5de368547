"""Output guard: an independent re-check of every actuator and motor command.

It shares no state with the sequencer or the controllers: it recomputes the speed difference of
each gear from the raw inputs and its own copy of the calibration, and clips what violates a
rule. Rules (x = sleeve position, s = +1 for gear 2 / -1 for gear 1, F = shift force):

1. Actuator disabled in INIT and FAULT_LATCHED; disabled, invalid position or non-finite force
   means F = 0. |F| ≤ limits.shift_force_max_n.
2. No engagement force: F·s > 0 while the sleeve is at or past neutral towards gear s
   (x·s > -neutral_window) but not yet engaged there (x·s < engaged_threshold) is only allowed
   when |dw_s| ≤ guard.engage_speed_difference_max_rad_s with valid speeds; otherwise F = 0.
3. Motor torque within the phase's limit: motor_torque_max_nm in IN_GEAR, TORQUE_REDUCTION and
   TORQUE_RESTORE, speed_sync.torque_limit_nm in SPEED_SYNC, zero elsewhere. Where the limit
   is zero the mode is forced to OFF. SPEED mode only in SPEED_SYNC; speed request within
   ±limits.motor_speed_max_rad_s; non-finite values become 0.

Every clip counts in ``limited_count`` and marks the cycle as limited (the core then shows the
non-latching GUARD_LIMITED code).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from tcu.config import TcuConfig
from tcu.types import MotorMode, ShiftPhase

P = ShiftPhase


class GuardedCommand(NamedTuple):
    """A command after the guard; ``limited`` is True if anything was clipped."""

    shift_actuator_enable: bool
    shift_force_request_n: float
    motor_mode: MotorMode
    motor_torque_request_nm: float
    motor_speed_request_rad_s: float
    limited: bool


class OutputGuard:
    """Checks commands against limits and the phase; see the module docstring for the rules."""

    def __init__(self, config: TcuConfig) -> None:
        g = config.geometry
        self.gear1_ratio = g.gear1_ratio
        self.gear2_ratio = g.gear2_ratio
        self.neutral_window_m = g.neutral_window_m
        self.engaged_threshold_m = g.engaged_threshold_m
        self.force_max_n = config.limits.shift_force_max_n
        self.speed_max_rad_s = config.limits.motor_speed_max_rad_s
        self.engage_dw_max_rad_s = config.guard.engage_speed_difference_max_rad_s
        torque_max = config.limits.motor_torque_max_nm
        self.torque_limit_nm: dict[ShiftPhase, float] = {phase: 0.0 for phase in ShiftPhase}
        for phase in (P.IN_GEAR, P.TORQUE_REDUCTION, P.TORQUE_RESTORE):
            self.torque_limit_nm[phase] = torque_max
        self.torque_limit_nm[P.SPEED_SYNC] = config.speed_sync.torque_limit_nm
        self.limited_count = 0

    def engagement_allowed(
        self,
        direction: float,
        position_m: float,
        motor_speed_rad_s: float,
        output_shaft_speed_rad_s: float,
        speeds_valid: bool,
    ) -> bool:
        """May a force push towards gear (direction +1: gear 2, -1: gear 1) now?"""
        along_m = position_m * direction
        if along_m <= -self.neutral_window_m or along_m >= self.engaged_threshold_m:
            return True  # still on the other side (disengaging) or already engaged
        if not speeds_valid:
            return False
        ratio = self.gear2_ratio if direction > 0.0 else self.gear1_ratio
        dw = motor_speed_rad_s / ratio - output_shaft_speed_rad_s
        return abs(dw) <= self.engage_dw_max_rad_s  # False for NaN

    def check(
        self,
        phase: ShiftPhase,
        position_m: float,
        position_valid: bool,
        motor_speed_rad_s: float,
        output_shaft_speed_rad_s: float,
        speeds_valid: bool,
        enable: bool,
        force_n: float,
        mode: MotorMode,
        torque_nm: float,
        speed_rad_s: float,
    ) -> GuardedCommand:
        """Return the command with every rule applied (never raises)."""
        limited = False
        # --- actuator
        if enable and (phase is P.INIT or phase is P.FAULT_LATCHED):
            enable = False
            limited = True
        if not math.isfinite(force_n):
            force_n = 0.0
            limited = True
        if force_n != 0.0 and (not enable or not position_valid):
            force_n = 0.0
            limited = True
        if force_n > self.force_max_n:
            force_n = self.force_max_n
            limited = True
        elif force_n < -self.force_max_n:
            force_n = -self.force_max_n
            limited = True
        if force_n != 0.0:
            direction = 1.0 if force_n > 0.0 else -1.0
            if not self.engagement_allowed(
                direction, position_m, motor_speed_rad_s, output_shaft_speed_rad_s, speeds_valid
            ):
                force_n = 0.0
                limited = True
        # --- motor
        torque_limit = self.torque_limit_nm[phase]
        if not math.isfinite(torque_nm):
            torque_nm = 0.0
            limited = True
        if not math.isfinite(speed_rad_s):
            speed_rad_s = 0.0
            limited = True
        if mode is MotorMode.SPEED and phase is not P.SPEED_SYNC:
            mode = MotorMode.OFF
            limited = True
        if torque_limit == 0.0 and mode is not MotorMode.OFF:
            mode = MotorMode.OFF
            limited = True
        if mode is MotorMode.OFF and (torque_nm != 0.0 or speed_rad_s != 0.0):
            limited = limited or torque_nm != 0.0
            torque_nm = 0.0
            speed_rad_s = 0.0
        if torque_nm > torque_limit:
            torque_nm = torque_limit
            limited = True
        elif torque_nm < -torque_limit:
            torque_nm = -torque_limit
            limited = True
        if speed_rad_s > self.speed_max_rad_s:
            speed_rad_s = self.speed_max_rad_s
            limited = True
        elif speed_rad_s < -self.speed_max_rad_s:
            speed_rad_s = -self.speed_max_rad_s
            limited = True
        if limited:
            self.limited_count += 1
        return GuardedCommand(enable, force_n, mode, torque_nm, speed_rad_s, limited)
