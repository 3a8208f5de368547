"""TcuCore in closed loop with a toy gearbox: shifts, fault paths, start-up, bad inputs."""

from __future__ import annotations

import dataclasses
import math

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

from tcu.config import SpeedSyncConfig, StrategyConfig, TcuConfig
from tcu.core import TcuCore
from tcu.sequencer import Event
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


@pytest.mark.parametrize("mode", ["torque", "time-optimal", "speed"])
@pytest.mark.parametrize("strategy", ["constant", "pi-position", "dual-pi", "fuzzy-dual-pi"])
def test_upshift_and_downshift(strategy: str, mode: str) -> None:
    config = TcuConfig(
        strategy=StrategyConfig(engage=strategy), speed_sync=SpeedSyncConfig(mode=mode)
    )
    core, toy = started(config)
    toy.shift_request = ShiftRequest.GEAR_2
    up = run(core, toy, 1.0)
    assert phases(up) == FULL_SHIFT[1:]
    assert toy.engaged == 2 and up[-1].current_gear is Gear.GEAR_2
    assert up[-1].shift_count == 1 and up[-1].fault_code is FaultCode.NONE
    assert up[-1].motor_torque_request_nm == pytest.approx(toy.driver_demand_nm)
    sync = [o for o in up if o.phase is P.SPEED_SYNC]
    expected_mode = MotorMode.SPEED if mode == "speed" else MotorMode.TORQUE
    assert all(o.motor_mode is expected_mode for o in sync)
    assist_max_nm = config.speed_sync.engage_torque_max_nm
    engage = [o for o in up if o.phase is P.ENGAGE]
    assert all(o.motor_mode is not MotorMode.SPEED for o in engage)
    assert all(abs(o.motor_torque_request_nm) <= assist_max_nm for o in engage)
    toy.shift_request = ShiftRequest.GEAR_1
    down = run(core, toy, 1.0)
    assert phases(down) == FULL_SHIFT[1:]
    assert toy.engaged == 1 and down[-1].shift_count == 2
    assert core.guard.limited_count == 0
    assert core.internal_error_count == 0


def _engage_torques(config: TcuConfig) -> list[tuple[float, float, float]]:
    """(sleeve position towards gear 2, dw of gear 2, torque request) of each ENGAGE cycle
    of an upshift."""
    core, toy = started(config)
    toy.shift_request = ShiftRequest.GEAR_2
    seen = []
    for _ in range(1000):
        dw = toy.motor_speed_rad_s / toy.gear2_ratio - toy.output_speed_rad_s
        x = toy.x_m
        out = core.step(toy.inputs(), 0.001)
        if out.phase is P.ENGAGE:
            seen.append((x, dw, out.motor_torque_request_nm))
        toy.step(out, 0.001)
    assert toy.engaged == 2
    return seen


def test_in_engage_the_motor_takes_the_residual_away_once_the_sleeve_is_through_the_ring() -> None:
    config = TcuConfig()
    # into gear 2 from where the spring synchronizer's guide ring has opened, not before
    start_m = config.speed_sync.engage_assist_from_gear2_m
    assert start_m > config.geometry.first_contact_m
    seen = _engage_torques(config)
    assisted = [(x, dw, t) for x, dw, t in seen if t != 0.0]
    assert assisted, "no assist at all"
    assert all(x >= start_m for x, _, _ in assisted)
    assert all(t * dw < 0.0 for _, dw, t in assisted)  # towards synchronism, never away
    kp = config.speed_sync.engage_kp_nm_per_rad_s
    deadband = config.speed_sync.engage_deadband_rad_s
    # what it asks is kp·(dw beyond the deadband), dw one cycle older than the position
    assert any(
        t == pytest.approx(-kp * math.copysign(abs(dw) - deadband, dw), rel=0.2)
        for _, dw, t in assisted
    )
    assert all(abs(dw) > 0.5 * deadband for _, dw, _ in assisted)


