"""The shift sequencer state machine: detects events, looks them up in the table, reacts.

Pure: no I/O, time only through ``dt_s``. Called once per TCU cycle by :class:`tcu.core.TcuCore`
before the controllers, so the commands of a cycle always belong to the phase it ends in.

Per cycle: all events are detected from the state at the start of the cycle, in the priority
order of :class:`Event`; they are applied in that order until one changes (or re-enters) the
phase. Reactions that stay in the phase (latching a fault code, say) let lower-priority events
through, so a shift request still gets its answer (rejected) while an input is invalid.
"""

from __future__ import annotations

import math

from tcu.config import TcuConfig
from tcu.sequencer.actuator_checks import ActuatorChecks
from tcu.sequencer.plausibility import SensorPlausibility
from tcu.sequencer.readings import Validity, gear_from_position
from tcu.sequencer.synchronism import sync_target_rad_s, synchronised
from tcu.sequencer.table import TRANSIENT_CODES, Action, Event, Reaction, reaction_for
from tcu.sequencer.tooth_butt import ToothButt
from tcu.types import (
    TIME_EPS_S,
    ActuatorState,
    FaultCode,
    Gear,
    InverterState,
    ShiftPhase,
    ShiftRequest,
    TcuInputs,
)

P = ShiftPhase

_SHIFTING = frozenset({P.TORQUE_REDUCTION, P.DISENGAGE, P.SPEED_SYNC, P.ENGAGE, P.TORQUE_RESTORE})


