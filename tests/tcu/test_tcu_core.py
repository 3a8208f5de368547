"""TcuCore in closed loop with a toy gearbox: shifts, fault paths, start-up, bad inputs."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import pytest
from tcu_toy_plant import ToyPlant, run, run_until

from tcu.config import SequencerConfig, SpeedSyncConfig, StrategyConfig, TcuConfig
from tcu.core import TcuCore
from tcu.sequencer import Event, Sequencer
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
FULL_SHIFT = [
    P.IN_GEAR,
    P.TORQUE_REDUCTION,
    P.DISENGAGE,
    P.SPEED_SYNC,
    P.ENGAGE,
    P.TORQUE_RESTORE,
    P.IN_GEAR,
]


def phases(history: list[TcuOutputs]) -> list[ShiftPhase]:
    sequence: list[ShiftPhase] = []
    for out in history:
        if not sequence or sequence[-1] is not out.phase:
            sequence.append(out.phase)
    return sequence


def started(config: TcuConfig | None = None, **plant: object) -> tuple[TcuCore, ToyPlant]:
    core = TcuCore(config)
    toy = ToyPlant(**plant)  # type: ignore[arg-type]
    run(core, toy, 0.05)
    assert core.phase is P.IN_GEAR
    return core, toy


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


def _without_step_check() -> TcuConfig:
    """The debounced checks alone: a teleported toy sleeve is also a position step."""
    return TcuConfig(sequencer=SequencerConfig(position_step_accel_max_m_s2=1e9))


def test_sleeve_popping_out_of_gear_goes_safe_neutral() -> None:
    core, toy = started(_without_step_check())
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


BAD_VALUES = [float("nan"), float("inf"), -float("inf"), 1e300]


@pytest.mark.parametrize("value", BAD_VALUES)
@pytest.mark.parametrize(
    "field",
    [
        "sleeve_position_m",
        "sleeve_velocity_m_s",
        "shift_force_actual_n",
        "motor_speed_rad_s",
        "motor_torque_nm",
        "output_shaft_speed_rad_s",
        "driver_torque_demand_nm",
    ],
)
def test_bad_values_never_raise_and_count_as_invalid(field: str, value: float) -> None:
    core, toy = started()
    toy.shift_request = ShiftRequest.GEAR_2
    run_until(core, toy, P.SPEED_SYNC)
    run(core, toy, 0.02)
    out = core.step(dataclasses.replace(toy.inputs(), **{field: value}), float("nan"))
    assert core.internal_error_count == 0
    for number in (out.shift_force_request_n, out.motor_torque_request_nm):
        assert math.isfinite(number)
    assert out.phase in (P.SAFE_NEUTRAL, P.SPEED_SYNC)  # vehicle data is not needed in sync
    assert not (field != "driver_torque_demand_nm" and out.phase is P.SPEED_SYNC)


def test_garbage_enums_and_dt_never_raise() -> None:
    core, toy = started()
    garbage = dataclasses.replace(
        toy.inputs(),
        actuator_state=99,  # type: ignore[arg-type]
        inverter_state=-1,  # type: ignore[arg-type]
        shift_request=5,  # type: ignore[arg-type]
    )
    for dt in (0.0, -1.0, float("inf"), 10.0):
        out = core.step(garbage, dt)
        assert math.isfinite(out.shift_force_request_n)
    assert core.internal_error_count == 0
    assert core.step(None, 0.001).motor_mode is MotorMode.OFF  # type: ignore[arg-type]
    assert core.internal_error_count == 1  # the last line of defence, counted


def test_actuator_state_values_are_read() -> None:
    core, toy = started()
    out = core.step(dataclasses.replace(toy.inputs(), actuator_state=ActuatorState.FAULT), 0.001)
    assert out.fault_code is FaultCode.ACTUATOR_REPORTED_FAULT and out.phase is P.IN_GEAR


def test_request_during_startup_is_held_until_in_gear() -> None:
    core = TcuCore()
    toy = ToyPlant(shift_request=ShiftRequest.GEAR_2)  # the VCU asks for gear 2 from the start
    waiting = dataclasses.replace(toy.inputs(), actuator_valid=False)
    for _ in range(30):
        assert core.step(waiting, 0.001).phase is P.INIT
    history = run(core, toy, 1.0)
    assert phases(history) == [P.IN_GEAR, *FULL_SHIFT[1:]]
    assert toy.engaged == 2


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
    core, toy = started(_without_step_check())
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