def test_the_motor_stops_helping_where_the_speed_difference_is_about_to_cross_zero() -> None:
    # teeth that take the speed difference at once (dw from -4.8 to -2.6 rad/s in one cycle):
    # on a motor speed up to 5 ms old the help would push on past synchronism
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    for _ in range(1000):
        out = core.step(toy.inputs(), 0.001)
        toy.step(out, 0.001)
        if out.phase is P.ENGAGE and out.motor_torque_request_nm != 0.0:
            break
    else:
        pytest.fail("the motor never helped in ENGAGE")
    inputs = toy.inputs()

    def at(dw_rad_s: float) -> TcuInputs:
        motor_rad_s = (inputs.output_shaft_speed_rad_s + dw_rad_s) * toy.gear2_ratio
        return dataclasses.replace(inputs, motor_speed_rad_s=motor_rad_s, inverter_age_s=0.002)

    helped = [core.step(at(dw), 0.001).motor_torque_request_nm for dw in (-5.0, -4.8)]
    assert helped[-1] > 0.0  # towards synchronism while dw closes slowly
    assert core.step(at(-2.6), 0.001).motor_torque_request_nm == 0.0


def test_an_engage_assist_gain_of_zero_leaves_the_motor_off_in_engage() -> None:
    config = TcuConfig(speed_sync=SpeedSyncConfig(engage_kp_nm_per_rad_s=0.0))
    assert all(t == 0.0 for _, _, t in _engage_torques(config))


def test_engagement_starts_only_below_the_speed_threshold() -> None:
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    history: list[tuple[TcuInputs, TcuOutputs]] = []
    for _ in range(600):
        inputs = toy.inputs()
        out = core.step(inputs, 0.001)
        history.append((inputs, out))
        toy.step(out, 0.001)
    first_engage = next(i for i, (_, o) in enumerate(history) if o.phase is P.ENGAGE)
    inputs, _ = history[first_engage]
    sync = core.config.speed_sync
    dw = inputs.motor_speed_rad_s / 1.2 - inputs.output_shaft_speed_rad_s
    # at least the least residual and at most the target is left for the synchronizer, on the
    # upshift's (positive) side, for the debounce time before engaging
    hold = round(sync.hold_s / 0.001)
    for inputs, _ in history[first_engage - hold + 1 : first_engage + 1]:
        dw = inputs.motor_speed_rad_s / 1.2 - inputs.output_shaft_speed_rad_s
        assert sync.residual_min_rad_s <= dw <= sync.residual_rad_s + sync.tolerance_rad_s


def test_stuck_sleeve_aborts_to_the_old_gear() -> None:
    core, toy = started()
    toy.stuck = True
    toy.shift_request = ShiftRequest.GEAR_2
    history = run(core, toy, 1.0)
    assert phases(history) == [
        P.TORQUE_REDUCTION,
        P.DISENGAGE,
        P.ENGAGE,
        P.TORQUE_RESTORE,
        P.IN_GEAR,
    ]
    disengage = sum(1 for o in history if o.phase is P.DISENGAGE)
    assert disengage == round(core.config.sequencer.disengage_budget_s / 0.001)
    last = history[-1]
    assert last.current_gear is Gear.GEAR_1 and last.shift_count == 0
    assert last.fault_code is FaultCode.DISENGAGE_TIMEOUT  # latched
    assert last.motor_torque_request_nm == pytest.approx(toy.driver_demand_nm)


def test_blocked_engagement_retries_then_aborts_then_goes_safe_neutral() -> None:
    # the block stands for a synchronizer that never indexes, whatever dw: the EM's assist,
    # which would take dw away at the blocked sleeve, is off
    core, toy = started(TcuConfig(speed_sync=SpeedSyncConfig(engage_kp_nm_per_rad_s=0.0)))
    toy.block_always = True
    toy.shift_request = ShiftRequest.GEAR_2
    history = run(core, toy, 3.0)
    assert phases(history) == [
        P.TORQUE_REDUCTION,
        P.DISENGAGE,
        P.SPEED_SYNC,
        P.ENGAGE,  # first attempt, gear 2
        P.DISENGAGE,
        P.SPEED_SYNC,
        P.ENGAGE,  # retry, gear 2
        P.DISENGAGE,
        P.SPEED_SYNC,
        P.ENGAGE,  # abort: back to gear 1, blocked too
        P.SAFE_NEUTRAL,
    ]
    targets = [o.target_gear for o in history if o.phase is P.ENGAGE]
    assert targets[0] is Gear.GEAR_2 and targets[-1] is Gear.GEAR_1
    last = history[-1]
    assert last.fault_code is FaultCode.ENGAGE_TIMEOUT
    assert last.motor_mode is MotorMode.OFF and last.motor_torque_request_nm == 0.0
    assert last.shift_force_request_n == 0.0  # neutral reached and held


