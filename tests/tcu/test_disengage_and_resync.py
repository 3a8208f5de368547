"""Leaving the old gear: neutral only once the sleeve has settled, its braking, and a lost
speed difference in ENGAGE."""

from __future__ import annotations

import dataclasses

from tcu_toy_plant import ToyPlant, run

from tcu.config import DualPiConfig, SequencerConfig, StrategyConfig, TcuConfig
from tcu.control.strategies import DualPiForce
from tcu.core import TcuCore
from tcu.types import FaultCode, Gear, ShiftPhase, ShiftRequest, TcuInputs

P = ShiftPhase


def _upshift_until(phase: ShiftPhase) -> tuple[TcuCore, ToyPlant]:
    # the injected readings below jump: no position-step check
    core = TcuCore(TcuConfig(sequencer=SequencerConfig(position_step_accel_max_m_s2=1e9)))
    toy = ToyPlant()
    run(core, toy, 0.05)
    toy.shift_request = ShiftRequest.GEAR_2
    while core.sequencer.phase is not phase:
        run(core, toy, 0.001)
        assert toy.time_s < 2.0, f"the shift never reached {phase.name}"
    return core, toy


def test_a_sleeve_crossing_neutral_fast_is_not_neutral_until_it_has_settled() -> None:
    core, toy = _upshift_until(P.DISENGAGE)
    settle_m_s = core.config.sequencer.neutral_settle_velocity_m_s
    window_m = core.config.geometry.neutral_window_m
    # out of gear 1 across the whole neutral window at 0.1 m/s
    velocity_m_s = 0.1
    position_m = -window_m
    while position_m <= window_m:
        crossing = dataclasses.replace(
            toy.inputs(),
            sleeve_position_m=position_m,
            sleeve_velocity_m_s=velocity_m_s,
            shift_force_actual_n=0.0,
        )
        out = core.step(crossing, 0.001)
        assert out.phase is P.DISENGAGE
        position_m += velocity_m_s * 0.001
    # the loop brakes the crossing sleeve (towards gear 1, the side it comes from)
    assert out.shift_force_request_n < 0.0
    settled = dataclasses.replace(
        toy.inputs(),
        sleeve_position_m=0.0,
        sleeve_velocity_m_s=0.5 * settle_m_s,
        shift_force_actual_n=0.0,
    )
    hold_ticks = round(core.config.sequencer.neutral_hold_s / 0.001)
    phases = [core.step(settled, 0.001).phase for _ in range(hold_ticks)]
    assert phases[-1] is P.SPEED_SYNC


def test_a_sleeve_turned_round_inside_the_window_is_not_neutral_at_its_reversal() -> None:
    core, toy = _upshift_until(P.DISENGAGE)
    hold_ticks = round(core.config.sequencer.neutral_hold_s / 0.001)
    # braked inside the window: at rest for one tick, then moving back out at 0.1 m/s (at rest
    # with no force on it: a pushed free sleeve does not stand still)
    at_rest = dataclasses.replace(
        toy.inputs(), sleeve_position_m=-0.0004, sleeve_velocity_m_s=0.0, shift_force_actual_n=0.0
    )
    assert core.step(at_rest, 0.001).phase is P.DISENGAGE
    back = dataclasses.replace(at_rest, sleeve_velocity_m_s=-0.1)
    assert core.step(back, 0.001).phase is P.DISENGAGE
    # at rest for the hold: neutral
    phases = [core.step(at_rest, 0.001).phase for _ in range(hold_ticks)]
    assert phases[:-1] == [P.DISENGAGE] * (hold_ticks - 1) and phases[-1] is P.SPEED_SYNC


def _engaging_at(core: TcuCore, toy: ToyPlant, limits: float) -> TcuInputs:
    """The sleeve at rest 2 mm into the upshift's stroke, the motor ``limits`` times the
    guard's engagement limit away from synchronism (0: synchronous)."""
    limit = core.config.guard.engage_speed_difference_max_rad_s
    base = toy.inputs()
    return dataclasses.replace(
        base,
        sleeve_position_m=0.002,
        sleeve_velocity_m_s=0.0,
        shift_force_actual_n=0.0,
        motor_speed_rad_s=(base.output_shaft_speed_rad_s + limits * limit)
        * core.config.geometry.gear2_ratio,
    )


def test_a_lost_speed_difference_in_engage_retries_at_once_without_a_fault() -> None:
    core, toy = _upshift_until(P.ENGAGE)
    retries = core.sequencer.retries_left
    lost = _engaging_at(core, toy, 3.0)
    for _ in range(round(core.config.sequencer.sync_lost_s / 0.001) - 1):
        out = core.step(lost, 0.001)
        assert out.phase is P.ENGAGE and out.shift_force_request_n == 0.0  # guard withholds
    out = core.step(lost, 0.001)
    assert out.phase is P.DISENGAGE
    # nothing latched (GUARD_LIMITED, shown a moment, is the guard withholding the push)
    assert core.sequencer.latched_fault is FaultCode.NONE
    assert out.fault_code in (FaultCode.NONE, FaultCode.GUARD_LIMITED)
    assert core.sequencer.retries_left == retries - 1
    assert core.sequencer.target_gear is Gear.GEAR_2


def test_a_lost_speed_difference_without_a_retry_left_gives_up_the_gear_with_a_code() -> None:
    core, toy = _upshift_until(P.ENGAGE)
    core.sequencer.retries_left = 0
    lost = _engaging_at(core, toy, 3.0)
    for _ in range(round(core.config.sequencer.sync_lost_s / 0.001)):
        out = core.step(lost, 0.001)
    assert out.phase is P.DISENGAGE
    assert core.sequencer.target_gear is Gear.GEAR_1  # back to the old gear
    assert core.sequencer.latched_fault is FaultCode.ENGAGE_TIMEOUT


def test_a_speed_difference_back_within_the_limit_keeps_the_engagement_going() -> None:
    core, toy = _upshift_until(P.ENGAGE)
    ringing = _engaging_at(core, toy, 2.0)
    back = _engaging_at(core, toy, 0.0)
    # beyond the limit for less than sync_lost_s, then back: a ringing shaft, not a lost sync
    for inputs in (ringing, back, ringing):
        for _ in range(round(core.config.sequencer.sync_lost_s / 0.001) - 2):
            assert core.step(inputs, 0.001).phase is P.ENGAGE


def test_the_disengagement_has_its_own_dual_loop_gains() -> None:
    config = TcuConfig(strategy=StrategyConfig(dual_pi=DualPiConfig(inner_kp_n_per_m_s=1500.0)))
    core = TcuCore(config)
    engage = TcuCore(
        dataclasses.replace(config, strategy=dataclasses.replace(config.strategy, engage="dual-pi"))
    ).engage_strategy
    disengage = core.disengage_strategy
    assert isinstance(disengage, DualPiForce) and isinstance(engage, DualPiForce)
    assert engage.inner.kp == 1500.0
    assert disengage.inner.kp == config.strategy.disengage_dual_pi.inner_kp_n_per_m_s == 600.0
