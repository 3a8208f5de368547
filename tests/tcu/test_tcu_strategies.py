"""Force strategies, the PI building block and the speed-sync controller."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest

from tcu.config import (
    ConstantForceConfig,
    DualPiConfig,
    ForceProfileConfig,
    FuzzyDualPiConfig,
    SpeedSyncConfig,
    StrategyConfig,
)
from tcu.control.pi import PiController
from tcu.control.speed_sync import SpeedSyncController, TimeOptimalSpeedSync
from tcu.control.strategies import (
    STRATEGIES,
    ConstantForce,
    DualPiForce,
    ForceProfile,
    FuzzyDualPiForce,
    make_strategy,
)

LIMIT_N = 300.0


def test_registry_names() -> None:
    assert set(STRATEGIES) == {
        "constant",
        "pi-position",
        "dual-pi",
        "fuzzy-dual-pi",
        "force-profile",
    }
    for name in STRATEGIES:
        strategy = make_strategy(name, StrategyConfig(), LIMIT_N)
        strategy.reset(0.0, 0.0, 0.0085)
        force = strategy.update(0.0085, 0.0, 0.0, 0.001)
        assert 0.0 < force <= LIMIT_N  # pushes towards +x, within the limit


def test_unknown_strategy_is_a_one_line_error() -> None:
    with pytest.raises(ValueError, match="unknown force strategy 'bang-bang'; allowed: constant"):
        make_strategy("bang-bang", StrategyConfig(), LIMIT_N)


def profile_of(
    travel_mm: tuple[float, ...], force_n: tuple[float, ...], **stall: float
) -> ForceProfileConfig:
    """The shipped force profile's calibration section with these breakpoints."""
    return dataclasses.replace(ForceProfileConfig(), travel_mm=travel_mm, force_n=force_n, **stall)


def test_constant_force_sign_and_deadband() -> None:
    strategy = ConstantForce(ConstantForceConfig(force_n=250.0, deadband_m=0.0002), LIMIT_N)
    assert strategy.update(0.0085, 0.0, 0.0, 0.001) == 250.0
    assert strategy.update(-0.0085, 0.0, 0.0, 0.001) == -250.0
    assert strategy.update(0.0085, 0.0084, 0.0, 0.001) == 0.0
    assert strategy.update(0.0085, float("nan"), 0.0, 0.001) == 0.0


def test_force_profile_interpolates_on_travel_towards_the_target() -> None:
    profile = ForceProfile(profile_of((0.0, 2.0, 6.0), (100.0, 300.0, 50.0)), LIMIT_N)
    # towards gear 2 (+x): travel = x
    assert profile.update(0.010, 0.001, 0.0, 0.001) == pytest.approx(200.0)
    assert profile.update(0.010, 0.004, 0.0, 0.001) == pytest.approx(175.0)
    # towards gear 1 (-x) the same travel gives the mirrored force
    assert profile.update(-0.010, -0.001, 0.0, 0.001) == pytest.approx(-200.0)
    assert profile.update(-0.010, -0.004, 0.0, 0.001) == pytest.approx(-175.0)
    # beyond the ends: the end values; a sleeve bounced back past neutral is pushed on
    assert profile.update(0.010, 0.009, 0.0, 0.001) == pytest.approx(50.0)
    assert profile.update(0.010, -0.001, 0.0, 0.001) == pytest.approx(100.0)
    assert profile.update(0.010, float("nan"), 0.0, 0.001) == pytest.approx(100.0)


def test_force_profile_is_clamped_to_the_force_limit() -> None:
    profile = ForceProfile(profile_of((0.0, 10.0), (1000.0, 1000.0)), LIMIT_N)
    assert profile.update(0.010, 0.005, 0.0, 0.001) == LIMIT_N
    with pytest.raises(ValueError, match="one force per breakpoint"):
        ForceProfile(profile_of((0.0, 1.0), (1.0,)), LIMIT_N)