def test_failed_synchronisation_aborts_to_the_old_gear() -> None:
    core, toy = started()
    toy.motor_inertia_kg_m2 = 1e6  # the EM cannot change speed: synchronisation never succeeds
    toy.shift_request = ShiftRequest.GEAR_2
    entries_before = core.sequencer.phase_entries
    history = run(core, toy, 2.0)
    # SPEED_SYNC towards gear 2 times out and is re-entered towards gear 1 (a fresh budget)
    assert phases(history) == [
        P.TORQUE_REDUCTION,
        P.DISENGAGE,
        P.SPEED_SYNC,
        P.ENGAGE,
        P.TORQUE_RESTORE,
        P.IN_GEAR,
    ]
    assert core.sequencer.phase_entries - entries_before == 7
    sync = [o for o in history if o.phase is P.SPEED_SYNC]
    assert sync[0].target_gear is Gear.GEAR_2 and sync[-1].target_gear is Gear.GEAR_1
    assert sum(o.target_gear is Gear.GEAR_2 for o in sync) == 1000  # the whole 1 s budget
    last = history[-1]
    assert last.current_gear is Gear.GEAR_1 and last.fault_code is FaultCode.SYNC_TIMEOUT
    assert last.shift_count == 0


def test_actuator_input_lost_mid_shift_goes_safe_neutral_with_zero_torque() -> None:
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    run_until(core, toy, P.SPEED_SYNC)
    run(core, toy, 0.02)
    inputs = dataclasses.replace(toy.inputs(), actuator_valid=False)
    out = core.step(inputs, 0.001)
    assert out.phase is P.SAFE_NEUTRAL
    assert out.fault_code is FaultCode.ACTUATOR_RX_INVALID
    assert out.motor_mode is MotorMode.OFF and out.motor_torque_request_nm == 0.0
    assert out.shift_force_request_n == 0.0  # position unknown: no force


def test_startup_waits_for_valid_inputs_then_reads_the_gear() -> None:
    core = TcuCore()
    toy = ToyPlant()
    invalid = dataclasses.replace(toy.inputs(), speed_valid=False)
    for _ in range(20):
        out = core.step(invalid, 0.001)
        assert out.phase is P.INIT
        assert not out.shift_actuator_enable and out.shift_force_request_n == 0.0
        assert out.motor_mode is MotorMode.OFF
        assert out.fault_code is FaultCode.NONE
    out = core.step(toy.inputs(), 0.001)
    assert out.phase is P.IN_GEAR and out.current_gear is Gear.GEAR_1
    assert out.target_gear is Gear.GEAR_1


def test_a_restarted_tcu_waits_for_the_actuator_to_leave_the_safe_stop_its_silence_caused() -> None:
    # the TCU before this one went silent: the actuator reports SAFE_STOP until it accepts
    # this TCU's commands (which INIT sends, without enable)
    core = TcuCore()
    toy = ToyPlant()
    stopped = dataclasses.replace(toy.inputs(), actuator_state=ActuatorState.SAFE_STOP)
    for _ in range(30):
        out = core.step(stopped, 0.001)
        assert out.phase is P.INIT and out.fault_code is FaultCode.NONE
        assert not out.shift_actuator_enable
    ready = dataclasses.replace(toy.inputs(), actuator_state=ActuatorState.READY)
    out = core.step(ready, 0.001)
    assert out.phase is P.IN_GEAR and out.fault_code is FaultCode.NONE


def test_an_actuator_that_stays_in_safe_stop_after_start_up_is_a_reported_fault() -> None:
    core = TcuCore()
    toy = ToyPlant()
    stopped = dataclasses.replace(toy.inputs(), actuator_state=ActuatorState.SAFE_STOP)
    wait_s = core.config.sequencer.startup_safe_stop_s
    codes = [core.step(stopped, 0.001).fault_code for _ in range(round(wait_s / 0.001) + 5)]
    assert codes[0] is FaultCode.NONE
    assert codes[-1] is FaultCode.ACTUATOR_REPORTED_FAULT
    assert core.phase is not P.IN_GEAR


def test_safe_stop_once_in_gear_is_a_reported_fault_at_once() -> None:
    core, toy = started()
    stopped = dataclasses.replace(toy.inputs(), actuator_state=ActuatorState.SAFE_STOP)
    assert core.step(stopped, 0.001).fault_code is FaultCode.ACTUATOR_REPORTED_FAULT


