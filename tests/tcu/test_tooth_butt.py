"""Tooth on tooth in ENGAGE: detected from the stroke, resolved by relief and a motor pulse."""

from __future__ import annotations

import dataclasses
import itertools

import pytest
from tcu_toy_plant import ToyPlant, run

from tcu.config import SequencerConfig, SpeedSyncConfig, TcuConfig, ToothButtConfig
from tcu.core import TcuCore
from tcu.types import FaultCode, Gear, MotorMode, ShiftPhase, ShiftRequest, TcuOutputs

P = ShiftPhase
NO_ASSIST = TcuConfig(speed_sync=SpeedSyncConfig(engage_kp_nm_per_rad_s=0.0))


def _shift_into_a_butt(
    config: TcuConfig | None = None,
    turn_rad: float = 0.05,
    synchronised: bool = True,
    locked: bool = False,
    slip_rad_s: float = 0.0,
) -> tuple[TcuCore, list[TcuOutputs]]:
    """An upshift whose sleeve meets the teeth at 1 mm; with ``synchronised`` the contact has
    taken the speed difference away (nothing turns the teeth apart by itself) or left
    ``slip_rad_s`` in the target's sense; ``locked``: the dog gear cannot turn at all while
    they butt."""
    # the EM's assist off: the toy's contact alone sets dw (it stands for the synchronizer)
    core = TcuCore(config or NO_ASSIST)
    toy = ToyPlant(
        tooth_butt_turn_rad=turn_rad,
        synchronised_at_contact=synchronised,
        butt_locked=locked,
        contact_slip_rad_s=slip_rad_s,
    )
    run(core, toy, 0.05)
    toy.shift_request = ShiftRequest.GEAR_2
    return core, run(core, toy, 3.0)


def _pulses(history: list[TcuOutputs]) -> list[list[float]]:
    """The motor torque requests of each tooth-butt pulse (ENGAGE, motor in TORQUE mode)."""
    pulses: list[list[float]] = []
    for previous, out in itertools.pairwise(history):
        if out.phase is P.ENGAGE and out.motor_mode is MotorMode.TORQUE:
            if not (previous.phase is P.ENGAGE and previous.motor_mode is MotorMode.TORQUE):
                pulses.append([])
            pulses[-1].append(out.motor_torque_request_nm)
    return pulses


def test_a_tooth_butt_is_relieved_turned_by_a_motor_pulse_and_the_shift_completes() -> None:
    core, history = _shift_into_a_butt()
    tb = core.config.tooth_butt
    engage = [o for o in history if o.phase is P.ENGAGE]
    butt = [i for i, o in enumerate(engage) if o.fault_code is FaultCode.TOOTH_BUTT]
    assert butt, "the butt was not detected"
    first = butt[0]
    relief = round(tb.relief_s / 0.001)
    pulse = round(tb.pulse_s / 0.001)
    # relieved: no shift force and no motor torque, then the pulse towards gear 2 (+): full
    # pulse torque until the synchronisation residual is back, none after
    assert all(o.shift_force_request_n == 0.0 for o in engage[first : first + relief + pulse])
    assert all(o.motor_mode is MotorMode.OFF for o in engage[first : first + relief])
    torques = [o.motor_torque_request_nm for o in engage[first + relief : first + relief + pulse]]
    assert torques[0] == pytest.approx(tb.torque_nm)
    assert set(torques) <= {tb.torque_nm, 0.0}  # never the other way
    # then it pushes again and the gear engages; the butt is shown, never latched
    assert engage[first + relief + pulse + 5].shift_force_request_n > 0.0
    last = history[-1]
    assert last.phase is P.IN_GEAR and last.current_gear is Gear.GEAR_2
    assert last.fault_code is FaultCode.NONE and core.sequencer.tooth_butt.count == 1


def test_without_the_butt_handling_the_same_shift_times_out() -> None:
    config = dataclasses.replace(NO_ASSIST, tooth_butt=ToothButtConfig(attempts=0))
    core, history = _shift_into_a_butt(config, locked=True)
    assert any(o.fault_code is FaultCode.ENGAGE_TIMEOUT for o in history)
    assert core.sequencer.tooth_butt.count == 0 and not _pulses(history)


def test_a_turning_speed_difference_is_left_to_turn_the_teeth_apart() -> None:
    # the dog gear turns at the residual by itself: no butt, no pulse
    core, history = _shift_into_a_butt(synchronised=False)
    assert core.sequencer.tooth_butt.count == 0 and not _pulses(history)
    assert history[-1].phase is P.IN_GEAR and history[-1].current_gear is Gear.GEAR_2


