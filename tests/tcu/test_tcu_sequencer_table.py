"""The sequencer executes its events -> reactions table: every phase × every event."""

from __future__ import annotations

import itertools

import pytest

from tcu.config import TcuConfig
from tcu.sequencer import REACTIONS, Action, Event, Sequencer, reaction_for
from tcu.types import FaultCode, Gear, ShiftPhase, ShiftRequest

P = ShiftPhase
SHIFTING = (P.TORQUE_REDUCTION, P.DISENGAGE, P.SPEED_SYNC, P.ENGAGE, P.TORQUE_RESTORE)
BUDGETED = (*SHIFTING, P.SAFE_NEUTRAL)
EVENT_CODES = {
    Event.ACTUATOR_FAULT: FaultCode.ACTUATOR_REPORTED_FAULT,
    Event.INVERTER_FAULT: FaultCode.INVERTER_REPORTED_FAULT,
    Event.INPUT_INVALID: FaultCode.SPEED_RX_INVALID,
    Event.VEHICLE_INVALID: FaultCode.VEHICLE_RX_INVALID,
    Event.PLAUSIBILITY_FAILED: FaultCode.POSITION_IMPLAUSIBLE,
}


def sequencer_in(phase: ShiftPhase) -> Sequencer:
    """A sequencer mid-way through a 1 -> 2 upshift, placed in ``phase``."""
    seq = Sequencer(TcuConfig())
    seq._enter(phase)
    seq.old_gear = Gear.GEAR_1
    seq.target_gear = Gear.GEAR_2
    seq.engaged_gear = Gear.GEAR_1 if phase in (P.IN_GEAR, P.TORQUE_REDUCTION) else Gear.UNKNOWN
    seq.retries_left = 1
    seq.aborting = False
    seq.pending_request = ShiftRequest.GEAR_2
    return seq


@pytest.mark.parametrize(
    ("phase", "event"),
    list(itertools.product(ShiftPhase, Event)),
    ids=lambda v: v.name,
)
def test_every_phase_and_event_reacts_as_the_table_says(phase: ShiftPhase, event: Event) -> None:
    seq = sequencer_in(phase)
    entries_before = seq.phase_entries
    reaction = reaction_for(phase, event)
    event_code = EVENT_CODES.get(event, FaultCode.NONE)

    changed = seq.apply(event, event_code)

    expected_phase = reaction.next_phase if reaction.next_phase is not None else phase
    assert seq.phase is expected_phase
    assert changed == (reaction.next_phase is not None)
    assert seq.phase_entries == entries_before + int(changed)
    if reaction.fault is not None:
        expected_code = reaction.fault
    elif reaction.fault_from_event:
        expected_code = event_code
    elif reaction.action is Action.REJECT:
        expected_code = FaultCode.SHIFT_REJECTED
    else:
        expected_code = FaultCode.NONE
    assert seq.fault_code is expected_code
    if reaction.action is Action.ABORT_TO_OLD_GEAR:
        assert seq.target_gear is Gear.GEAR_1 and seq.aborting
    if reaction.action is Action.RETRY_ENGAGE:
        assert seq.retries_left == 0 and seq.target_gear is Gear.GEAR_2
    if event in (Event.SHIFT_REQUESTED, Event.SHIFT_REQUEST_INVALID):
        assert seq.pending_request is ShiftRequest.NONE
    deferred = reaction.action is Action.DEFER
    assert seq.deferred_request is (ShiftRequest.GEAR_2 if deferred else ShiftRequest.NONE)


def test_table_covers_every_phase() -> None:
    assert set(REACTIONS) == set(ShiftPhase)


@pytest.mark.parametrize("phase", BUDGETED, ids=lambda p: p.name)
def test_every_budgeted_phase_has_a_timeout_reaction_with_a_fault_code(phase: ShiftPhase) -> None:
    reaction = reaction_for(phase, Event.PHASE_TIMEOUT)
    assert reaction.next_phase is not None
    assert reaction.fault is not None and reaction.fault is not FaultCode.NONE


