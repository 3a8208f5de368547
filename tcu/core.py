"""The TCU core: one pure cycle from decoded inputs to commands.

``TcuCore(config).step(inputs, dt_s) -> TcuOutputs`` is called at the actuator rate (1 ms) by
the service's scheduler. Inside one cycle, in this order:

1. sanitise the inputs: a group (actuator, inverter, speed, vehicle) is usable only if its
   valid flag is set and its values are finite and in range; bad values never raise;
2. the shift sequencer (events -> reactions table) decides the phase;
3. controllers for that phase: the EM torque ramps (reduction, restoration, in gear), the
   speed-synchronisation PI (or a SPEED-mode request), the shift-force strategy (engagement
   with ``strategy.engage``, disengagement and the safe move to neutral with
   ``strategy.disengage``); strategies are re-seeded from the measured state on every phase
   entry (bumpless start);
4. the independent output guard clips what breaks a limit or the phase's rules;
5. outputs.

The core has no rate logic: slower CAN messages simply sample its latest outputs.
"""

from __future__ import annotations

import math

from tcu.config import TcuConfig
from tcu.control.driveline import (
    DrivelineObserver,
    TorqueShaper,
    damping_torque_nm,
    lash_damping_torque_nm,
    shift_ramp_time_s,
    torque_rate_limit_nm_s,
)
from tcu.control.speed_sync import (
    EngageAssist,
    SpeedSyncController,
    SpeedSyncLaw,
    TimeOptimalSpeedSync,
    speed_difference_rad_s,
)
from tcu.control.strategies import ForceStrategy, make_disengage_strategy, make_strategy
from tcu.safety.guard import Command, Measured, OutputGuard
from tcu.sequencer.readings import Validity, gear_from_position
from tcu.sequencer.sequencer import Sequencer
from tcu.types import (
    ActuatorState,
    FaultCode,
    Gear,
    InverterState,
    MotorMode,
    ShiftPhase,
    ShiftRequest,
    TcuInputs,
    TcuOutputs,
)

P = ShiftPhase

_ACTUATOR_STATES = frozenset(int(s) for s in ActuatorState)
_INVERTER_STATES = frozenset(int(s) for s in InverterState)
_REQUESTS = {int(r): r for r in ShiftRequest}
_TORQUE_PHASES = frozenset({P.IN_GEAR, P.TORQUE_REDUCTION, P.TORQUE_RESTORE})
_MAX_DT_S = 0.1
_SLEEVE_SPEED_LIMIT_M_S = 10.0  # far beyond any shift; larger values are decoding errors


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)  # no number: TypeError, caught by validity


