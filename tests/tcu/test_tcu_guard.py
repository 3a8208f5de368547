"""Output guard rules, tested directly (independent of the sequencer)."""

from __future__ import annotations

import math

import pytest

from tcu.config import TcuConfig
from tcu.safety import OutputGuard
from tcu.safety.guard import Command, Measured
from tcu.types import MotorMode, ShiftPhase

P = ShiftPhase
SYNCED = (60.0, 50.0)  # motor, output shaft rad/s: dw(gear 2) = 0, dw(gear 1) = -25
UNSYNCED = (120.0, 50.0)  # dw(gear 2) = 50 rad/s, dw(gear 1) = 0


def check(
    guard: OutputGuard,
    phase=P.ENGAGE,
    x=0.0,
    speeds=SYNCED,
    speeds_valid=True,
    velocity_m_s=0.0,
    dt_s=0.001,
    motor_speed_age_s=0.0,
    **cmd,
):
    command = {
        "enable": True,
        "force_n": 0.0,
        "mode": MotorMode.OFF,
        "torque_nm": 0.0,
        "speed_rad_s": 0.0,
    } | cmd
    measured = Measured(
        x, True, speeds[0], speeds[1], speeds_valid, velocity_m_s, motor_speed_age_s
    )
    return guard.check(phase, measured, Command(**command), dt_s)


def test_engagement_force_needs_a_small_speed_difference() -> None:
    guard = OutputGuard(TcuConfig())
    assert check(guard, force_n=200.0).shift_force_request_n == 200.0
    blocked = check(guard, force_n=200.0, speeds=UNSYNCED)
    assert blocked.shift_force_request_n == 0.0 and blocked.limited
    assert check(guard, force_n=200.0, speeds_valid=False).shift_force_request_n == 0.0
    assert check(guard, force_n=200.0, speeds=(math.nan, 50.0)).shift_force_request_n == 0.0
    # towards gear 1 with gear 1 synchronised is fine
    assert check(guard, force_n=-200.0, speeds=UNSYNCED).shift_force_request_n == -200.0
    assert guard.limited_count == 3


def test_a_motor_speed_held_from_lost_frames_leaves_the_speed_difference_unknown() -> None:
    guard = OutputGuard(TcuConfig())
    age_max_s = TcuConfig().guard.motor_speed_age_max_s
    # INV_Status every 5 ms, one frame lost: the synchronised reading still counts
    fresh = check(guard, force_n=200.0, motor_speed_age_s=age_max_s)
    assert fresh.shift_force_request_n == 200.0 and not fresh.limited
    # more lost: the motor may have left the held value (a tooth-butt pulse turns it)
    for age_s in (age_max_s + 0.001, 0.05, math.inf, math.nan):
        stale = check(guard, force_n=200.0, motor_speed_age_s=age_s)
        assert stale.shift_force_request_n == 0.0 and stale.limited
    # leaving a gear or already engaged needs no speed difference
    leaving = check(guard, phase=P.DISENGAGE, x=-0.006, force_n=300.0, motor_speed_age_s=0.05)
    assert leaving.shift_force_request_n == 300.0


def test_force_allowed_when_disengaging_or_already_engaged() -> None:
    guard = OutputGuard(TcuConfig())
    # leaving gear 1 towards neutral pushes in the gear-2 direction: allowed before neutral
    leaving = check(guard, phase=P.DISENGAGE, x=-0.006, force_n=300.0, speeds=UNSYNCED)
    assert leaving.shift_force_request_n == 300.0
    # in gear 2 already: holding / pushing to full depth is allowed
    assert check(guard, x=0.0098, force_n=150.0, speeds=UNSYNCED).shift_force_request_n == 150.0
    assert guard.limited_count == 0


def test_force_limits_enable_and_phase() -> None:
    guard = OutputGuard(TcuConfig())
    assert check(guard, force_n=1000.0).shift_force_request_n == 300.0
    assert check(guard, force_n=math.nan).shift_force_request_n == 0.0
    assert check(guard, enable=False, force_n=100.0).shift_force_request_n == 0.0
    out = check(guard, phase=P.FAULT_LATCHED, force_n=100.0)
    assert not out.shift_actuator_enable and out.shift_force_request_n == 0.0
    assert not check(guard, phase=P.INIT).shift_actuator_enable


