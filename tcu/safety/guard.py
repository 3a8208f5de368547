"""Output guard: an independent re-check of every actuator and motor command.

It shares no state with the sequencer or the controllers: it recomputes the speed difference of
each gear from the raw inputs and its own copy of the calibration, and clips what violates a
rule. Rules (x = sleeve position, s = +1 for gear 2 / -1 for gear 1, F = shift force):

1. Actuator disabled in INIT and FAULT_LATCHED; disabled, invalid position or non-finite force
   means F = 0. |F| ≤ limits.shift_force_max_n.
2. No engagement force: F·s > 0 while the sleeve is at or past neutral towards gear s
   (x·s > -neutral_window) but not yet engaged there (x·s < engaged_threshold) is only allowed
   when gear s is synchronous: valid speeds, a motor speed no older than
   guard.motor_speed_age_max_s (lost INV_Status frames hold a value the motor has left), and
   both the measured |dw_s| and its prediction
   within guard.engage_speed_difference_max_rad_s; otherwise F = 0. The prediction
   extrapolates the motor speed and the output-shaft speed, each from its last two samples
   over that sample's age plus one cycle (at most guard.dw_prediction_max_s for the motor,
   guard.output_speed_prediction_max_s for the output shaft, whose reading unchanged that
   long counts as steady); the motor's part does not carry dw through zero (its speed control
   stops at synchronism), the output shaft's may (it rings). INV_Status arrives every 5 ms,
   TSM_Speeds every 1 ms; a sleeve on a tooth top reaches the dogs within one 5 ms sample,
   and on the dogs the output shaft rings at up to about 700 rad/s².
   In DISENGAGE a force towards the gear being left may brake the sleeve moving away from
   it: |F| ≤ m·(|v| - v_margin)/(dt + sequencer.actuator_lag_s) (guard.sleeve_mass_kg: a
   light sleeve; guard.brake_speed_margin_m_s: the measured velocity is a cycle old), so the
   lagging force slows it but cannot send it back (a sleeve kicked out of the dogs
   by the rings' chamfers would otherwise cross neutral into the other synchronizer).
   From the other side (x·s ≤ -neutral_window) a push towards an unsynchronised gear s is
   the disengagement's job in DISENGAGE (its loop brakes the sleeve at neutral). In every
   other phase it is limited to what still lets the sleeve coast to rest inside the neutral
   window: x·s + (max(0, v·s) + |F|·dt/m)·coast_time ≤ neutral_window (guard.sleeve_mass_kg
   and guard.coast_time_s on the safe side: a light sleeve, a long coast); a larger force is
   clipped to that limit. Without it, an engagement towards a gear the motor failed to
   synchronise, or a move to neutral, pushes the sleeve from just beyond neutral across into
   that gear's synchronizer. In SAFE_NEUTRAL no such push at all while the sleeve, moving
   away from gear s, reaches the other gear's first contact (geometry.first_contact_m) within
   dt + lag: those rings turn it round at once, and the lagging force drives it into gear s.
3. Motor torque within the phase's limit: motor_torque_max_nm in IN_GEAR, TORQUE_REDUCTION and
   TORQUE_RESTORE, speed_sync.torque_limit_nm in SPEED_SYNC, tooth_butt.torque_nm in ENGAGE
   while no shift force is commanded and the sleeve is short of the engaged threshold (the
   tooth-butt pulse), speed_sync.engage_torque_max_nm in ENGAGE while the sleeve is under
   force on gear s's side, has reached its synchronizer (x·s ≥ geometry.first_contact_m),
   is short of the engaged threshold, and the torque turns the motor towards synchronism
   with gear s (torque·dw_s ≤ 0, valid speeds: the EM taking the residual away), zero
   elsewhere. Where the limit
   is zero the mode is forced to OFF. SPEED mode only in SPEED_SYNC; speed request within
   ±limits.motor_speed_max_rad_s; non-finite values become 0.

Every clip counts in ``limited_count`` and marks the cycle as limited (the core then shows the
non-latching GUARD_LIMITED code).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from tcu.config import TcuConfig
from tcu.types import TIME_EPS_S, MotorMode, ShiftPhase

P = ShiftPhase
_MOTOR_RATE_STALE_S = 0.012
"""A motor-speed rate older than this (two 5 ms INV_Status samples missed) is not
extrapolated; the RX timeout covers the loss."""


class Measured(NamedTuple):
    """What the guard judges a command by: this cycle's measurements."""

    position_m: float
    position_valid: bool
    motor_speed_rad_s: float
    output_shaft_speed_rad_s: float
    speeds_valid: bool
    velocity_m_s: float = 0.0  # the sleeve's, + towards gear 2
    # the motor speed's age (held while frames are lost: beyond guard.motor_speed_age_max_s
    # dw counts as unknown)
    motor_speed_age_s: float = 0.0