def test_force_profile_stall_boost() -> None:
    profile = ForceProfile(
        profile_of((0.0, 10.0), (20.0, 20.0), stall_time_s=0.01, stall_force_n=250.0), LIMIT_N
    )
    profile.reset(0.0, 0.0, 0.010)
    dt_s = 0.001
    # advancing 0.1 mm per step: never stalled
    forces = [profile.update(0.010, k * 1e-4, 0.1, dt_s) for k in range(20)]
    assert forces == [20.0] * 20
    # blocked at 2 mm: the profile's force for 10 ms, then the boost
    blocked = [profile.update(0.010, 0.0020, 0.0, dt_s) for _ in range(15)]
    assert blocked[:10] == [20.0] * 10 and blocked[10:] == [250.0] * 5
    # pushed back: still boosted; past the furthest point again: the profile's force
    assert profile.update(0.010, 0.0015, -0.05, dt_s) == 250.0
    assert profile.update(0.010, 0.0021, 0.05, dt_s) == 20.0
    # the same towards gear 1, and a reset starts the watch afresh
    profile.reset(0.0, 0.0, -0.010)
    back = [profile.update(-0.010, -0.0020, 0.0, dt_s) for _ in range(15)]
    assert back[0] == -20.0 and back[-1] == -250.0
    profile.reset(-0.002, 0.0, -0.010)
    assert profile.update(-0.010, -0.0020, 0.0, dt_s) == -20.0
    # stall_force_n = 0: no boost
    off = ForceProfile(
        profile_of((0.0, 10.0), (20.0, 20.0), stall_time_s=0.01, stall_force_n=0.0), LIMIT_N
    )
    assert {off.update(0.010, 0.002, 0.0, dt_s) for _ in range(30)} == {20.0}


def test_pi_position_gain_units_are_newton_per_mm() -> None:
    strategy = make_strategy("pi-position", StrategyConfig(), LIMIT_N)
    strategy.reset(0.0084, 0.0, 0.0085)
    # e = 0.1 mm: 120 N/mm · 0.1 mm + 0.029 · 0.1 mm · 1 ms
    assert strategy.update(0.0085, 0.0084, 0.0, 0.001) == pytest.approx(12.0 + 0.029 * 1e-4)


def test_dual_pi_first_step_hand_computed() -> None:
    strategy = DualPiForce(
        DualPiConfig(
            outer_kp_m_s_per_mm=0.066,
            outer_ki_m_s_per_mm_s=0.001,
            inner_kp_n_per_m_s=2000.0,
            inner_ki_n_per_m=0.1,
            velocity_limit_m_s=0.5,
        ),
        LIMIT_N,
    )
    strategy.reset(0.0084, 0.0, 0.0085)
    velocity_target = 0.066 * 0.1 + 0.001 * 0.1 * 0.001  # m/s from e = 0.1 mm
    expected = 2000.0 * (velocity_target - 0.01) + 0.1 * (velocity_target - 0.01) * 0.001
    assert strategy.update(0.0085, 0.0084, 0.01, 0.001) == pytest.approx(expected)
    assert strategy.velocity_target_m_s == pytest.approx(velocity_target)


def test_fuzzy_dual_pi_schedules_outer_gains() -> None:
    gains = FuzzyDualPiConfig(
        outer_kp0_m_s_per_mm=0.05,
        outer_ki0_m_s_per_mm_s=0.001,
        inner_kp_n_per_m_s=2000.0,
        inner_ki_n_per_m=0.1,
        velocity_limit_m_s=0.5,
        ke_per_mm=0.5,
        kec_per_mm_s=0.02,
        kup_m_s_per_mm=0.01,
        kui_m_s_per_mm_s=0.002,
    )
    strategy = FuzzyDualPiForce(gains, LIMIT_N)
    strategy.reset(0.0055, 0.0, 0.0085)
    # e = 3 mm, v = 25 mm/s -> de/dt = -25 mm/s: ΔKp = 0.015, ΔKi = 0.0015 (see test_fuzzy)
    strategy.update(0.0085, 0.0055, 0.025, 0.001)
    assert strategy.outer.kp == pytest.approx(0.065)
    assert strategy.outer.ki == pytest.approx(0.0025)