@pytest.mark.parametrize(
    ("phase", "limit"),
    [
        (P.INIT, 0.0),
        (P.IN_GEAR, 250.0),
        (P.TORQUE_REDUCTION, 250.0),
        (P.DISENGAGE, 0.0),
        (P.SPEED_SYNC, TcuConfig().speed_sync.torque_limit_nm),
        # the tooth-butt pulse: no shift force, sleeve not engaged
        (P.ENGAGE, TcuConfig().tooth_butt.torque_nm),
        (P.TORQUE_RESTORE, 250.0),
        (P.SAFE_NEUTRAL, 0.0),
        (P.FAULT_LATCHED, 0.0),
    ],
)
def test_motor_torque_limited_by_phase(phase: ShiftPhase, limit: float) -> None:
    guard = OutputGuard(TcuConfig())
    out = check(guard, phase=phase, mode=MotorMode.TORQUE, torque_nm=-400.0)
    assert out.motor_torque_request_nm == -limit
    assert out.limited
    if limit == 0.0:
        assert out.motor_mode is MotorMode.OFF


def test_speed_mode_only_in_speed_sync_and_clipped() -> None:
    guard = OutputGuard(TcuConfig())
    out = check(guard, phase=P.SPEED_SYNC, mode=MotorMode.SPEED, speed_rad_s=5000.0)
    assert out.motor_mode is MotorMode.SPEED and out.motor_speed_request_rad_s == 1200.0
    out = check(guard, phase=P.IN_GEAR, mode=MotorMode.SPEED, speed_rad_s=100.0)
    assert out.motor_mode is MotorMode.OFF and out.motor_speed_request_rad_s == 0.0
    assert check(guard, phase=P.IN_GEAR, mode=MotorMode.TORQUE, torque_nm=math.inf).limited


def test_clean_commands_pass_unchanged() -> None:
    guard = OutputGuard(TcuConfig())
    out = check(guard, phase=P.IN_GEAR, x=-0.0085, mode=MotorMode.TORQUE, torque_nm=120.0)
    assert out == (True, 0.0, MotorMode.TORQUE, 120.0, 0.0, False)
    assert guard.limited_count == 0


def test_outside_disengage_a_push_from_the_other_side_must_let_the_sleeve_stop_in_neutral() -> None:
    guard = OutputGuard(TcuConfig())
    g = TcuConfig().guard
    lag_s = TcuConfig().sequencer.actuator_lag_s
    for phase in (P.ENGAGE, P.SAFE_NEUTRAL):
        # at rest 6 mm on the gear-1 side, gear 2 unsynchronised: the push may give the sleeve
        # at most the speed that coasts it to the window's far edge
        room_m = TcuConfig().geometry.neutral_window_m + 0.006
        expected_n = room_m / g.coast_time_s * g.sleeve_mass_kg / (0.001 + lag_s)
        out = check(guard, phase=phase, x=-0.006, force_n=300.0, speeds=UNSYNCED)
        assert out.limited and out.shift_force_request_n == pytest.approx(expected_n)
        # already moving towards gear 2 faster than that: no push at all
        fast = check(
            guard, phase=phase, x=-0.0011, velocity_m_s=0.2, force_n=300.0, speeds=UNSYNCED
        )
        assert fast.shift_force_request_n == 0.0
        # towards a synchronised gear 2 the same push is not limited
        synced = check(guard, phase=phase, x=-0.0011, velocity_m_s=0.2, force_n=300.0)
        assert synced.shift_force_request_n == 300.0


def test_braking_a_sleeve_that_moves_away_is_not_limited() -> None:
    guard = OutputGuard(TcuConfig())
    # engaging gear 2 (synchronised), the loop brakes the approaching sleeve with a force in
    # the gear-1 direction; gear 1 is far from synchronous (dw(gear 1) = -25 rad/s)
    out = check(guard, phase=P.ENGAGE, x=0.0026, velocity_m_s=0.7, force_n=-300.0)
    assert out.shift_force_request_n == -300.0 and not out.limited


