"""TcuCore in closed loop with a toy gearbox: how it judges the actuator's readings (a position
frozen under force, more force than commanded, a step the velocity does not explain, a dead
stop, a reading too old) and what it does without a trusted position."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import pytest
from tcu_toy_plant import (
    FULL_SHIFT,
    ToyPlant,
    phases,
    run,
    run_until,
    started,
    without_position_step_check,
)

from tcu.config import StrategyConfig, TcuConfig
from tcu.core import TcuCore
from tcu.sequencer import Sequencer
from tcu.types import (
    FaultCode,
    Gear,
    MotorMode,
    ShiftPhase,
    ShiftRequest,
    TcuInputs,
    TcuOutputs,
)

P = ShiftPhase


def _run_reporting_force(
    core: TcuCore, toy: ToyPlant, seconds: float, frozen_m: float | None, age_s: float = 0.0
) -> list[TcuOutputs]:
    """Closed loop in which SAC_Status reports the commanded force through the actuator's
    3 ms lag, and (with ``frozen_m``) a position reading frozen at that value, ``age_s`` old."""
    history: list[TcuOutputs] = []
    force_n = 0.0
    for _ in range(round(seconds / 0.001)):
        inputs = dataclasses.replace(toy.inputs(), shift_force_actual_n=force_n)
        if frozen_m is not None:
            inputs = dataclasses.replace(
                inputs, sleeve_position_m=frozen_m, sleeve_velocity_m_s=0.0, actuator_age_s=age_s
            )
        out = core.step(inputs, 0.001)
        commanded_n = out.shift_force_request_n if out.shift_actuator_enable else 0.0
        force_n += (commanded_n - force_n) * (1.0 - math.exp(-0.001 / 0.003))
        history.append(out)
        toy.step(out, 0.001)
    return history


def test_a_position_frozen_under_force_in_disengage_is_implausible_within_its_time() -> None:
    core, toy = started()
    seq = core.config.sequencer
    toy.shift_request = ShiftRequest.GEAR_2
    history = _run_reporting_force(core, toy, 0.6, frozen_m=toy.x_m)
    pushing = next(
        i
        for i, o in enumerate(history)
        if o.phase is P.DISENGAGE
        and abs(o.shift_force_request_n) >= seq.frozen_position_force_min_n
    )
    detected = next(
        i for i, o in enumerate(history) if o.fault_code is FaultCode.POSITION_IMPLAUSIBLE
    )
    # the reported force (3 ms lag) adds up to the end-stop impulse at 200 N on average
    assert detected - pushing <= round(seq.frozen_position_impulse_end_stop_n_s / 0.2) + 1
    after = history[detected:]
    assert all(o.phase in (P.SAFE_NEUTRAL, P.FAULT_LATCHED) for o in after)
    # no closed-loop force on the distrusted reading, motor off
    assert all(o.shift_force_request_n == 0.0 for o in after[1:])
    assert all(o.motor_mode is MotorMode.OFF for o in after)


def _run_freezing_during_disengage(
    core: TcuCore, toy: ToyPlant, freeze_when: Callable[[ToyPlant], bool], seconds: float = 0.3
) -> tuple[list[TcuOutputs], int, float]:
    """As ``_run_reporting_force``, with the position reading frozen (velocity 0) from the
    first DISENGAGE cycle in which ``freeze_when(toy)`` holds; returns the outputs, that
    cycle's index and the frozen reading (m)."""
    history: list[TcuOutputs] = []
    force_n = 0.0
    frozen_m: float | None = None
    frozen_at = 0
    for i in range(round(seconds / 0.001)):
        inputs = dataclasses.replace(toy.inputs(), shift_force_actual_n=force_n)
        if frozen_m is None and core.phase is P.DISENGAGE and freeze_when(toy):
            frozen_m, frozen_at = toy.x_m, i
        if frozen_m is not None:
            inputs = dataclasses.replace(
                inputs, sleeve_position_m=frozen_m, sleeve_velocity_m_s=0.0
            )
        out = core.step(inputs, 0.001)
        commanded_n = out.shift_force_request_n if out.shift_actuator_enable else 0.0
        force_n += (commanded_n - force_n) * (1.0 - math.exp(-0.001 / 0.003))
        history.append(out)
        toy.step(out, 0.001)
    assert frozen_m is not None, "the reading was never frozen"
    return history, frozen_at, frozen_m


