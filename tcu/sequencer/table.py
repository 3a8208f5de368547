"""The shift sequencer's events -> reactions table (paper Section 3.2 plus fault paths).

Every (phase, event) pair has exactly one :class:`Reaction`: the next phase (``None`` = stay in
the phase without re-entering it), an action with a defined side effect, and a fault code to
latch. Pairs not listed explicitly are ignored (stay, no action, no fault). Two actions have a
uniform fallback, applied by the sequencer and documented here so the table stays the one
source of truth:

* ``RETRY_ENGAGE``: if engagement retries are left, use one and go to ``next_phase`` with the
  same target; otherwise behave as ``ABORT_TO_OLD_GEAR`` (with the same ``next_phase``), and a
  reaction without a fault code of its own then latches ENGAGE_TIMEOUT (the target gear was
  given up).
* ``ABORT_TO_OLD_GEAR``: if this shift has not already been aborted and it started from a
  gear, make the old gear the target and go to ``next_phase``; otherwise go to SAFE_NEUTRAL
  (zero torque, sleeve to neutral).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, auto

from tcu.types import FaultCode, ShiftPhase


class Event(Enum):
    """What the sequencer detects in a cycle, listed in priority order (first = highest)."""

    ACTUATOR_FAULT = auto()  # SAC reports FAULT
    INVERTER_FAULT = auto()  # inverter reports FAULT
    INPUT_INVALID = auto()  # actuator, inverter or speed input invalid (code names which)
    VEHICLE_INVALID = auto()  # VCU inputs invalid (driver demand unknown)
    PLAUSIBILITY_FAILED = auto()  # sleeve vs gear or speeds vs ratio, debounced
    PHASE_TIMEOUT = auto()  # phase time budget used up
    STARTUP_IN_GEAR = auto()  # all inputs valid, sleeve in a gear
    STARTUP_NOT_IN_GEAR = auto()  # all inputs valid, sleeve in neutral or between
    TORQUE_ZERO_REACHED = auto()
    NEUTRAL_REACHED = auto()
    SPEED_SYNCED = auto()  # |dw| < threshold held for the debounce time
    ENGAGED = auto()
    TOOTH_BUTT = auto()  # sleeve stalled tooth on tooth under the engagement force
    SYNC_LOST = auto()  # target's speed difference beyond the guard's engagement limit
    TORQUE_RESTORED = auto()
    SHIFT_REQUESTED = auto()  # a new, acceptable gear request
    SHIFT_REQUEST_INVALID = auto()  # a request that cannot be served now


class Action(Enum):
    """Side effect of a reaction (besides the phase change and the fault latch)."""

    NONE = auto()
    ENTER_GEAR = auto()  # start-up: the engaged gear is the measured one
    BEGIN_SHIFT = auto()  # old gear := engaged gear, target := requested gear
    BEGIN_SHIFT_FROM_NEUTRAL = auto()  # old gear := neutral, target := requested gear
    REJECT = auto()  # show SHIFT_REJECTED (not latching), drop the request
    DEFER = auto()  # hold the request until the shift in progress ends in gear
    RETRY_ENGAGE = auto()
    ABORT_TO_OLD_GEAR = auto()
    MARK_ENGAGED = auto()  # the target gear is mechanically engaged
    RESOLVE_TOOTH_BUTT = auto()  # relieve, turn the dog gear, push again (fresh budget)
    COMPLETE_SHIFT = auto()  # back in gear; counts the shift if the gear changed
    HOLD_NEUTRAL = auto()  # SAFE_NEUTRAL reached neutral: stop the budget, hold


@dataclass(frozen=True, slots=True)
class Reaction:
    """next_phase None = stay; fault None = no latch; ``fault_from_event`` latches the event's
    own code (which input was invalid, which plausibility check failed)."""

    next_phase: ShiftPhase | None = None
    action: Action = Action.NONE
    fault: FaultCode | None = None
    fault_from_event: bool = False


# codes shown for ``transient_fault_hold_s`` and not latched: the TCU goes on
TRANSIENT_CODES = frozenset(
    {FaultCode.GUARD_LIMITED, FaultCode.SHIFT_REJECTED, FaultCode.TOOTH_BUTT}
)

IGNORE = Reaction()
STAY_LATCH = Reaction(fault_from_event=True)
REJECT = Reaction(action=Action.REJECT)
DEFER = Reaction(action=Action.DEFER)

P = ShiftPhase
E = Event
F = FaultCode
A = Action


def _to_safe_neutral(fault: FaultCode | None = None) -> Reaction:
    return Reaction(P.SAFE_NEUTRAL, fault=fault, fault_from_event=fault is None)


_SHIFT_REJECTS: dict[Event, Reaction] = {E.SHIFT_REQUESTED: REJECT, E.SHIFT_REQUEST_INVALID: REJECT}
# a gear the vehicle asks for during a shift is its next shift, not a refused one
_SHIFT_DEFERS: dict[Event, Reaction] = {E.SHIFT_REQUESTED: DEFER, E.SHIFT_REQUEST_INVALID: REJECT}

REACTIONS: dict[ShiftPhase, dict[Event, Reaction]] = {
    P.INIT: {
        E.STARTUP_IN_GEAR: Reaction(P.IN_GEAR, A.ENTER_GEAR),
        E.STARTUP_NOT_IN_GEAR: Reaction(P.SAFE_NEUTRAL),
        E.INPUT_INVALID: IGNORE,  # waiting for inputs is what INIT is for
        E.VEHICLE_INVALID: IGNORE,
        E.ACTUATOR_FAULT: Reaction(fault=F.ACTUATOR_REPORTED_FAULT),
        E.INVERTER_FAULT: Reaction(fault=F.INVERTER_REPORTED_FAULT),
        E.PLAUSIBILITY_FAILED: STAY_LATCH,
        # no request events here: a request made during start-up waits for IN_GEAR
    },
    P.IN_GEAR: {
        E.SHIFT_REQUESTED: Reaction(P.TORQUE_REDUCTION, A.BEGIN_SHIFT),
        E.SHIFT_REQUEST_INVALID: REJECT,
        # keep driving in the engaged gear; shifts are refused while the input is bad
        E.INPUT_INVALID: STAY_LATCH,
        E.VEHICLE_INVALID: STAY_LATCH,  # torque ramps to zero (demand unknown)
        E.ACTUATOR_FAULT: Reaction(fault=F.ACTUATOR_REPORTED_FAULT),
        E.INVERTER_FAULT: Reaction(fault=F.INVERTER_REPORTED_FAULT),
        E.PLAUSIBILITY_FAILED: _to_safe_neutral(),  # popped out of gear or wrong speeds
    },
    P.TORQUE_REDUCTION: {
        E.TORQUE_ZERO_REACHED: Reaction(P.DISENGAGE),
        # still in the old gear: aborting means restoring torque in it
        E.PHASE_TIMEOUT: Reaction(P.TORQUE_RESTORE, A.ABORT_TO_OLD_GEAR, F.TORQUE_RAMP_TIMEOUT),
        E.INPUT_INVALID: Reaction(P.TORQUE_RESTORE, A.ABORT_TO_OLD_GEAR, fault_from_event=True),
        E.VEHICLE_INVALID: STAY_LATCH,
        E.ACTUATOR_FAULT: Reaction(
            P.TORQUE_RESTORE, A.ABORT_TO_OLD_GEAR, F.ACTUATOR_REPORTED_FAULT
        ),
        E.INVERTER_FAULT: Reaction(
            P.TORQUE_RESTORE, A.ABORT_TO_OLD_GEAR, F.INVERTER_REPORTED_FAULT
        ),
        E.PLAUSIBILITY_FAILED: _to_safe_neutral(),
        **_SHIFT_DEFERS,
    },
    P.DISENGAGE: {
        E.NEUTRAL_REACHED: Reaction(P.SPEED_SYNC),
        # sleeve stuck in the old gear: push it back home and restore torque there
        E.PHASE_TIMEOUT: Reaction(P.ENGAGE, A.ABORT_TO_OLD_GEAR, F.DISENGAGE_TIMEOUT),
        E.INPUT_INVALID: _to_safe_neutral(),
        E.VEHICLE_INVALID: STAY_LATCH,
        E.ACTUATOR_FAULT: _to_safe_neutral(F.ACTUATOR_REPORTED_FAULT),
        E.INVERTER_FAULT: _to_safe_neutral(F.INVERTER_REPORTED_FAULT),
        E.PLAUSIBILITY_FAILED: _to_safe_neutral(),
        **_SHIFT_DEFERS,
    },
    P.SPEED_SYNC: {
        E.SPEED_SYNCED: Reaction(P.ENGAGE),
        # re-enter synchronisation with the old gear as target (fresh budget)
        E.PHASE_TIMEOUT: Reaction(P.SPEED_SYNC, A.ABORT_TO_OLD_GEAR, F.SYNC_TIMEOUT),
        E.INPUT_INVALID: _to_safe_neutral(),
        E.VEHICLE_INVALID: STAY_LATCH,
        E.ACTUATOR_FAULT: _to_safe_neutral(F.ACTUATOR_REPORTED_FAULT),
        E.INVERTER_FAULT: _to_safe_neutral(F.INVERTER_REPORTED_FAULT),
        E.PLAUSIBILITY_FAILED: _to_safe_neutral(),
        **_SHIFT_DEFERS,
    },
    P.ENGAGE: {
        E.ENGAGED: Reaction(P.TORQUE_RESTORE, A.MARK_ENGAGED),
        # tooth on tooth is a normal event: resolved in the phase, shown but not latched
        E.TOOTH_BUTT: Reaction(action=A.RESOLVE_TOOTH_BUTT, fault=F.TOOTH_BUTT),
        # the guard withholds the push: back off, re-synchronise, engage again (no fault:
        # the retry is what the budget would have led to, only sooner)
        E.SYNC_LOST: Reaction(P.DISENGAGE, A.RETRY_ENGAGE),
        # blocked sleeve: back off to neutral, re-synchronise, engage again
        E.PHASE_TIMEOUT: Reaction(P.DISENGAGE, A.RETRY_ENGAGE, F.ENGAGE_TIMEOUT),
        E.INPUT_INVALID: _to_safe_neutral(),
        E.VEHICLE_INVALID: STAY_LATCH,
        E.ACTUATOR_FAULT: _to_safe_neutral(F.ACTUATOR_REPORTED_FAULT),
        E.INVERTER_FAULT: _to_safe_neutral(F.INVERTER_REPORTED_FAULT),
        E.PLAUSIBILITY_FAILED: _to_safe_neutral(),
        **_SHIFT_DEFERS,
    },
    P.TORQUE_RESTORE: {
        E.TORQUE_RESTORED: Reaction(P.IN_GEAR, A.COMPLETE_SHIFT),
        # the gear is engaged: finish in gear, IN_GEAR handles what is left
        E.PHASE_TIMEOUT: Reaction(P.IN_GEAR, A.COMPLETE_SHIFT, F.TORQUE_RAMP_TIMEOUT),
        E.INPUT_INVALID: Reaction(P.IN_GEAR, A.COMPLETE_SHIFT, fault_from_event=True),
        E.VEHICLE_INVALID: STAY_LATCH,
        E.ACTUATOR_FAULT: Reaction(P.IN_GEAR, A.COMPLETE_SHIFT, F.ACTUATOR_REPORTED_FAULT),
        E.INVERTER_FAULT: Reaction(P.IN_GEAR, A.COMPLETE_SHIFT, F.INVERTER_REPORTED_FAULT),
        E.PLAUSIBILITY_FAILED: _to_safe_neutral(),
        **_SHIFT_DEFERS,
    },
    P.SAFE_NEUTRAL: {
        E.NEUTRAL_REACHED: Reaction(action=A.HOLD_NEUTRAL),
        E.PHASE_TIMEOUT: Reaction(P.FAULT_LATCHED, fault=F.DISENGAGE_TIMEOUT),
        # recovery: from a confirmed neutral a valid request synchronises to the new gear
        E.SHIFT_REQUESTED: Reaction(P.SPEED_SYNC, A.BEGIN_SHIFT_FROM_NEUTRAL),
        E.SHIFT_REQUEST_INVALID: REJECT,
        E.INPUT_INVALID: STAY_LATCH,
        E.VEHICLE_INVALID: STAY_LATCH,
        E.ACTUATOR_FAULT: Reaction(fault=F.ACTUATOR_REPORTED_FAULT),
        E.INVERTER_FAULT: Reaction(fault=F.INVERTER_REPORTED_FAULT),
        E.PLAUSIBILITY_FAILED: STAY_LATCH,
    },
    P.FAULT_LATCHED: {
        # terminal until clear_faults(); commands stay off
        **_SHIFT_REJECTS,
    },
}


def reaction_for(phase: ShiftPhase, event: Event) -> Reaction:
    """The table entry for (phase, event); unlisted pairs are ignored."""
    return REACTIONS[phase].get(event, IGNORE)