def test_fuzzy_strokes_are_mirror_symmetric() -> None:
    up = make_strategy("fuzzy-dual-pi", StrategyConfig(), LIMIT_N)
    down = make_strategy("fuzzy-dual-pi", StrategyConfig(), LIMIT_N)
    up.reset(0.0, 0.0, 0.0085)
    down.reset(0.0, 0.0, -0.0085)
    for position_mm, velocity in ((0.0, 0.0), (2.0, 0.1), (5.0, 0.2), (7.0, 0.05)):
        force_up = up.update(0.0085, position_mm / 1000, velocity, 0.001)
        force_down = down.update(-0.0085, -position_mm / 1000, -velocity, 0.001)
        assert force_up == pytest.approx(-force_down)


def test_reset_clears_integrators_for_a_bumpless_start() -> None:
    strategy = make_strategy("pi-position", StrategyConfig(), LIMIT_N)
    strategy.reset(0.0, 0.0, 0.0085)
    for _ in range(1000):
        strategy.update(0.0085, 0.0084, 0.0, 0.001)
    strategy.reset(0.0084, 0.0, 0.0085)
    assert strategy.update(0.0085, 0.0084, 0.0, 0.001) == pytest.approx(12.0, abs=1e-3)


def test_pi_output_limits_and_anti_windup() -> None:
    pi = PiController(kp=1.0, ki=100.0, limit=10.0)
    for _ in range(10_000):
        assert pi.update(50.0, 0.001) == 10.0
    # the integrator did not wind up: it holds at most limit / ki
    assert pi.integral <= 10.0 / 100.0 + 1e-12
    # after the error reverses, the output leaves saturation within a few steps
    outputs = [pi.update(-5.0, 0.001) for _ in range(20)]
    assert outputs[0] < 10.0
    assert outputs[-1] < 0.0


def test_pi_ignores_non_finite_errors() -> None:
    pi = PiController(1.0, 1.0, 5.0)
    pi.update(1.0, 0.1)
    state = pi.integral
    assert pi.update(float("nan"), 0.1) == 0.0
    assert pi.integral == state


GAINS_6_30 = SpeedSyncConfig(kp_nm_per_rad_s=6.0, ki_nm_per_rad=30.0)


def test_speed_sync_torque_opposes_the_speed_difference() -> None:
    controller = SpeedSyncController(GAINS_6_30)
    controller.reset()
    # motor too fast for the target gear (dw > 0) -> negative torque, limited
    assert controller.update(50.0, 0.001) == -SpeedSyncConfig().torque_limit_nm
    controller.reset()
    assert controller.update(-1.0, 0.001) == pytest.approx(6.0 + 30.0 * 0.001)


def test_speed_sync_holds_its_integral_while_the_inverter_delivers_less_than_requested() -> None:
    config = GAINS_6_30
    limited = SpeedSyncController(config)
    delivering = SpeedSyncController(config)
    # dw 20 rad/s above the target: kp alone asks for -120 N·m
    for _ in range(100):
        # at its power limit the inverter gives only -60 N·m of what is requested
        limited.update(20.0, 0.001, reported_torque_nm=-60.0)
        delivering.update(20.0, 0.001, reported_torque_nm=delivering.request_nm)
    assert limited.pi.integral == 0.0
    assert delivering.pi.integral == pytest.approx(20.0 * 0.1)
    # unknown reported torque (NaN) holds nothing
    unknown = SpeedSyncController(config)
    unknown.update(20.0, 0.001)
    assert unknown.pi.integral == pytest.approx(20.0 * 0.001)