def _detection_delay(history: list[TcuOutputs], frozen_at: int) -> int:
    return (
        next(i for i, o in enumerate(history) if o.fault_code is FaultCode.POSITION_IMPLAUSIBLE)
        - frozen_at
    )


def test_a_reading_frozen_just_outside_the_neutral_window_is_implausible_at_once() -> None:
    # there the disengagement's loop pushes only about 20 N towards neutral: still enough to
    # move a free sleeve, so a reading that stands still under it is frozen
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    window_m = core.config.geometry.neutral_window_m
    history, frozen_at, _ = _run_freezing_during_disengage(
        core, toy, lambda t: abs(t.x_m) < 1.2 * window_m
    )
    frozen_force_n = abs(history[frozen_at + 1].shift_force_request_n)
    assert core.config.sequencer.frozen_position_free_force_min_n <= frozen_force_n < 30.0
    # the force reverses behind the actuator's lag, then the free impulse at that force
    free_n_s = core.config.sequencer.frozen_position_impulse_free_n_s
    assert _detection_delay(history, frozen_at) <= 5 + math.ceil(free_n_s / frozen_force_n / 0.001)
    assert history[-1].phase in (P.SAFE_NEUTRAL, P.FAULT_LATCHED)


def test_a_reading_frozen_beyond_first_contact_after_the_sleeve_broke_away_counts_as_free() -> None:
    # leaving gear 1 the sleeve has been measured moving towards neutral: where the reading
    # freezes, beyond first contact but short of the ring teeth, nothing on its way out holds it
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    g = core.config.geometry
    seq = core.config.sequencer
    history, frozen_at, frozen_m = _run_freezing_during_disengage(
        core, toy, lambda t: abs(t.x_m) < 2.0 * g.first_contact_m
    )
    assert abs(frozen_m) > g.first_contact_m
    pushing_n = abs(history[frozen_at + 1].shift_force_request_n)
    # the end-stop impulse would take longer than the reading takes to get there
    assert seq.frozen_position_impulse_end_stop_n_s / pushing_n > 0.02
    assert _detection_delay(history, frozen_at) <= 5 + math.ceil(
        seq.frozen_position_impulse_free_n_s / pushing_n / 0.001
    )


def test_held_position_values_without_new_frames_are_not_taken_for_a_frozen_sensor() -> None:
    # the same frozen reading, but no new SAC_Status frame arrives (age 5 ms): lost frames are
    # left to the RX timeout, not counted as evidence of a frozen sensor
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    history = _run_reporting_force(core, toy, 0.6, frozen_m=toy.x_m, age_s=0.005)
    assert all(o.fault_code is not FaultCode.POSITION_IMPLAUSIBLE for o in history)
    assert history[-1].fault_code is FaultCode.DISENGAGE_TIMEOUT


@pytest.mark.parametrize("strategy", ["constant", "pi-position", "dual-pi", "fuzzy-dual-pi"])
def test_a_moving_sleeve_under_force_is_not_taken_for_a_frozen_sensor(strategy: str) -> None:
    core, toy = started(TcuConfig(strategy=StrategyConfig(engage=strategy)))
    toy.shift_request = ShiftRequest.GEAR_2
    up = _run_reporting_force(core, toy, 1.0, frozen_m=None)
    assert phases(up) == FULL_SHIFT[1:]
    assert all(o.fault_code is not FaultCode.POSITION_IMPLAUSIBLE for o in up)