def test_a_tcu_starting_beside_a_driving_motor_takes_its_torque_over_without_a_dip() -> None:
    # the motor already delivers the driver's demand when the TCU's inputs become valid
    core = TcuCore()
    toy = ToyPlant(motor_torque_nm=80.0, driver_demand_nm=80.0)
    history = run(core, toy, 0.1)
    assert history[0].phase is P.IN_GEAR
    torques = [out.motor_torque_request_nm for out in history]
    assert min(torques) > 75.0  # a start from zero dips to 0 and takes ~0.1 s back to 80
    assert toy.motor_torque_nm == pytest.approx(80.0, abs=5.0)


def test_a_tcu_starting_beside_an_idle_motor_brings_the_torque_up_along_its_curve() -> None:
    core = TcuCore()
    toy = ToyPlant(motor_torque_nm=0.0, driver_demand_nm=80.0)
    history = run(core, toy, 0.01)
    assert history[0].motor_torque_request_nm < 1.0
    assert 0.0 < history[-1].motor_torque_request_nm < 40.0


def test_startup_in_neutral_then_a_request_engages_from_neutral() -> None:
    core = TcuCore()
    toy = ToyPlant(x_m=0.0, engaged=0, motor_speed_rad_s=40.0)
    history = run(core, toy, 0.05)
    assert history[-1].phase is P.SAFE_NEUTRAL and history[-1].fault_code is FaultCode.NONE
    core.request_shift(2)
    history = run(core, toy, 1.0)
    assert phases(history) == [P.SPEED_SYNC, P.ENGAGE, P.TORQUE_RESTORE, P.IN_GEAR]
    assert toy.engaged == 2 and history[-1].shift_count == 1


def test_manual_request_and_requests_for_the_current_gear() -> None:
    core, toy = started()
    core.request_shift(ShiftRequest.GEAR_1)  # already in gear 1: ignored silently
    history = run(core, toy, 0.05)
    assert phases(history) == [P.IN_GEAR]
    assert history[-1].fault_code is FaultCode.NONE
    core.request_shift(Gear.GEAR_2)
    history = run(core, toy, 1.0)
    assert phases(history) == FULL_SHIFT[1:]
    core.request_shift(7)  # not a gear: ignored
    assert phases(run(core, toy, 0.05)) == [P.IN_GEAR]


def test_a_gear_requested_during_a_shift_is_shifted_to_once_that_shift_ends_in_gear() -> None:
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    run_until(core, toy, P.DISENGAGE)
    toy.shift_request = ShiftRequest.GEAR_1  # the vehicle changes its mind mid-shift
    out = core.step(toy.inputs(), 0.001)
    assert out.phase is P.DISENGAGE and out.fault_code is FaultCode.NONE  # not refused
    history = run(core, toy, 2.0)
    assert phases(history) == [P.DISENGAGE, *FULL_SHIFT[3:], *FULL_SHIFT[1:]]
    assert toy.engaged == 1 and history[-1].shift_count == 2
    assert history[-1].fault_code is FaultCode.NONE


def test_asking_again_for_the_gear_being_shifted_to_withdraws_a_deferred_request() -> None:
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    run_until(core, toy, P.DISENGAGE)
    toy.shift_request = ShiftRequest.GEAR_1
    run(core, toy, 0.01)
    toy.shift_request = ShiftRequest.GEAR_2
    history = run(core, toy, 2.0)
    assert history[-1].phase is P.IN_GEAR and toy.engaged == 2
    assert history[-1].shift_count == 1


def test_a_deferred_request_ends_with_a_shift_that_ends_out_of_gear() -> None:
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    run(core, toy, 0.06)
    core.request_shift(1)
    core.step(toy.inputs(), 0.001)
    assert core.sequencer.deferred_request is ShiftRequest.GEAR_1
    core.sequencer.apply(Event.PLAUSIBILITY_FAILED, FaultCode.POSITION_IMPLAUSIBLE)
    assert core.phase is P.SAFE_NEUTRAL
    assert core.sequencer.deferred_request is ShiftRequest.NONE


def test_request_with_an_invalid_input_is_rejected() -> None:
    core, toy = started()
    core.request_shift(2)
    out = core.step(dataclasses.replace(toy.inputs(), speed_valid=False), 0.001)
    assert out.phase is P.IN_GEAR
    assert out.fault_code is FaultCode.SPEED_RX_INVALID  # latched, hides SHIFT_REJECTED
    assert core.sequencer.pending_request is ShiftRequest.NONE
    assert phases(run(core, toy, 0.2)) == [P.IN_GEAR]