TIME_OPTIMAL = SpeedSyncConfig(mode="time-optimal")
MOTOR_SIDE_KG_M2 = 0.162


def test_time_optimal_sync_asks_the_whole_torque_against_a_large_difference_at_its_rate() -> None:
    law = TimeOptimalSpeedSync(TIME_OPTIMAL, MOTOR_SIDE_KG_M2)
    step_nm = TIME_OPTIMAL.torque_rate_max_nm_s * 0.001
    requests = [law.update(100.0, 0.001, ratio=1.2) for _ in range(20)]
    assert requests[0] == pytest.approx(-step_nm)
    assert all(abs(b - a) <= step_nm + 1e-9 for a, b in itertools.pairwise(requests))
    assert requests[-1] == -TIME_OPTIMAL.torque_limit_nm
    law.reset()
    assert law.update(-100.0, 0.001, ratio=2.4) == pytest.approx(step_nm)


def test_time_optimal_sync_is_proportional_near_its_target() -> None:
    law = TimeOptimalSpeedSync(TIME_OPTIMAL, MOTOR_SIDE_KG_M2)
    error_rad_s = 0.01
    allowed_nm = law.allowed_torque_nm(error_rad_s * 2.4)
    gain = MOTOR_SIDE_KG_M2 * 2.4 / TIME_OPTIMAL.approach_delay_s
    assert allowed_nm == pytest.approx(gain * error_rad_s, rel=1e-3)


def _synchronise(config: SpeedSyncConfig, ratio: float, delay_s: float) -> tuple[float, float]:
    """Seconds until dw (rad/s at the output) stays within 0.5 of zero, and its largest excursion
    past zero, on the motor's inertia behind a pure delay of ``delay_s``."""
    law: SpeedSyncController | TimeOptimalSpeedSync = (
        TimeOptimalSpeedSync(config, MOTOR_SIDE_KG_M2)
        if config.mode == "time-optimal"
        else SpeedSyncController(config)
    )
    dt_s = 0.001
    lag = [0.0] * round(delay_s / dt_s)
    dw_rad_s, past_rad_s, settled_s = 120.0, 0.0, math.nan
    for tick in range(1000):
        lag.append(law.update(dw_rad_s, dt_s, ratio=ratio))
        dw_rad_s += lag.pop(0) / (MOTOR_SIDE_KG_M2 * ratio) * dt_s
        past_rad_s = max(past_rad_s, -dw_rad_s)
        if abs(dw_rad_s) > 0.5:
            settled_s = math.nan
        elif math.isnan(settled_s):
            settled_s = (tick + 1) * dt_s
    return settled_s, past_rad_s


def test_time_optimal_sync_comes_to_its_target_sooner_than_the_pi_without_passing_it() -> None:
    for ratio in (1.2, 2.4):
        optimal_s, past_rad_s = _synchronise(TIME_OPTIMAL, ratio, delay_s=0.006)
        pi_s, _ = _synchronise(SpeedSyncConfig(), ratio, delay_s=0.006)
        # the whole torque for all of it is the bound no law beats
        bound_s = 120.0 * ratio * MOTOR_SIDE_KG_M2 / TIME_OPTIMAL.torque_limit_nm
        assert bound_s < optimal_s < pi_s, ratio
        assert optimal_s < bound_s + 0.04, ratio
        assert past_rad_s < 0.5, ratio


def test_the_core_doc_states_the_time_optimal_calibration() -> None:
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "tcu-core.md").read_text()
    rate = f"{TIME_OPTIMAL.torque_rate_max_nm_s:,.0f}".replace(",", " ")
    assert f"`speed_sync.torque_rate_max_nm_s` ({rate} N·m/s" in " ".join(doc.split())
    delay_ms = f"{TIME_OPTIMAL.approach_delay_s * 1e3:g} ms"
    assert f"`speed_sync.approach_delay_s` ({delay_ms})" in " ".join(doc.split())