def test_more_force_reported_than_commanded_is_implausible_and_stops_the_loop() -> None:
    # frames replaying an older push: the actuator reports 250 N while the TCU commands
    # nothing (in gear) or its own small loop force
    core, toy = started()
    seq = core.config.sequencer
    history = []
    for _ in range(20):
        inputs = dataclasses.replace(toy.inputs(), shift_force_actual_n=250.0)
        out = core.step(inputs, 0.001)
        history.append(out)
        toy.step(out, 0.001)
    detected = next(
        i for i, o in enumerate(history) if o.fault_code is FaultCode.POSITION_IMPLAUSIBLE
    )
    assert detected + 1 <= round(seq.force_excess_time_s / 0.001) + 1
    assert core.sequencer.position_distrusted
    assert history[-1].phase in (P.SAFE_NEUTRAL, P.FAULT_LATCHED)
    assert all(o.shift_force_request_n == 0.0 for o in history[detected:])


def test_less_force_reported_than_commanded_is_left_to_the_phase_timeout() -> None:
    # a jammed actuator (reports 0 N, the sleeve stays put) is not a stale frame
    core, toy = started()
    toy.stuck = True
    toy.shift_request = ShiftRequest.GEAR_2
    history = run(core, toy, 0.5)  # the toy reports 0 N
    assert any(abs(o.shift_force_request_n) > 100.0 for o in history)
    assert all(o.fault_code is not FaultCode.POSITION_IMPLAUSIBLE for o in history)
    assert history[-1].fault_code is FaultCode.DISENGAGE_TIMEOUT


def test_no_closed_loop_force_until_the_actuator_frames_have_been_back_for_the_hold() -> None:
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    while core.sequencer.phase is not P.SPEED_SYNC:
        run(core, toy, 0.001)
        assert toy.time_s < 2.0, "the shift never reached SPEED_SYNC"
    toy.x_m = 0.00075  # drifted just out of the neutral window: SAFE_NEUTRAL pushes it back
    # SAC_Status lost for 15 ms (RX invalid), then back
    lost = [core.step(dataclasses.replace(toy.inputs(), actuator_valid=False), 0.001)]
    for _ in range(14):
        lost.append(core.step(dataclasses.replace(toy.inputs(), actuator_valid=False), 0.001))
    assert lost[-1].phase is P.SAFE_NEUTRAL
    back = run(core, toy, 0.05)
    hold = round(core.config.sequencer.actuator_resume_hold_s / 0.001)
    assert all(o.shift_force_request_n == 0.0 for o in back[: hold - 1])
    assert any(o.shift_force_request_n != 0.0 for o in back[hold:])


def test_current_gear_in_gear_is_the_engaged_gear_not_each_noisy_reading() -> None:
    core, toy = started(without_position_step_check())
    # 5 ms of readings short of the engaged threshold (below the plausibility debounce)
    for _ in range(5):
        inputs = dataclasses.replace(toy.inputs(), sleeve_position_m=-0.009)
        out = core.step(inputs, 0.001)
        assert out.phase is P.IN_GEAR and out.current_gear is Gear.GEAR_1
    # held there beyond the debounce: the sequencer no longer believes it (SAFE_NEUTRAL)
    for _ in range(30):
        out = core.step(dataclasses.replace(toy.inputs(), sleeve_position_m=-0.009), 0.001)
    assert out.phase is P.SAFE_NEUTRAL and out.current_gear is not Gear.GEAR_1


@pytest.mark.parametrize("step_m", [0.0006, -0.0006, 0.003])
def test_a_position_step_the_velocity_does_not_explain_is_implausible_at_once(
    step_m: float,
) -> None:
    # in gear at rest: an offset appearing in the reading (0.6 mm is below every window)
    core, toy = started()
    base = toy.inputs()
    out = core.step(dataclasses.replace(base, sleeve_position_m=base.sleeve_position_m), 0.001)
    out = core.step(
        dataclasses.replace(base, sleeve_position_m=base.sleeve_position_m + step_m), 0.001
    )
    assert out.fault_code is FaultCode.POSITION_IMPLAUSIBLE and out.phase is P.SAFE_NEUTRAL
    assert core.sequencer.position_distrusted and out.shift_force_request_n == 0.0