def test_fault_events_during_a_shift_always_latch_a_code() -> None:
    for phase, event in itertools.product(SHIFTING, EVENT_CODES):
        reaction = reaction_for(phase, event)
        assert reaction.fault is not None or reaction.fault_from_event, (phase, event)


def test_only_engagement_leads_from_neutral_phases_back_into_gear() -> None:
    for phase in (P.DISENGAGE, P.SPEED_SYNC, P.ENGAGE, P.SAFE_NEUTRAL):
        for event in Event:
            nxt = reaction_for(phase, event).next_phase
            if nxt in (P.IN_GEAR, P.TORQUE_RESTORE):
                assert (phase, event) == (P.ENGAGE, Event.ENGAGED)


def test_fault_latched_is_left_only_by_clear_faults() -> None:
    for event in Event:
        assert reaction_for(P.FAULT_LATCHED, event).next_phase is None
    seq = sequencer_in(P.FAULT_LATCHED)
    seq.latched_fault = FaultCode.DISENGAGE_TIMEOUT
    seq.clear_faults()
    assert seq.phase is P.INIT and seq.fault_code is FaultCode.NONE


def test_retry_fallback_is_abort_then_safe_neutral() -> None:
    seq = sequencer_in(P.ENGAGE)
    seq.retries_left = 0
    seq.apply(Event.PHASE_TIMEOUT, FaultCode.NONE)
    assert seq.phase is P.DISENGAGE  # backing off to neutral, now towards the old gear
    assert seq.target_gear is Gear.GEAR_1 and seq.aborting
    seq._enter(P.ENGAGE)
    seq.apply(Event.PHASE_TIMEOUT, FaultCode.NONE)
    assert seq.phase is P.SAFE_NEUTRAL
    assert seq.fault_code is FaultCode.ENGAGE_TIMEOUT


def test_abort_without_an_old_gear_goes_to_safe_neutral() -> None:
    seq = sequencer_in(P.SPEED_SYNC)
    seq.old_gear = Gear.NEUTRAL  # the shift started from neutral
    seq.apply(Event.PHASE_TIMEOUT, FaultCode.NONE)
    assert seq.phase is P.SAFE_NEUTRAL
    assert seq.fault_code is FaultCode.SYNC_TIMEOUT


def test_complete_shift_counts_only_a_changed_gear() -> None:
    seq = sequencer_in(P.TORQUE_RESTORE)
    seq.apply(Event.TORQUE_RESTORED, FaultCode.NONE)
    assert seq.phase is P.IN_GEAR and seq.shift_count == 1 and seq.engaged_gear is Gear.GEAR_2
    aborted = sequencer_in(P.TORQUE_RESTORE)
    aborted.target_gear = Gear.GEAR_1
    aborted.apply(Event.TORQUE_RESTORED, FaultCode.NONE)
    assert aborted.shift_count == 0 and aborted.engaged_gear is Gear.GEAR_1


def test_the_documented_table_is_the_code_table() -> None:
    from pathlib import Path

    doc = Path(__file__).parents[2] / "docs" / "tcu-core.md"
    documented = {}
    for line in doc.read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[0] in ShiftPhase.__members__ and cells[1] in Event.__members__:
            documented[(ShiftPhase[cells[0]], Event[cells[1]])] = tuple(cells[2:])
    in_code = {}
    for phase, row in REACTIONS.items():
        for event, r in row.items():
            nxt = r.next_phase.name if r.next_phase is not None else "stay"
            act = r.action.name if r.action is not Action.NONE else "—"
            if r.fault is not None:
                fault = r.fault.name
            else:
                fault = "from event" if r.fault_from_event else "—"
            in_code[(phase, event)] = (nxt, act, fault)
    assert documented == in_code