class TcuCore:
    """Sequencer + force strategies + speed synchronisation + torque shaping + output guard."""

    def __init__(self, config: TcuConfig | None = None) -> None:
        self.config = config if config is not None else TcuConfig()
        cfg = self.config
        self.sequencer = Sequencer(cfg)
        self.guard = OutputGuard(cfg)
        force_limit_n = cfg.limits.shift_force_max_n
        self.engage_strategy: ForceStrategy = make_strategy(
            cfg.strategy.engage, cfg.strategy, force_limit_n
        )
        self.disengage_strategy: ForceStrategy = make_disengage_strategy(
            cfg.strategy.disengage, cfg.strategy, force_limit_n
        )
        self.speed_sync: SpeedSyncLaw = (
            TimeOptimalSpeedSync(cfg.speed_sync, cfg.driveline.motor_side_inertia_kg_m2)
            if cfg.speed_sync.mode == "time-optimal"
            else SpeedSyncController(cfg.speed_sync)
        )
        self.speed_sync_torque_mode = cfg.speed_sync.mode != "speed"
        self.ratios = {Gear.GEAR_1: cfg.geometry.gear1_ratio, Gear.GEAR_2: cfg.geometry.gear2_ratio}
        self.engaged_position_m = cfg.geometry.sleeve_engaged_position_m
        self.engaged_threshold_m = cfg.geometry.engaged_threshold_m
        self.hold_force_n = cfg.strategy.hold_force_n
        self.torque_max_nm = cfg.limits.motor_torque_max_nm
        self.ramp_rate_nm_s = cfg.sequencer.torque_ramp_rate_nm_s
        self.position_limit_m = 10.0 * cfg.geometry.travel_max_m  # beyond: a decoding error
        self.motor_speed_limit_rad_s = 2.0 * cfg.limits.motor_speed_max_rad_s
        self.force_sanity_n = 10.0 * cfg.limits.shift_force_max_n
        self.torque_sanity_nm = 10.0 * cfg.limits.motor_torque_max_nm
        self.torque_command_nm = 0.0
        self.shaper = TorqueShaper(cfg.torque_shaping.jerk_rise_s)
        self.observer = DrivelineObserver(cfg)
        self.zero_torque_nm = 0.0  # the EM torque that transmits none (motor side's inertia)
        self.reduction_from_nm = 0.0  # the shaped torque when the reduction began
        self.force_command_n = 0.0  # last cycle's guarded shift force (0 when disabled)
        self.last_vcu_request = ShiftRequest.NONE
        self.seen_entries = -1
        self.seen_pushes = 0
        self.butt_torque_nm = cfg.tooth_butt.torque_nm
        self.residual_min_rad_s = cfg.speed_sync.residual_min_rad_s
        self.engage_assist = EngageAssist(cfg.speed_sync)
        self.first_contact_m = cfg.geometry.first_contact_m
        self.assist_from_m = {
            Gear.GEAR_1: max(cfg.speed_sync.engage_assist_from_gear1_m, self.first_contact_m),
            Gear.GEAR_2: max(cfg.speed_sync.engage_assist_from_gear2_m, self.first_contact_m),
        }
        self.stall_push_force_n = cfg.tooth_butt.stall_push_force_n
        self.internal_error_count = 0
        self.last_valid = Validity(False, False, False, False)

    # ----------------------------------------------------------------- requests
    def request_shift(self, gear: ShiftRequest | Gear | int) -> None:
        """Manual request (e.g. a TESTER_ShiftRequest frame): 1 = gear 1, 2 = gear 2.

        Overrides the VCU until the VCU's request changes. Other values are ignored.
        """
        request = _REQUESTS.get(int(gear)) if isinstance(gear, int) else None
        if request is not None and request is not ShiftRequest.NONE:
            self.sequencer.request(request)

    def clear_faults(self) -> None:
        """Clear the latched fault code (FAULT_LATCHED restarts from INIT)."""
        self.sequencer.clear_faults()

    def clear_faults_when_idle(self) -> bool:
        """A tester's clear (TESTER_ClearFaults): clear the latched fault code only with no
        shift in progress (in gear, in neutral held, at start-up or latched); True if done."""
        seq = self.sequencer
        idle = seq.phase in (P.IN_GEAR, P.INIT, P.FAULT_LATCHED) or (
            seq.phase is P.SAFE_NEUTRAL and seq.neutral_confirmed
        )
        if idle:
            seq.clear_faults()
        return idle

    @property
    def phase(self) -> ShiftPhase:
        return self.sequencer.phase

    # ----------------------------------------------------------------- the cycle
    def validity(self, inputs: TcuInputs) -> Validity:
        """Which input groups are usable: flag set, values finite and in a sane range.

        Sane ranges are wide (10× the travel, the force and torque limits, 2× the speed limit,
        10 m/s sleeve speed); a value beyond them is a decoding or sensor error, not physics.
        """
        try:
            actuator = (
                inputs.actuator_valid is True
                and _finite(
                    inputs.sleeve_position_m,
                    inputs.sleeve_velocity_m_s,
                    inputs.shift_force_actual_n,
                )
                and abs(inputs.sleeve_position_m) <= self.position_limit_m
                and abs(inputs.sleeve_velocity_m_s) <= _SLEEVE_SPEED_LIMIT_M_S
                and abs(inputs.shift_force_actual_n) <= self.force_sanity_n
                and int(inputs.actuator_state) in _ACTUATOR_STATES
            )
            inverter = (
                inputs.inverter_valid is True
                and _finite(inputs.motor_speed_rad_s, inputs.motor_torque_nm)
                and abs(inputs.motor_speed_rad_s) <= self.motor_speed_limit_rad_s
                and abs(inputs.motor_torque_nm) <= self.torque_sanity_nm
                and int(inputs.inverter_state) in _INVERTER_STATES
            )
            speed = (
                inputs.speed_valid is True
                and _finite(inputs.output_shaft_speed_rad_s)
                and abs(inputs.output_shaft_speed_rad_s) <= self.motor_speed_limit_rad_s
            )
            vehicle = (
                inputs.vehicle_valid is True
                and _finite(inputs.driver_torque_demand_nm)
                and int(inputs.shift_request) in _REQUESTS
            )
        except (TypeError, ValueError, OverflowError):
            return Validity(False, False, False, False)
        return Validity(actuator, inverter, speed, vehicle)

    def step(self, inputs: TcuInputs, dt_s: float) -> TcuOutputs:
        """One cycle; never raises. dt_s in s (non-finite or ≤ 0: the nominal dt is used)."""
        try:
            return self._step(inputs, dt_s)
        except Exception:  # a last line of defence: the loop must never die
            self.internal_error_count += 1
            return self._safe_outputs()

    def _step(self, inputs: TcuInputs, dt_s: float) -> TcuOutputs:
        if not (isinstance(dt_s, float | int) and math.isfinite(dt_s) and dt_s > 0.0):
            dt_s = self.config.sequencer.nominal_dt_s
        elif dt_s > _MAX_DT_S:
            dt_s = _MAX_DT_S
        valid = self.validity(inputs)
        self.last_valid = valid
        seq = self.sequencer

        if valid.vehicle:
            vcu_request = _REQUESTS[int(inputs.shift_request)]
            if vcu_request is not self.last_vcu_request:
                self.last_vcu_request = vcu_request
                if vcu_request is not ShiftRequest.NONE:
                    seq.request(vcu_request)
            demand_nm = inputs.driver_torque_demand_nm
            torque_goal_nm = max(-self.torque_max_nm, min(self.torque_max_nm, demand_nm))
        else:
            torque_goal_nm = 0.0

        self._observe(inputs, valid, dt_s)
        before = seq.phase
        reducing = before is P.TORQUE_REDUCTION
        phase = seq.step(
            inputs,
            valid,
            self.shaper.value,
            0.0 if reducing else torque_goal_nm,
            dt_s,
            self.force_command_n,
            transmitted_nm=self.observer.transmitted_nm,
            zero_torque_nm=self.zero_torque_nm,
        )
        if seq.phase_entries != self.seen_entries:
            self.seen_entries = seq.phase_entries
            self.seen_pushes = seq.tooth_butt.push_count
            self._on_phase_entry(phase, before, inputs, valid)
        elif seq.tooth_butt.push_count != self.seen_pushes:
            # a tooth butt resolved: the engagement pushes again from the measured state
            self.seen_pushes = seq.tooth_butt.push_count
            self._on_phase_entry(phase, phase, inputs, valid)
        butt_stage = seq.tooth_butt.stage if phase is P.ENGAGE else None

        assisting = False  # the EM takes the residual away with the synchronizer
        position_m = inputs.sleeve_position_m
        velocity_m_s = inputs.sleeve_velocity_m_s
        enable = phase is not P.INIT and phase is not P.FAULT_LATCHED
        force_n = 0.0
        mode = MotorMode.OFF
        speed_request_rad_s = 0.0

        # --- shift force (never closed-loop on a position that is out of the travel or whose
        # sensor was found implausible: the detents hold the sleeve better than a wrong loop)
        position_usable = (
            abs(position_m) <= self.config.geometry.travel_max_m
            and not seq.position_distrusted
            # just back after a break: the frames must first show they are current
            and not seq.actuator_resuming
            # a loop on a reading this old is blind (frames held up behind a delayed one)
            and inputs.actuator_age_s <= self.config.sequencer.position_max_age_s
        )
        if valid.actuator and position_usable:
            if phase is P.ENGAGE or phase is P.TORQUE_RESTORE:
                target_m = self._engaged_target_m(seq.target_gear)
                beyond = abs(position_m) >= self.engaged_threshold_m and position_m * target_m > 0
                if beyond or phase is P.TORQUE_RESTORE:
                    # at the end stop: hold it there while torque comes back
                    force_n = math.copysign(self.hold_force_n, target_m)
                elif butt_stage is not None:
                    force_n = 0.0  # tooth on tooth: relieved while the dog gear is turned
                else:
                    force_n = self.engage_strategy.update(target_m, position_m, velocity_m_s, dt_s)
                    if seq.tooth_butt.push_boost and force_n * target_m > 0.0:
                        force_n = math.copysign(max(abs(force_n), self.stall_push_force_n), force_n)
                    along_m = position_m * math.copysign(1.0, target_m)
                    reached = along_m >= self.assist_from_m.get(seq.target_gear, math.inf)
                    assisting = phase is P.ENGAGE and reached
            elif phase is P.DISENGAGE or (phase is P.SAFE_NEUTRAL and not seq.neutral_confirmed):
                force_n = self.disengage_strategy.update(0.0, position_m, velocity_m_s, dt_s)

        if not assisting:
            self.engage_assist.reset()  # the rate of dw is taken only within one help

        # --- EM torque
        if phase in _TORQUE_PHASES:
            self.torque_command_nm = self._shaped_torque_nm(phase, torque_goal_nm, dt_s)
            mode = MotorMode.TORQUE
        elif phase is P.SPEED_SYNC and valid.inverter and valid.speed:
            ratio = self.ratios.get(seq.target_gear)
            target_rad_s = seq.sync_target_rad_s(inputs, valid)
            if ratio is not None and math.isfinite(target_rad_s):
                if self.speed_sync_torque_mode:
                    dw = speed_difference_rad_s(
                        inputs.motor_speed_rad_s, ratio, inputs.output_shaft_speed_rad_s
                    )
                    self.torque_command_nm = self.speed_sync.update(
                        dw - target_rad_s, dt_s, inputs.motor_torque_nm, ratio
                    )
                    mode = MotorMode.TORQUE
                else:
                    self.torque_command_nm = 0.0
                    speed_request_rad_s = (inputs.output_shaft_speed_rad_s + target_rad_s) * ratio
                    mode = MotorMode.SPEED
        elif assisting and valid.inverter and valid.speed and self.engage_assist.kp > 0.0:
            ratio = self.ratios.get(seq.target_gear)
            self.torque_command_nm = 0.0
            if ratio is not None:
                dw = speed_difference_rad_s(
                    inputs.motor_speed_rad_s, ratio, inputs.output_shaft_speed_rad_s
                )
                self.torque_command_nm = self.engage_assist.torque_nm(
                    dw, dt_s, inputs.inverter_age_s
                )
                mode = MotorMode.TORQUE
        elif butt_stage == "pulse" and valid.inverter and valid.speed:
            # give the dog gear a synchronisation residual back against the sleeve: it turns
            # the teeth apart (a flat top is crossed in a fraction of a pitch's time); every
            # second attempt the other way (a guide ring at its limiter turns only back)
            ratio = self.ratios.get(seq.target_gear)
            target_rad_s = seq.sync_target_rad_s(inputs, valid)
            if seq.tooth_butt.reversed:
                target_rad_s = -target_rad_s  # that way the teeth did not turn apart
            if ratio is not None and math.isfinite(target_rad_s):
                dw = speed_difference_rad_s(
                    inputs.motor_speed_rad_s, ratio, inputs.output_shaft_speed_rad_s
                )
                # full pulse torque until the least residual is reached, then none (never back;
                # the torque's lag and the 5 ms speed samples carry dw about 2 rad/s further,
                # which must stay inside the guard's engagement limit)
                reached = dw * math.copysign(1.0, target_rad_s) >= self.residual_min_rad_s
                self.torque_command_nm = (
                    0.0 if reached else math.copysign(self.butt_torque_nm, target_rad_s)
                )
                mode = MotorMode.TORQUE
        else:
            self.torque_command_nm = 0.0
        if mode is MotorMode.OFF:
            self.torque_command_nm = 0.0

        measured = Measured(
            position_m,
            valid.actuator,
            inputs.motor_speed_rad_s,
            inputs.output_shaft_speed_rad_s,
            valid.inverter and valid.speed,
            velocity_m_s,
            inputs.inverter_age_s,
        )
        command = Command(enable, force_n, mode, self.torque_command_nm, speed_request_rad_s)
        guarded = self.guard.check(phase, measured, command, dt_s)
        if guarded.limited:
            seq.show_transient(FaultCode.GUARD_LIMITED)
            # keep the ramp state equal to what is actually commanded
            if (
                self.torque_command_nm != guarded.motor_torque_request_nm
                and phase in _TORQUE_PHASES
            ):
                self.shaper.reset(guarded.motor_torque_request_nm)
            self.torque_command_nm = guarded.motor_torque_request_nm

        self.force_command_n = (
            guarded.shift_force_request_n if guarded.shift_actuator_enable else 0.0
        )
        if phase in _TORQUE_PHASES:
            # the gear the TCU drives through; the sequencer's debounced plausibility checks
            # hold it against the position and the speeds (a noisy reading is not a new gear)
            current_gear = seq.engaged_gear
        elif valid.actuator:
            g = self.config.geometry
            current_gear = gear_from_position(position_m, g.engaged_threshold_m, g.neutral_window_m)
        else:
            current_gear = Gear.UNKNOWN
        return TcuOutputs(
            shift_actuator_enable=guarded.shift_actuator_enable,
            shift_force_request_n=guarded.shift_force_request_n,
            motor_mode=guarded.motor_mode,
            motor_torque_request_nm=guarded.motor_torque_request_nm,
            motor_speed_request_rad_s=guarded.motor_speed_request_rad_s,
            phase=phase,
            current_gear=current_gear,
            target_gear=seq.target_gear,
            fault_code=seq.fault_code,
            shift_count=seq.shift_count,
        )

    # ----------------------------------------------------------------- helpers
    def _on_phase_entry(
        self, phase: ShiftPhase, previous: ShiftPhase, inputs: TcuInputs, valid: Validity
    ) -> None:
        """Bumpless start of the controllers of the phase just entered (from ``previous``)."""
        position_m = inputs.sleeve_position_m if valid.actuator else 0.0
        velocity_m_s = inputs.sleeve_velocity_m_s if valid.actuator else 0.0
        if phase is P.ENGAGE:
            target_m = self._engaged_target_m(self.sequencer.target_gear)
            self.engage_strategy.reset(position_m, velocity_m_s, target_m)
        elif phase is P.DISENGAGE or phase is P.SAFE_NEUTRAL:
            self.disengage_strategy.reset(position_m, velocity_m_s, 0.0)
        elif phase is P.SPEED_SYNC:
            self.speed_sync.reset()
        if phase is P.TORQUE_RESTORE or phase is P.SPEED_SYNC:
            self.torque_command_nm = 0.0  # EM torque is zero when these phases begin
            self.shaper.reset(0.0)
            if phase is P.TORQUE_RESTORE and valid.vehicle:
                self.sequencer.budget_allowance_s = self._ramp_time_s(
                    inputs.driver_torque_demand_nm
                )
        elif phase is P.TORQUE_REDUCTION:
            self.reduction_from_nm = self.shaper.value
            self.sequencer.budget_allowance_s = self._ramp_time_s(self.shaper.value)
        elif phase is P.IN_GEAR and previous not in _TORQUE_PHASES:
            # taking over a motor that already drives (start-up, a recovery): the torque goes
            # to the driver's demand from where it is, not through a step to zero and back
            reported_nm = inputs.motor_torque_nm if valid.inverter else 0.0
            if not math.isfinite(reported_nm):
                reported_nm = 0.0
            self.shaper.reset(max(-self.torque_max_nm, min(self.torque_max_nm, reported_nm)))
        elif phase not in _TORQUE_PHASES:
            self.shaper.reset(0.0)

    def _engaged_target_m(self, gear: Gear) -> float:
        if gear is Gear.GEAR_2:
            return self.engaged_position_m
        if gear is Gear.GEAR_1:
            return -self.engaged_position_m
        return 0.0

    def _observe(self, inputs: TcuInputs, valid: Validity, dt_s: float) -> None:
        """Step the driveline observer; the EM torque that transmits none."""
        obs = self.observer
        seq = self.sequencer
        if valid.inverter:
            fresh = inputs.inverter_age_s < 0.5 * dt_s  # a new INV_Status sample
            obs.update_transmitted(
                inputs.motor_speed_rad_s, inputs.motor_torque_nm, fresh, inputs.time_s, dt_s
            )
        else:
            obs.reset()
        ratio = self.ratios.get(seq.engaged_gear)
        in_gear = seq.phase in _TORQUE_PHASES
        if ratio is not None and in_gear and valid.speed and valid.vehicle:
            shaping = self.config.torque_shaping
            unloading = seq.phase is P.TORQUE_REDUCTION and self.shaper.at(0.0)
            washout_s = shaping.damping_unload_washout_s if unloading else shaping.damping_washout_s
            obs.update_twist(
                inputs.output_shaft_speed_rad_s, inputs.vehicle_speed_m_s, ratio, dt_s, washout_s
            )
            if valid.inverter:
                fresh = inputs.inverter_age_s < 0.5 * dt_s
                obs.update_lash(
                    inputs.motor_speed_rad_s, fresh, inputs.output_shaft_speed_rad_s, ratio
                )
            d = self.config.driveline
            # the motor side turning with the wheels, at the vehicle's acceleration
            wheel_accel_rad_s2 = inputs.vehicle_accel_m_s2 / d.wheel_radius_m
            accel_nm = d.motor_side_inertia_kg_m2 * ratio * d.final_drive_ratio * wheel_accel_rad_s2
            limit_nm = self.config.sequencer.torque_zero_tolerance_nm
            self.zero_torque_nm = max(-limit_nm, min(limit_nm, accel_nm))
        else:
            obs.reset_twist()
            self.zero_torque_nm = 0.0

    def _ramp_time_s(self, torque_nm: float) -> float:
        """The shift's S-curve time from ``torque_nm`` in the gear the torque goes through."""
        ratio = self.ratios.get(self.sequencer.engaged_gear)
        return 0.0 if ratio is None else shift_ramp_time_s(self.config, ratio, torque_nm)

    def _shaped_torque_nm(self, phase: ShiftPhase, goal_nm: float, dt_s: float) -> float:
        """The EM torque of a torque phase: the S-curve towards its goal, the motor side's
        own inertia in the reduction, and the active damping."""
        seq = self.sequencer
        shaping = self.config.torque_shaping
        ratio = self.ratios.get(seq.engaged_gear)
        jerk = shaping.in_gear_jerk_max_m_s3 if phase is P.IN_GEAR else shaping.shift_jerk_max_m_s3
        rate_nm_s = (
            torque_rate_limit_nm_s(self.config, ratio, jerk) if ratio else self.ramp_rate_nm_s
        )
        reducing = phase is P.TORQUE_REDUCTION
        shaped_nm = self.shaper.update(0.0 if reducing else goal_nm, rate_nm_s, dt_s)
        extra_nm = damping_torque_nm(self.config, self.observer.twist_rate_rad_s)
        extra_nm += lash_damping_torque_nm(self.config, self.observer.lash_rate_rad_s)
        if reducing:
            # blended in as the torque falls: at its end the motor turns itself with the wheels
            start_nm = abs(self.reduction_from_nm)
            share = 1.0 - abs(shaped_nm) / start_nm if start_nm > 0.0 else 1.0
            extra_nm += share * self.zero_torque_nm
        return shaped_nm + extra_nm

    def _safe_outputs(self) -> TcuOutputs:
        self.torque_command_nm = 0.0
        return TcuOutputs(
            shift_actuator_enable=False,
            shift_force_request_n=0.0,
            motor_mode=MotorMode.OFF,
            motor_torque_request_nm=0.0,
            motor_speed_request_rad_s=0.0,
            phase=self.sequencer.phase,
            current_gear=Gear.UNKNOWN,
            target_gear=self.sequencer.target_gear,
            fault_code=self.sequencer.fault_code,
            shift_count=self.sequencer.shift_count,
        )