class Command(NamedTuple):
    """A command before the guard."""

    enable: bool
    force_n: float
    mode: MotorMode
    torque_nm: float
    speed_rad_s: float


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
        # ENGAGE: the tooth-butt pulse under a relieved sleeve, and the EM taking the residual
        # away beside a pushed one (see check)
        self.butt_torque_max_nm = config.tooth_butt.torque_nm
        self.assist_torque_max_nm = config.speed_sync.engage_torque_max_nm
        self.sleeve_mass_kg = config.guard.sleeve_mass_kg
        self.coast_time_s = config.guard.coast_time_s
        self.brake_speed_margin_m_s = config.guard.brake_speed_margin_m_s
        self.first_contact_m = config.geometry.first_contact_m
        self.motor_speed_age_max_s = config.guard.motor_speed_age_max_s
        self.actuator_lag_s = config.sequencer.actuator_lag_s
        self.dw_prediction_max_s = config.guard.dw_prediction_max_s
        output_max_s = config.guard.output_speed_prediction_max_s
        # per speed: how far a rate is extrapolated at most, and the sample age from which it
        # is not (the motor's samples may be missed; an output reading unchanged over a whole
        # prediction span is steady: 1 ms samples of a changing speed always change)
        self._prediction_max_s = {"motor": self.dw_prediction_max_s, "output": output_max_s}
        self._rate_stale_s = {"motor": _MOTOR_RATE_STALE_S, "output": output_max_s}
        self.limited_count = 0
        # per speed ("motor", "output"): last sample (rad/s), its rate (rad/s^2), its age (s)
        self._speed_last: dict[str, float] = {}
        self._speed_rate: dict[str, float] = {"motor": 0.0, "output": 0.0}
        self._speed_age_s: dict[str, float] = {"motor": 0.0, "output": 0.0}

    def observe_speeds(
        self, motor_speed_rad_s: float, output_shaft_speed_rad_s: float, valid: bool, dt_s: float
    ) -> None:
        """Track the motor and the output-shaft speed samples (a changed value is a new
        sample) for the dw prediction: each has its own message and cycle (INV_Status 5 ms,
        TSM_Speeds 1 ms), so each has its own rate."""
        for name, speed in (("motor", motor_speed_rad_s), ("output", output_shaft_speed_rad_s)):
            speed = speed if valid else math.nan
            if not math.isfinite(speed):
                self._speed_last.pop(name, None)
                self._speed_rate[name] = 0.0
                self._speed_age_s[name] = 0.0
                continue
            last = self._speed_last.get(name)
            age_s = self._speed_age_s[name] + dt_s
            if last is None:
                self._speed_rate[name] = 0.0
                age_s = 0.0
            elif speed != last:
                self._speed_rate[name] = (speed - last) / age_s
                age_s = 0.0
            self._speed_last[name] = speed
            self._speed_age_s[name] = age_s

    def _speed_change(self, name: str, dt_s: float) -> float:
        """How far speed ``name`` moves from its last sample by the next cycle (rad/s)."""
        age_s = self._speed_age_s[name]
        if age_s >= self._rate_stale_s[name] - TIME_EPS_S:
            return 0.0  # no new value for that long: the old rate no longer holds
        return self._speed_rate[name] * min(age_s + dt_s, self._prediction_max_s[name])

    def predicted_dw_rad_s(self, direction: float, dw: float, dt_s: float) -> float:
        """dw of gear ``direction`` extrapolated to the next cycle, each speed from its last
        two samples."""
        ratio = self.gear2_ratio if direction > 0.0 else self.gear1_ratio
        converged = dw + self._speed_change("motor", dt_s) / ratio
        # the motor's speed control converging on synchronism stops there: its part is not
        # extrapolated through zero; a ringing output shaft does swing through it
        if converged * dw <= 0.0:
            converged = 0.0
        return converged - self._speed_change("output", dt_s)

    def push_from_other_side_max_n(
        self, direction: float, position_m: float, velocity_m_s: float, dt_s: float
    ) -> float:
        """Largest push (N) towards gear ``direction`` from the other side of neutral after
        which the sleeve still coasts to rest inside the neutral window (rule 2).

        The sleeve may move towards the gear at most at ``room / coast_time`` (room: distance
        to the far edge of the neutral window). A push adds |F|·(dt + lag)/m to that speed
        (the actuator's force lag keeps it acting after the command drops); a sleeve still
        moving away first has its momentum removed within the cycle (|F|·dt/m), which is why
        braking it is not limited."""
        if not math.isfinite(velocity_m_s) or not dt_s > 0.0:
            return 0.0  # unknown motion: no push towards an unsynchronised gear
        if self.coast_time_s <= 0.0:
            return math.inf
        room_m = self.neutral_window_m - position_m * direction
        if not room_m > 0.0:
            return 0.0
        speed_allowed_m_s = room_m / self.coast_time_s
        towards_m_s = velocity_m_s * direction
        m = self.sleeve_mass_kg
        push_n = speed_allowed_m_s * m / (dt_s + self.actuator_lag_s)
        if towards_m_s >= 0.0:
            return max(0.0, push_n - towards_m_s * m / (dt_s + self.actuator_lag_s))
        return push_n - towards_m_s * m / dt_s

    def assist_allowed(
        self,
        position_m: float,
        position_valid: bool,
        force_n: float,
        torque_nm: float,
        motor_speed_rad_s: float,
        output_shaft_speed_rad_s: float,
        speeds_valid: bool,
    ) -> bool:
        """May the EM take the residual away in ENGAGE (rule 3)? The sleeve is under force on
        gear s's side, has reached its synchronizer (x·s at least geometry.first_contact_m)
        and is not engaged yet, and the torque turns the motor towards synchronism with gear s
        (torque·dw_s ≤ 0 on valid speeds): it can only shrink what the synchronizer has to
        remove, never drive the dog gear past the sleeve."""
        if not (position_valid and speeds_valid and force_n != 0.0):
            return False
        # the gear on whose side the sleeve stands (the loop may brake it there for a moment)
        direction = 1.0 if position_m > 0.0 else -1.0
        reach_m = position_m * direction
        if not self.first_contact_m <= reach_m < self.engaged_threshold_m:
            return False
        ratio = self.gear2_ratio if direction > 0.0 else self.gear1_ratio
        dw = motor_speed_rad_s / ratio - output_shaft_speed_rad_s
        return math.isfinite(dw) and torque_nm * dw <= 0.0

    def brake_max_n(self, direction: float, velocity_m_s: float, dt_s: float) -> float:
        """Largest force (N) towards gear ``direction`` that only brakes a sleeve moving away
        from it: the momentum m·v, less a margin for the velocity's age, outlasts the push
        over the cycle and the actuator's lag, so the lagging force slows the sleeve but
        cannot send it back (rule 2)."""
        away_m_s = -velocity_m_s * direction - self.brake_speed_margin_m_s
        if not away_m_s > 0.0 or not dt_s > 0.0:
            return 0.0  # also NaN
        return self.sleeve_mass_kg * away_m_s / (dt_s + self.actuator_lag_s)

    def bounces_back(
        self, direction: float, position_m: float, velocity_m_s: float, dt_s: float
    ) -> bool:
        """Does a sleeve moving away from gear ``direction`` reach the other gear's first
        contact within the cycle and the actuator's lag? Its rings turn it round at once, and
        a force towards gear ``direction`` still acting then drives it there: no braking."""
        away_m_s = -velocity_m_s * direction
        if not away_m_s > 0.0:
            return False
        reach_m = -position_m * direction + away_m_s * (dt_s + self.actuator_lag_s)
        return reach_m >= self.first_contact_m

    def engagement_allowed(
        self,
        direction: float,
        position_m: float,
        motor_speed_rad_s: float,
        output_shaft_speed_rad_s: float,
        speeds_valid: bool,
        dt_s: float = 0.0,
        predict: bool = True,
    ) -> bool:
        """May a force push towards gear (direction +1: gear 2, -1: gear 1) now?

        True on the other side of neutral too; how hard it may push from there outside
        DISENGAGE is :meth:`push_from_other_side_max_n`."""
        along_m = position_m * direction
        if along_m <= -self.neutral_window_m or along_m >= self.engaged_threshold_m:
            return True  # still on the other side (disengaging) or already engaged
        return self.synchronous(
            direction, motor_speed_rad_s, output_shaft_speed_rad_s, speeds_valid, dt_s, predict
        )

    def synchronous(
        self,
        direction: float,
        motor_speed_rad_s: float,
        output_shaft_speed_rad_s: float,
        speeds_valid: bool,
        dt_s: float = 0.0,
        predict: bool = True,
    ) -> bool:
        """|dw| of gear ``direction`` known, and measured (and with ``predict`` its
        prediction) within the limit."""
        if not speeds_valid:
            return False
        ratio = self.gear2_ratio if direction > 0.0 else self.gear1_ratio
        dw = motor_speed_rad_s / ratio - output_shaft_speed_rad_s
        predicted = self.predicted_dw_rad_s(direction, dw, dt_s) if predict else dw
        limit = self.engage_dw_max_rad_s
        return abs(dw) <= limit and abs(predicted) <= limit  # False for NaN

    def check(
        self, phase: ShiftPhase, measured: Measured, command: Command, dt_s: float = 0.001
    ) -> GuardedCommand:
        """Return ``command`` with every rule applied (never raises).

        Call once per cycle (``dt_s`` apart): it also takes this cycle's speed samples for the
        dw prediction."""
        position_m, position_valid, motor_speed_rad_s, output_shaft_speed_rad_s = measured[:4]
        speeds_valid, velocity_m_s, motor_speed_age_s = measured[4:]
        enable, force_n, mode, torque_nm, speed_rad_s = command
        self.observe_speeds(motor_speed_rad_s, output_shaft_speed_rad_s, speeds_valid, dt_s)
        # a NaN age compares False: stale
        speeds_valid = speeds_valid and motor_speed_age_s <= self.motor_speed_age_max_s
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
            # in DISENGAGE a force towards the old gear brakes the sleeve leaving it, while
            # that gear's speeds ring: judged on the measured dw, not extrapolated
            leaving = phase is P.DISENGAGE
            if not self.engagement_allowed(
                direction,
                position_m,
                motor_speed_rad_s,
                output_shaft_speed_rad_s,
                speeds_valid,
                dt_s,
                predict=not leaving,
            ):
                # leaving that gear, the force may only brake the sleeve (never reverse it)
                brake_max_n = self.brake_max_n(direction, velocity_m_s, dt_s) if leaving else 0.0
                if abs(force_n) > brake_max_n:
                    force_n = math.copysign(brake_max_n, force_n)
                    limited = True
            elif (
                not leaving
                and position_m * direction <= -self.neutral_window_m
                and not self.synchronous(
                    direction, motor_speed_rad_s, output_shaft_speed_rad_s, speeds_valid, dt_s
                )
            ):
                # moving to neutral in SAFE_NEUTRAL, a sleeve about to hit the other gear's
                # rings is not braked towards gear s: they turn it round, and the lagging
                # force drives it there
                bouncing = phase is P.SAFE_NEUTRAL and self.bounces_back(
                    direction, position_m, velocity_m_s, dt_s
                )
                push_max_n = (
                    0.0
                    if bouncing
                    else self.push_from_other_side_max_n(direction, position_m, velocity_m_s, dt_s)
                )
                if abs(force_n) > push_max_n:
                    force_n = math.copysign(push_max_n, force_n)
                    limited = True
        # --- motor
        torque_limit = self.torque_limit_nm[phase]
        if phase is P.ENGAGE and force_n == 0.0 and abs(position_m) < self.engaged_threshold_m:
            # a tooth-butt pulse turns the dog gear while the sleeve is not pushed into the
            # teeth and not engaged: nothing carries the torque to the wheels
            torque_limit = self.butt_torque_max_nm if position_valid else 0.0
        elif phase is P.ENGAGE and self.assist_allowed(
            position_m,
            position_valid,
            force_n,
            torque_nm,
            motor_speed_rad_s,
            output_shaft_speed_rad_s,
            speeds_valid,
        ):
            torque_limit = self.assist_torque_max_nm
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