def test_a_dog_gear_that_does_not_turn_ends_the_pulses_after_both_senses() -> None:
    # the dog gear is coupled to the wheels (a ring at its limiter, or a gear engaged while
    # the position reading says otherwise): each pulse ends at its probe, the second is the
    # other way, then no more; the budget timeout follows
    core, history = _shift_into_a_butt(turn_rad=1e9, locked=True)
    tb = core.config.tooth_butt
    first_engage = list(
        itertools.takewhile(
            lambda o: o.phase is not P.DISENGAGE,
            itertools.dropwhile(lambda o: o.phase is not P.ENGAGE, history),
        )
    )
    pulses = _pulses(first_engage)
    assert [pulse[0] > 0.0 for pulse in pulses] == [True, False]  # towards gear 2, then back
    assert all(len(pulse) <= round(tb.probe_s / 0.001) + 1 for pulse in pulses)
    assert any(o.fault_code is FaultCode.ENGAGE_TIMEOUT for o in history)


def test_a_sleeve_that_stops_short_of_any_synchronizer_contact_is_not_a_butt() -> None:
    # a jammed actuator (the sleeve never leaves neutral) is the budget's business
    core = TcuCore()
    toy = ToyPlant()
    run(core, toy, 0.05)
    toy.shift_request = ShiftRequest.GEAR_2
    history = run(core, toy, 0.3)
    assert any(o.phase is P.SPEED_SYNC for o in history)
    toy.stuck = True
    history += run(core, toy, 1.5)
    assert core.sequencer.tooth_butt.count == 0 and not _pulses(history)


def test_the_guard_allows_the_butt_pulse_only_under_a_relieved_unengaged_sleeve() -> None:
    from tcu.safety.guard import Command, Measured, OutputGuard

    config = TcuConfig()
    guard = OutputGuard(config)
    limit = config.tooth_butt.torque_nm

    def torque(force_n: float, position_m: float) -> float:
        out = guard.check(
            P.ENGAGE,
            Measured(position_m, True, 49.8, 41.0, True),
            Command(True, force_n, MotorMode.TORQUE, 400.0, 0.0),
        )
        return out.motor_torque_request_nm

    assert torque(0.0, 0.002) == pytest.approx(limit)
    # pushing into the teeth: no pulse (the assist may only turn the motor towards synchronism,
    # and these +400 N·m turn it away)
    assert torque(50.0, 0.002) == 0.0
    assert torque(0.0, config.geometry.engaged_threshold_m) == 0.0  # engaged: no torque


def test_a_push_stalled_under_a_weak_force_goes_on_firmly() -> None:
    # the position loop pushes softly near its target; a sleeve held there (friction in the
    # dog slots) is pushed with at least stall_push_force_n once the push has stalled
    config = dataclasses.replace(
        TcuConfig(),
        # the held reading below jumps there: not a sensor fault in this test
        sequencer=SequencerConfig(position_step_tolerance_m=0.01),
    )
    core = TcuCore(config)
    toy = ToyPlant()
    run(core, toy, 0.05)
    toy.shift_request = ShiftRequest.GEAR_2
    while core.phase is not P.ENGAGE:
        toy.step(core.step(toy.inputs(), 0.001), 0.001)
    held = dataclasses.replace(toy.inputs(), sleeve_position_m=0.0092, sleeve_velocity_m_s=0.0)
    forces = [core.step(held, 0.001).shift_force_request_n for _ in range(200)]
    stall = round(config.tooth_butt.stall_time_s / 0.001)
    assert 0.0 < forces[stall - 5] < config.tooth_butt.force_min_n  # the loop's soft push
    assert min(forces[stall + 5 :]) >= config.tooth_butt.stall_push_force_n
    assert core.sequencer.tooth_butt.count == 0  # not a butt


def test_a_butt_with_slip_left_in_the_target_sense_is_pulsed_through_synchronism() -> None:
    # a ring held at its blocking position by a slip the synchronizer cannot remove (a cone
    # against the motor's drag): the pulse turns the dog gear the other way, through zero
    core, history = _shift_into_a_butt(turn_rad=0.2, slip_rad_s=0.8)  # held at about 0.6
    tb = core.config.tooth_butt
    pulses = _pulses(history)
    assert pulses and pulses[0][0] == pytest.approx(-tb.torque_nm)  # against gear 2's sense
    last = history[-1]
    assert last.phase is P.IN_GEAR and last.current_gear is Gear.GEAR_2


def test_a_butt_with_less_slip_than_that_is_pulsed_in_the_target_sense_first() -> None:
    core, history = _shift_into_a_butt(turn_rad=0.2, slip_rad_s=0.1)
    pulses = _pulses(history)
    assert pulses and pulses[0][0] == pytest.approx(core.config.tooth_butt.torque_nm)
    assert history[-1].phase is P.IN_GEAR and history[-1].current_gear is Gear.GEAR_2