def test_leaving_a_gear_a_force_towards_it_may_only_brake_the_sleeve_never_send_it_back() -> None:
    config = TcuConfig()
    guard = OutputGuard(config)
    per_m_s = config.guard.sleeve_mass_kg / (0.001 + config.sequencer.actuator_lag_s)
    margin_m_s = config.guard.brake_speed_margin_m_s
    # DISENGAGE out of gear 2 (dw(gear 2) = 50 rad/s): the sleeve moves towards gear 1 at
    # 0.5 m/s 4 mm out; the loop brakes with 300 N towards gear 2: it may take the sleeve
    # down to the margin's speed, not to rest (the velocity is a cycle old)
    out = check(
        guard, phase=P.DISENGAGE, x=0.004, velocity_m_s=-0.5, force_n=300.0, speeds=UNSYNCED
    )
    assert out.limited
    assert out.shift_force_request_n == pytest.approx((0.5 - margin_m_s) * per_m_s)
    assert 0.0 < out.shift_force_request_n < 300.0
    # a braking force within the limit passes unchanged
    within = check(
        guard, phase=P.DISENGAGE, x=0.004, velocity_m_s=-0.5, force_n=50.0, speeds=UNSYNCED
    )
    assert within.shift_force_request_n == 50.0 and not within.limited
    # at rest, slower than the margin away from it, or moving towards that gear there is
    # nothing to brake: no force towards it
    for velocity_m_s in (0.0, -0.5 * margin_m_s, -margin_m_s, 0.1, math.nan):
        pushed = check(
            guard,
            phase=P.DISENGAGE,
            x=0.004,
            velocity_m_s=velocity_m_s,
            force_n=300.0,
            speeds=UNSYNCED,
        )
        assert pushed.shift_force_request_n == 0.0
    # outside DISENGAGE the engagement rule holds whatever the motion
    engaging = check(
        guard, phase=P.ENGAGE, x=0.004, velocity_m_s=-0.5, force_n=300.0, speeds=UNSYNCED
    )
    assert engaging.shift_force_request_n == 0.0


def test_in_safe_neutral_no_braking_into_a_bounce_off_the_other_rings() -> None:
    config = TcuConfig()
    guard = OutputGuard(config)
    reach_s = 0.001 + config.sequencer.actuator_lag_s
    x_m = 0.0006  # crossed neutral towards gear 2; gear 1 unsynchronised (SYNCED: -25 rad/s)
    # slow: short of gear 2's first contact within the cycle and the lag, braked (a push
    # towards gear 1 from the other side of neutral)
    slow_m_s = 0.9 * (config.geometry.first_contact_m - x_m) / reach_s
    braked = check(
        guard, phase=P.SAFE_NEUTRAL, x=x_m, velocity_m_s=slow_m_s, force_n=-20.0, speeds=SYNCED
    )
    assert braked.shift_force_request_n == -20.0
    # fast: gear 2's rings turn it round within the lag, and a lagging force towards gear 1
    # would drive it into gear 1's synchronizer: nothing
    bouncing = check(
        guard, phase=P.SAFE_NEUTRAL, x=x_m, velocity_m_s=0.5, force_n=-20.0, speeds=SYNCED
    )
    assert bouncing.shift_force_request_n == 0.0 and bouncing.limited
    # in DISENGAGE braking from the other side is the disengagement's own job
    leaving = check(guard, phase=P.DISENGAGE, x=x_m, velocity_m_s=0.5, force_n=-20.0, speeds=SYNCED)
    assert leaving.shift_force_request_n == -20.0


def test_engagement_needs_the_predicted_speed_difference_within_the_limit_too() -> None:
    limit = TcuConfig().guard.engage_speed_difference_max_rad_s
    output = 50.0
    rising = (4.0, limit - 0.3)  # two samples 5 ms apart: 400+ rad/s^2 towards the limit
    for phase, allowed in ((P.ENGAGE, False), (P.DISENGAGE, True)):
        guard = OutputGuard(TcuConfig())
        for dw in (rising[0],) * 5 + (rising[1],):
            out = check(
                guard, phase=phase, x=0.002, force_n=200.0, speeds=((output + dw) * 1.2, output)
            )
        # measured within the limit, predicted one cycle on beyond it
        assert (out.shift_force_request_n == 200.0) is allowed
    # a dw converging on zero is not extrapolated through it
    guard = OutputGuard(TcuConfig())
    for dw in (5.0,) * 5 + (0.5,):
        out = check(guard, x=0.002, force_n=200.0, speeds=((output + dw) * 1.2, output))
    assert out.shift_force_request_n == 200.0


def test_a_ringing_output_shaft_is_extrapolated_from_its_1ms_samples() -> None:
    # on the dog teeth the output shaft rings at up to ~700 rad/s^2 (TSM_Speeds every 1 ms);
    # the motor, off for the engagement, holds its speed
    limit = TcuConfig().guard.engage_speed_difference_max_rad_s
    motor = (50.0 + 4.0) * 1.2  # dw(gear 2) = 4 rad/s at output 50 rad/s
    guard = OutputGuard(TcuConfig())
    allowed = []
    for tick in range(8):
        output = 50.0 - 0.7 * tick  # dw rises by 0.7 rad/s per 1 ms sample
        out = check(guard, x=0.004, force_n=200.0, speeds=(motor, output))
        allowed.append((round(motor / 1.2 - output, 2), out.shift_force_request_n == 200.0))
    # blocked while the measured dw is still one cycle's rise (0.7) below the limit, and no
    # earlier (a prediction twice as far would block at 5.4)
    first_blocked = next(dw for dw, ok in allowed if not ok)
    assert limit - 0.7 - 1e-9 <= first_blocked < limit, allowed