def test_sleeve_popping_out_of_gear_goes_safe_neutral() -> None:
    core, toy = started(without_position_step_check())
    toy.x_m = -0.004
    history = run(core, toy, 0.1)
    assert P.SAFE_NEUTRAL in phases(history)
    assert history[-1].fault_code is FaultCode.POSITION_IMPLAUSIBLE
    # the cycle that completes the debounce time already reacts
    debounce = sum(1 for o in history if o.phase is P.IN_GEAR)
    assert debounce == round(core.config.sequencer.plausibility_debounce_s / 0.001) - 1


def test_speeds_not_matching_the_ratio_go_safe_neutral() -> None:
    core, toy = started()
    bad = dataclasses.replace(toy.inputs(), output_shaft_speed_rad_s=10.0)
    outs = [core.step(bad, 0.001) for _ in range(30)]
    assert outs[-1].phase is P.SAFE_NEUTRAL
    # the first code latched (the static inputs then also show a push that has no effect)
    assert next(o.fault_code for o in outs if o.fault_code is not FaultCode.NONE) is (
        FaultCode.SPEED_IMPLAUSIBLE
    )


def test_inverter_fault_in_gear_latches_and_blocks_shifts() -> None:
    core, toy = started()
    faulted = dataclasses.replace(toy.inputs(), inverter_state=InverterState.FAULT)
    core.request_shift(2)
    out = core.step(faulted, 0.001)
    assert out.phase is P.IN_GEAR and out.fault_code is FaultCode.INVERTER_REPORTED_FAULT
    assert core.sequencer.pending_request is ShiftRequest.NONE


def test_safe_neutral_timeout_latches_the_fault_and_clear_restarts() -> None:
    core, toy = started()
    toy.stuck = True
    toy.x_m = -0.004  # implausible and stuck
    history = run(core, toy, 1.0)
    assert history[-1].phase is P.FAULT_LATCHED
    assert history[-1].fault_code is FaultCode.DISENGAGE_TIMEOUT
    assert not history[-1].shift_actuator_enable and history[-1].motor_mode is MotorMode.OFF
    toy.stuck = False
    toy.x_m = -0.010
    core.clear_faults()
    history = run(core, toy, 0.05)
    assert history[-1].phase is P.IN_GEAR and history[-1].fault_code is FaultCode.NONE


def test_a_testers_clear_in_gear_releases_the_latched_code() -> None:
    core, toy = started()
    faulted = dataclasses.replace(toy.inputs(), inverter_state=InverterState.FAULT)
    assert core.step(faulted, 0.001).fault_code is FaultCode.INVERTER_REPORTED_FAULT
    assert core.clear_faults_when_idle()
    assert core.step(toy.inputs(), 0.001).fault_code is FaultCode.NONE
    core.request_shift(2)  # shifts are allowed again
    assert P.TORQUE_REDUCTION in phases(run(core, toy, 0.05))


def test_a_testers_clear_during_a_shift_is_refused() -> None:
    core, toy = started()
    core.request_shift(2)
    assert run_until(core, toy, P.SPEED_SYNC, 2.0)[-1].phase is P.SPEED_SYNC
    core.sequencer.latched_fault = FaultCode.VEHICLE_RX_INVALID  # a code latched mid-shift
    assert not core.clear_faults_when_idle()
    assert core.sequencer.latched_fault is FaultCode.VEHICLE_RX_INVALID


def test_a_testers_clear_of_a_latched_fault_restarts_from_init() -> None:
    core, toy = started()
    toy.stuck = True
    toy.x_m = -0.004
    assert run(core, toy, 1.0)[-1].phase is P.FAULT_LATCHED
    toy.stuck = False
    toy.x_m = -0.010
    assert core.clear_faults_when_idle()
    history = run(core, toy, 0.05)
    assert history[-1].phase is P.IN_GEAR and history[-1].fault_code is FaultCode.NONE


def test_request_during_startup_is_held_until_in_gear() -> None:
    core = TcuCore()
    toy = ToyPlant(shift_request=ShiftRequest.GEAR_2)  # the VCU asks for gear 2 from the start
    waiting = dataclasses.replace(toy.inputs(), actuator_valid=False)
    for _ in range(30):
        assert core.step(waiting, 0.001).phase is P.INIT
    history = run(core, toy, 1.0)
    assert phases(history) == [P.IN_GEAR, *FULL_SHIFT[1:]]
    assert toy.engaged == 2