class Sequencer:
    """Shift phases of paper Section 3.2 with the fault paths of :mod:`tcu.sequencer.table`.

    Inputs per cycle: the (sanitised) inputs, their validity, the EM torque command of the
    previous cycle and the torque it is ramping towards (N·m), and dt (s).
    """

    def __init__(self, config: TcuConfig) -> None:
        self.config = config
        g = config.geometry
        s = config.sequencer
        self.ratios: dict[Gear, float] = {Gear.GEAR_1: g.gear1_ratio, Gear.GEAR_2: g.gear2_ratio}
        self.budgets_s: dict[ShiftPhase, float] = {
            P.TORQUE_REDUCTION: s.torque_reduction_budget_s,
            P.DISENGAGE: s.disengage_budget_s,
            P.SPEED_SYNC: s.speed_sync_budget_s,
            P.ENGAGE: s.engage_budget_s,
            P.TORQUE_RESTORE: s.torque_restore_budget_s,
            P.SAFE_NEUTRAL: s.safe_neutral_budget_s,
        }
        self.phase = P.INIT
        self.phase_time_s = 0.0
        self.phase_entries = 0  # increments on every entry, including re-entry of a phase
        self.engaged_gear = Gear.UNKNOWN
        self.old_gear = Gear.UNKNOWN
        self.target_gear = Gear.NEUTRAL
        self.retries_left = 0
        self.aborting = False
        self.neutral_confirmed = False
        self.latched_fault = FaultCode.NONE
        # a sensor not trusted after its implausibility, until clear_faults (no shift, no loop)
        self.position_distrusted = False
        self.speed_distrusted = False
        self.transient_fault = FaultCode.NONE
        self.transient_left_s = 0.0
        self.shift_count = 0
        self.pending_request = ShiftRequest.NONE
        # a request made during a shift, started once that shift ends in gear
        self.deferred_request = ShiftRequest.NONE
        self.sync_hold_s = 0.0
        self.engaged_hold_s = 0.0
        self.neutral_hold_s = 0.0
        self.unloaded_s = 0.0
        # time the phase's budget is extended by, beyond its calibrated value: the torque
        # phases' ramps take as long as the torque they start from needs (set by the core)
        self.budget_allowance_s = 0.0
        self.sync_lost_s = 0.0
        # the position and speed readings against the gear (SPEED/POSITION_IMPLAUSIBLE)
        self.plausibility = SensorPlausibility(config)
        # whether SAC_Status tells the truth (frozen, late, ahead of the commands, jumping)
        self.actuator_checks = ActuatorChecks(config)
        # time SAC_Status has been valid without a break (s), for the resume hold
        self.actuator_valid_s = 0.0
        self.last_events: list[Event] = []
        self._position_m = 0.0
        # tooth on tooth in ENGAGE: the stall watch and the resolution
        self.tooth_butt = ToothButt(config)

    # ----------------------------------------------------------------- external requests
    def request(self, gear: ShiftRequest) -> None:
        """Queue a gear request (VCU edge or tester); answered in the next cycle."""
        self.pending_request = gear

    def clear_faults(self) -> None:
        """Clear the latched fault code; FAULT_LATCHED restarts from INIT."""
        self.latched_fault = FaultCode.NONE
        self.position_distrusted = False
        self.speed_distrusted = False
        self.plausibility.speed_jumped = False
        if self.phase is P.FAULT_LATCHED:
            self._enter(P.INIT)

    def show_transient(self, code: FaultCode) -> None:
        """Show a non-latching code for the configured hold time."""
        self.transient_fault = code
        self.transient_left_s = self.config.sequencer.transient_fault_hold_s

    @property
    def fault_code(self) -> FaultCode:
        """Latched code if any, else a transient one still on hold, else NONE."""
        if self.latched_fault is not FaultCode.NONE:
            return self.latched_fault
        if self.transient_left_s > 0.0:
            return self.transient_fault
        return FaultCode.NONE

    def phase_budget_s(self, phase: ShiftPhase) -> float | None:
        """Time budget of a phase in s (None: the phase may last indefinitely)."""
        return self.budgets_s.get(phase)

    # ----------------------------------------------------------------- the cycle
    def step(
        self,
        inputs: TcuInputs,
        valid: Validity,
        torque_command_nm: float,
        torque_goal_nm: float,
        dt_s: float,
        force_command_n: float = 0.0,
        *,
        transmitted_nm: float = 0.0,
        zero_torque_nm: float = 0.0,
    ) -> ShiftPhase:
        """Advance one cycle; returns the phase the cycle ends in (see :meth:`detect`)."""
        self.phase_time_s += dt_s
        self._position_m = inputs.sleeve_position_m
        if self.transient_left_s > 0.0:
            self.transient_left_s -= dt_s
        events = self.detect(
            inputs,
            valid,
            torque_command_nm,
            torque_goal_nm,
            dt_s,
            force_command_n,
            transmitted_nm=transmitted_nm,
            zero_torque_nm=zero_torque_nm,
        )
        self.last_events = [event for event, _ in events]
        for event, event_fault in events:
            if self.apply(event, event_fault):
                break
        return self.phase

    def detect(
        self,
        inputs: TcuInputs,
        valid: Validity,
        torque_command_nm: float,
        torque_goal_nm: float,
        dt_s: float,
        force_command_n: float = 0.0,
        *,
        transmitted_nm: float = 0.0,
        zero_torque_nm: float = 0.0,
    ) -> list[tuple[Event, FaultCode]]:
        """Events of this cycle in priority order, each with its own fault code.

        ``torque_command_nm``: the shaped EM torque of the previous cycle, ``torque_goal_nm``
        the goal it goes to (N·m). ``force_command_n``: the shift force commanded in the
        previous cycle (N, 0 when the actuator was disabled), for the reported-force check.
        ``transmitted_nm``: the estimated torque the input shaft transmits (N·m at the motor,
        NaN: unknown); ``zero_torque_nm``: the EM torque that transmits none (what turns the
        motor side with the wheels), which the inverter must report at the end of the
        reduction."""
        cfg = self.config
        g = cfg.geometry
        phase = self.phase
        events: list[tuple[Event, FaultCode]] = []
        none = FaultCode.NONE

        # SAFE_STOP after start-up: the actuator has dropped its force because our commands
        # stopped arriving or failed E2E (its side of the safety contract); treat as a fault.
        # In INIT it is the silence of the TCU before this one (a restart): our commands take
        # it out of SAFE_STOP, so INIT waits for that, up to startup_safe_stop_s
        safe_stop = inputs.actuator_state == ActuatorState.SAFE_STOP
        waited_out = self.phase_time_s >= cfg.sequencer.startup_safe_stop_s - TIME_EPS_S
        actuator_faulted = valid.actuator and (
            inputs.actuator_state == ActuatorState.FAULT
            or (safe_stop and (phase is not P.INIT or waited_out))
        )
        inverter_faulted = valid.inverter and inputs.inverter_state == InverterState.FAULT
        if actuator_faulted:
            events.append((Event.ACTUATOR_FAULT, FaultCode.ACTUATOR_REPORTED_FAULT))
        if inverter_faulted:
            events.append((Event.INVERTER_FAULT, FaultCode.INVERTER_REPORTED_FAULT))
        if not valid.actuator:
            events.append((Event.INPUT_INVALID, FaultCode.ACTUATOR_RX_INVALID))
        elif not valid.inverter:
            events.append((Event.INPUT_INVALID, FaultCode.INVERTER_RX_INVALID))
        elif not valid.speed:
            events.append((Event.INPUT_INVALID, FaultCode.SPEED_RX_INVALID))
        if not valid.vehicle:
            events.append((Event.VEHICLE_INVALID, FaultCode.VEHICLE_RX_INVALID))

        engaged_dw_rad_s = self.speed_difference_rad_s(inputs, valid, self.engaged_gear)
        implausible = self.plausibility.check(
            phase, self.engaged_gear, inputs, valid, engaged_dw_rad_s, dt_s
        )
        if implausible is not none:
            events.append((Event.PLAUSIBILITY_FAILED, implausible))
        # SAC_Status contradicting the force: not debounced by plausibility_debounce_s (a loop
        # on such a reading pushes the sleeve across neutral within it). The checks run every
        # cycle: they keep timers and the force model
        self.actuator_valid_s = self.actuator_valid_s + dt_s if valid.actuator else 0.0
        checks = self.actuator_checks
        distrusted = self.position_distrusted
        frozen = checks.position_frozen_under_force(
            phase, distrusted, inputs, valid, dt_s, force_command_n
        )
        excess = checks.more_force_than_commanded(phase, inputs, valid, force_command_n, dt_s)
        echo_late = checks.force_echo_late(phase, inputs, valid, dt_s)
        jumped = checks.position_step_implausible(phase, distrusted, inputs, valid, dt_s)
        if frozen or excess or echo_late or jumped:
            events.append((Event.PLAUSIBILITY_FAILED, FaultCode.POSITION_IMPLAUSIBLE))

        budget = self.budgets_s.get(phase)
        budget_running = not (phase is P.SAFE_NEUTRAL and self.neutral_confirmed)
        if budget is not None:
            budget += self.budget_allowance_s
        if budget is not None and budget_running and self.phase_time_s >= budget - TIME_EPS_S:
            events.append((Event.PHASE_TIMEOUT, none))

        all_valid = valid.actuator and valid.inverter and valid.speed and valid.vehicle
        position_m = inputs.sleeve_position_m
        if phase is P.INIT:
            if all_valid and not safe_stop:
                measured = gear_from_position(position_m, g.engaged_threshold_m, g.neutral_window_m)
                if measured in (Gear.GEAR_1, Gear.GEAR_2):
                    events.append((Event.STARTUP_IN_GEAR, none))
                else:
                    events.append((Event.STARTUP_NOT_IN_GEAR, none))
        elif phase is P.TORQUE_REDUCTION:
            reported_ok = (
                valid.inverter
                and abs(inputs.motor_torque_nm - zero_torque_nm)
                <= cfg.sequencer.torque_zero_tolerance_nm
            )
            # the shafts unwound, not only the torque commanded off: a sleeve pulled out of a
            # wound driveline releases the twist into the vehicle (NaN: never unloaded)
            unloaded = abs(transmitted_nm) <= cfg.torque_shaping.transmitted_zero_nm
            self.unloaded_s = self.unloaded_s + dt_s if unloaded else 0.0
            held = self.unloaded_s >= cfg.torque_shaping.transmitted_zero_hold_s - TIME_EPS_S
            if torque_command_nm == 0.0 and reported_ok and unloaded and held:
                events.append((Event.TORQUE_ZERO_REACHED, none))
        elif phase is P.DISENGAGE or (phase is P.SAFE_NEUTRAL and not self.neutral_confirmed):
            settled = (
                valid.actuator
                and abs(position_m) <= g.neutral_window_m
                and abs(inputs.sleeve_velocity_m_s) <= cfg.sequencer.neutral_settle_velocity_m_s
            )
            # held a while: a sleeve the braking turns round inside the window is at rest
            # only for the instant of its reversal
            self.neutral_hold_s = self.neutral_hold_s + dt_s if settled else 0.0
            if settled and self.neutral_hold_s >= cfg.sequencer.neutral_hold_s - TIME_EPS_S:
                events.append((Event.NEUTRAL_REACHED, none))
        elif phase is P.SPEED_SYNC:
            within = synchronised(
                cfg.speed_sync,
                self.speed_difference_rad_s(inputs, valid, self.target_gear),
                self.sync_target_rad_s(inputs, valid),
                self.aborting,
            )
            self.sync_hold_s = self.sync_hold_s + dt_s if within else 0.0
            if within and self.sync_hold_s >= cfg.speed_sync.hold_s:
                events.append((Event.SPEED_SYNCED, none))
        elif phase is P.ENGAGE:
            direction = self.target_direction
            engaged = (
                valid.actuator
                and self.target_gear in self.ratios  # gear 1 or 2
                and direction * position_m >= g.engaged_threshold_m
                and direction * inputs.sleeve_velocity_m_s >= -cfg.sequencer.engaged_rebound_max_m_s
            )
            self.engaged_hold_s = self.engaged_hold_s + dt_s if engaged else 0.0
            if engaged and self.engaged_hold_s >= cfg.sequencer.engaged_hold_s - TIME_EPS_S:
                events.append((Event.ENGAGED, none))
            elif self.tooth_butt.detect(
                direction,
                position_m,
                valid.actuator,
                force_command_n,
                self.speed_difference_rad_s(inputs, valid, self.target_gear),
                self.sync_target_rad_s(inputs, valid),
                dt_s,
            ):
                events.append((Event.TOOTH_BUTT, none))
            if self._sync_lost(inputs, valid, dt_s):
                events.append((Event.SYNC_LOST, none))
        elif phase is P.TORQUE_RESTORE and torque_command_nm == torque_goal_nm:
            events.append((Event.TORQUE_RESTORED, none))

        deferred = self.deferred_request
        if phase is P.IN_GEAR and deferred is not ShiftRequest.NONE:
            if self.pending_request is ShiftRequest.NONE:
                self.pending_request = deferred
            self.deferred_request = ShiftRequest.NONE
        request = self.pending_request
        # a request made during start-up is held until INIT knows the gear
        if request is not ShiftRequest.NONE and phase is not P.INIT:
            requested = Gear(int(request))
            already = (phase is P.IN_GEAR and requested is self.engaged_gear) or (
                phase in _SHIFTING and requested is self.target_gear
            )
            if already:
                # asking again for the gear being shifted to withdraws a deferred request
                self.pending_request = ShiftRequest.NONE
                self.deferred_request = ShiftRequest.NONE
            else:
                acceptable = (
                    all_valid
                    and not actuator_faulted
                    and not inverter_faulted
                    and (phase is not P.SAFE_NEUTRAL or self.neutral_confirmed)
                    and not self.position_distrusted
                    and not self.speed_distrusted
                )
                events.append(
                    (Event.SHIFT_REQUESTED if acceptable else Event.SHIFT_REQUEST_INVALID, none)
                )
        return events

    def apply(self, event: Event, event_fault: FaultCode) -> bool:
        """React to one event via the table; True if the phase changed or was re-entered."""
        reaction = reaction_for(self.phase, event)
        if reaction.fault is not None:
            self._latch(reaction.fault)
        elif reaction.fault_from_event and event_fault is not FaultCode.NONE:
            self._latch(event_fault)
        next_phase = self._do_action(reaction)
        if event in (Event.SHIFT_REQUESTED, Event.SHIFT_REQUEST_INVALID):
            self.pending_request = ShiftRequest.NONE
        if next_phase is None:
            return False
        self._enter(next_phase)
        return True

    # ----------------------------------------------------------------- helpers
    def speed_difference_rad_s(self, inputs: TcuInputs, valid: Validity, gear: Gear) -> float:
        """dw = motor/i_gear - output shaft (rad/s); NaN if unknown."""
        ratio = self.ratios.get(gear)
        if ratio is None or not (valid.inverter and valid.speed):
            return math.nan
        return inputs.motor_speed_rad_s / ratio - inputs.output_shaft_speed_rad_s

    def sync_target_rad_s(self, inputs: TcuInputs, valid: Validity) -> float:
        """The speed difference (rad/s) the synchronisation aims at (NaN: unknown)."""
        return sync_target_rad_s(
            self.config.speed_sync, self.target_gear, inputs.output_shaft_speed_rad_s, valid.speed
        )

    def _sync_lost(self, inputs: TcuInputs, valid: Validity, dt_s: float) -> bool:
        """True when the target's |dw| has stayed beyond the guard's engagement limit for
        ``sequencer.sync_lost_s`` with the sleeve short of engaged and no tooth-butt pulse
        running: the guard withholds every push, so the engagement cannot go on (a cone
        that let go, a pulse that carried dw too far)."""
        g = self.config.geometry
        direction = self.target_direction
        dw = self.speed_difference_rad_s(inputs, valid, self.target_gear)
        lost = (
            valid.actuator
            and direction * inputs.sleeve_position_m < g.engaged_threshold_m
            and self.tooth_butt.resolving_s is None
            and not abs(dw) <= self.config.guard.engage_speed_difference_max_rad_s
        )
        self.sync_lost_s = self.sync_lost_s + dt_s if lost else 0.0
        return self.sync_lost_s >= self.config.sequencer.sync_lost_s - TIME_EPS_S

    @property
    def target_direction(self) -> float:
        """+1 when the target is gear 2 (positive travel), -1 otherwise."""
        return 1.0 if self.target_gear is Gear.GEAR_2 else -1.0

    @property
    def actuator_resuming(self) -> bool:
        """SAC_Status valid again after a break for less than ``actuator_resume_hold_s``."""
        return self.actuator_valid_s < self.config.sequencer.actuator_resume_hold_s - TIME_EPS_S

    def _latch(self, code: FaultCode) -> None:
        if code in TRANSIENT_CODES:
            self.show_transient(code)
        else:
            self.latched_fault = code
            if code is FaultCode.POSITION_IMPLAUSIBLE:
                self.position_distrusted = True
            elif code is FaultCode.SPEED_IMPLAUSIBLE:
                self.speed_distrusted = True

    def _do_action(self, reaction: Reaction) -> ShiftPhase | None:
        """Side effects of the reaction's action; returns the phase to enter (None = stay)."""
        action = reaction.action
        next_phase = reaction.next_phase
        if action is Action.NONE:
            return next_phase
        if action is Action.ENTER_GEAR:
            # only reached from INIT with valid inputs (detect() checked the position)
            self.enter_gear_from_position(self._position_m)
            return next_phase
        if action is Action.BEGIN_SHIFT or action is Action.BEGIN_SHIFT_FROM_NEUTRAL:
            self.old_gear = self.engaged_gear if action is Action.BEGIN_SHIFT else Gear.NEUTRAL
            self.target_gear = Gear(int(self.pending_request))
            self.retries_left = self.config.sequencer.engage_retries
            self.aborting = False
            return next_phase
        if action is Action.REJECT:
            self.show_transient(FaultCode.SHIFT_REJECTED)
            return next_phase
        if action is Action.DEFER:
            self.deferred_request = self.pending_request
            return next_phase
        if action is Action.RETRY_ENGAGE:
            if self.retries_left > 0:
                self.retries_left -= 1
                return next_phase
            if reaction.fault is None and not reaction.fault_from_event:
                # a retry without a code of its own (SYNC_LOST): giving up the target gear
                # is not silent
                self._latch(FaultCode.ENGAGE_TIMEOUT)
            action = Action.ABORT_TO_OLD_GEAR
        if action is Action.ABORT_TO_OLD_GEAR:
            if not self.aborting and self.old_gear in (Gear.GEAR_1, Gear.GEAR_2):
                self.aborting = True
                self.target_gear = self.old_gear
                return next_phase
            return P.SAFE_NEUTRAL
        if action is Action.MARK_ENGAGED:
            self.engaged_gear = self.target_gear
            return next_phase
        if action is Action.RESOLVE_TOOTH_BUTT:
            self.tooth_butt.begin_resolution()
            # the ENGAGE budget starts anew: it covers the resolution and the new push (a
            # cone's slow blocking phase before a butt would otherwise use it up)
            self.phase_time_s = 0.0
            return next_phase
        if action is Action.COMPLETE_SHIFT:
            if self.target_gear is not self.old_gear:
                self.shift_count += 1
            self.engaged_gear = self.target_gear
            return next_phase
        if action is Action.HOLD_NEUTRAL:
            self.neutral_confirmed = True
            self.engaged_gear = Gear.NEUTRAL
            return next_phase
        return next_phase  # pragma: no cover - every Action is handled above

    def _enter(self, phase: ShiftPhase) -> None:
        self.phase = phase
        self.phase_time_s = 0.0
        self.phase_entries += 1
        self.sync_hold_s = 0.0
        self.engaged_hold_s = 0.0
        self.neutral_hold_s = 0.0
        self.unloaded_s = 0.0
        self.budget_allowance_s = 0.0
        self.sync_lost_s = 0.0
        self.plausibility.phase_entered()
        self.tooth_butt.phase_entered(phase is P.ENGAGE)
        self.actuator_checks.phase_entered()
        if phase not in _SHIFTING and phase is not P.IN_GEAR:
            # a shift that ends out of gear ends the requests made during it too
            self.deferred_request = ShiftRequest.NONE
        if phase is P.INIT:
            self.engaged_gear = Gear.UNKNOWN
            self.target_gear = Gear.NEUTRAL
        elif phase is P.SAFE_NEUTRAL or phase is P.FAULT_LATCHED:
            self.neutral_confirmed = False
            self.target_gear = Gear.NEUTRAL
            self.engaged_gear = Gear.UNKNOWN
        elif phase is P.DISENGAGE:
            self.engaged_gear = Gear.UNKNOWN
        elif phase is P.IN_GEAR:
            self.target_gear = self.engaged_gear

    def enter_gear_from_position(self, position_m: float) -> None:
        """Start-up helper used by ENTER_GEAR: the engaged gear is the measured one."""
        g = self.config.geometry
        self.engaged_gear = gear_from_position(
            position_m, g.engaged_threshold_m, g.neutral_window_m
        )
        self.target_gear = self.engaged_gear