def test_a_position_step_the_velocity_explains_is_not_implausible() -> None:
    # 0.7 mm in one cycle at 0.7 m/s (a sleeve in flight), then an end-stop impact from
    # 0.7 m/s to rest within the cycle (4 ms: shorter than the debounced in-gear checks)
    core, toy = started()
    base = toy.inputs()
    for x_m, v_m_s in ((-0.0097, 0.7), (-0.0090, 0.7), (-0.0087, 0.0), (-0.0087, 0.0)):
        out = core.step(
            dataclasses.replace(base, sleeve_position_m=x_m, sleeve_velocity_m_s=v_m_s), 0.001
        )
    assert out.fault_code is FaultCode.NONE and not core.sequencer.position_distrusted


def test_no_closed_loop_force_on_a_position_older_than_its_age_limit() -> None:
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    run_until(core, toy, P.DISENGAGE)  # torque reduced: pushing out of gear 1
    run(core, toy, 0.002)
    max_age_s = core.config.sequencer.position_max_age_s
    fresh = core.step(dataclasses.replace(toy.inputs(), actuator_age_s=max_age_s), 0.001)
    assert fresh.phase is P.DISENGAGE and fresh.shift_force_request_n != 0.0
    old = core.step(dataclasses.replace(toy.inputs(), actuator_age_s=max_age_s + 0.001), 0.001)
    assert old.phase is P.DISENGAGE and old.shift_force_request_n == 0.0


@pytest.mark.parametrize(
    ("travelled_m", "dead_stop"),
    [
        (0.00050, True),  # a full frame at 0.5 m/s, then at rest: a frozen sensor
        (0.00040, True),
        (0.00025, False),  # constant deceleration to rest over the frame
        (0.00012, False),  # stopped early in the frame by teeth
        (-0.00050, False),  # the other way: not a stop of this motion
    ],
)
def test_a_reading_that_comes_to_rest_without_slowing_down_is_a_dead_stop(
    travelled_m: float, dead_stop: bool
) -> None:
    checks = core_sequencer().actuator_checks
    x0_m, v0_m_s = -0.0065, 0.5  # leaving gear 1 towards neutral
    checks._frozen_last_reading = (x0_m, v0_m_s)
    checks._frozen_since_reading_s = 0.001
    assert checks.stopped_without_slowing(x0_m + travelled_m) is dead_stop


def test_a_slow_sleeve_coming_to_rest_is_never_a_dead_stop() -> None:
    checks = core_sequencer().actuator_checks
    v0_m_s = 0.9 * checks.config.sequencer.frozen_position_dead_stop_speed_m_s
    checks._frozen_last_reading = (-0.0065, v0_m_s)
    checks._frozen_since_reading_s = 0.001
    assert not checks.stopped_without_slowing(-0.0065 + v0_m_s * 0.001)


def core_sequencer() -> Sequencer:
    return TcuCore().sequencer


@pytest.mark.parametrize(
    ("x0_m", "x1_m", "implausible"),
    [
        (0.00133, -0.00127, False),  # between the rings: off gear 2's ring and gear 1's in a frame
        (0.00533, 0.00273, True),  # the same step beyond them: the velocities do not explain it
        (0.00133, -0.00600, True),  # further than 3 m/s carries the sleeve in the frame
    ],
)
def test_a_sleeve_rattling_between_the_rings_may_reverse_within_a_frame(
    x0_m: float, x1_m: float, implausible: bool
) -> None:
    core = TcuCore()
    checks = core.sequencer.actuator_checks
    base = ToyPlant().inputs()
    first = dataclasses.replace(base, sleeve_position_m=x0_m, sleeve_velocity_m_s=2.8)
    second = dataclasses.replace(base, sleeve_position_m=x1_m, sleeve_velocity_m_s=3.0)

    def step_implausible(inputs: TcuInputs) -> bool:
        return checks.position_step_implausible(
            P.DISENGAGE, False, inputs, core.validity(inputs), 0.001
        )

    assert not step_implausible(first)
    assert step_implausible(second) is implausible