def test_an_output_speed_that_stops_changing_is_steady_after_its_prediction_span() -> None:
    # the output shaft ringing up to dw = limit - 0.5, then steady: its old rate (700 rad/s^2)
    # counts for guard.output_speed_prediction_max_s (2 ms), not for the motor's 12 ms
    limit = TcuConfig().guard.engage_speed_difference_max_rad_s
    motor = (50.0 + limit - 0.5) * 1.2
    guard = OutputGuard(TcuConfig())
    forces = []
    for tick in range(8):
        output = 50.0 + 0.7 * max(0, 3 - tick)  # falls by 0.7 per ms, steady from tick 3 on
        out = check(guard, x=0.004, force_n=200.0, speeds=(motor, output))
        forces.append(out.shift_force_request_n)
    # ticks 3 and 4: the last rate still extrapolated; from tick 5 (2 ms unchanged) steady
    assert forces[3:5] == [0.0, 0.0] and forces[5:] == [200.0] * 3, forces


def test_a_ringing_output_shaft_is_extrapolated_through_synchronism() -> None:
    # dw of gear 2 swinging through zero by 6.8 rad/s per 1 ms sample (a ring far harder than
    # the model's, to isolate the rule): on the other side its magnitude counts; only the
    # motor's converging speed control is held at synchronism
    motor = 50.0 * 1.2
    guard = OutputGuard(TcuConfig())
    for dw in (14.1, 7.3, 0.5):
        out = check(guard, x=0.004, force_n=200.0, speeds=(motor, 50.0 - dw))
    assert out.shift_force_request_n == 0.0  # predicted -6.3 rad/s


def test_each_speed_has_its_own_rate_so_a_5ms_motor_sample_is_no_jump() -> None:
    # vehicle and motor accelerating together (dw steady on average): the output shaft sampled
    # every 1 ms, the motor every 5 ms. Taken as one dw signal, each motor sample would be a
    # 0.2 rad/s jump within 1 ms (200 rad/s^2) and block the push 0.15 rad/s below the limit.
    limit = TcuConfig().guard.engage_speed_difference_max_rad_s
    guard = OutputGuard(TcuConfig())
    dw0 = limit - 0.15
    forces = []
    for tick in range(30):
        output = 50.0 + 0.05 * tick  # 50 rad/s^2
        motor = (50.0 + dw0) * 1.2 + 0.3 * (tick // 5)  # 60 rad/s^2 = 50 rad/s^2 at the output
        out = check(guard, x=0.002, force_n=200.0, speeds=(motor, output))
        forces.append(out.shift_force_request_n)
    assert forces[10:] == [200.0] * 20


NEAR_SYNC_GEAR_2 = (63.6, 50.0)  # dw(gear 2) = +3 rad/s: the motor a little too fast


def assist(guard: OutputGuard, torque_nm: float, x: float = 0.002, force_n: float = 200.0):
    return check(
        guard,
        x=x,
        speeds=NEAR_SYNC_GEAR_2,
        force_n=force_n,
        mode=MotorMode.TORQUE,
        torque_nm=torque_nm,
    )


def test_in_engage_the_motor_may_take_the_residual_away_beside_a_pushed_sleeve() -> None:
    guard = OutputGuard(TcuConfig())
    out = assist(guard, -30.0)
    assert out.motor_torque_request_nm == -30.0 and not out.limited
    # braked for a moment on gear 2's side, the sleeve is still there
    assert assist(guard, -30.0, force_n=-50.0).motor_torque_request_nm == -30.0


def test_the_motor_taking_the_residual_away_is_held_to_its_own_limit() -> None:
    guard = OutputGuard(TcuConfig())
    out = assist(guard, -100.0)
    assert out.motor_torque_request_nm == -TcuConfig().speed_sync.engage_torque_max_nm
    assert out.limited


@pytest.mark.parametrize(
    ("torque_nm", "x"),
    [
        (+30.0, 0.002),  # away from synchronism: it would drive the dog gear past the sleeve
        (-30.0, 0.0005),  # short of the synchronizer: nothing to help yet
        (-30.0, 0.0096),  # engaged: the torque goes to the wheels (TORQUE_RESTORE's job)
    ],
)
def test_no_engagement_torque_that_widens_the_speed_difference_or_reaches_the_wheels(
    torque_nm: float, x: float
) -> None:
    out = assist(OutputGuard(TcuConfig()), torque_nm, x=x)
    assert out.motor_torque_request_nm == 0.0 and out.limited
