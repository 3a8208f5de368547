"""The whole shift as a passenger feels it: the TCU's shaped torque phases, its unloaded
disengagement and its active damping, measured on the plant (bus-free, with the bus's timing)."""

from __future__ import annotations

import dataclasses
import itertools
import math
import statistics

import numpy as np
import pytest

from cosim.offline import OfflineResult, run_offline
from cosim.quality import shift_timing, shuffle_p2p_m_s2, tip_quality
from cosim.run import CosimScenario
from plant_sim.metrics import DEFAULT_JERK, evaluate_jerk
from plant_sim.nodes import TorqueStep
from tcu.config import TcuConfig
from tcu.config_driveline import TorqueShapingConfig
from tcu.types import ShiftPhase

P = ShiftPhase
CONFIG = TcuConfig()
NO_DAMPING = dataclasses.replace(CONFIG, torque_shaping=TorqueShapingConfig(damping=False))


def _jerk_in(result: OfflineResult, phase: ShiftPhase) -> float:
    """Max |vehicle jerk| (the KPIs' evaluation) while the TCU was in ``phase``."""
    trace = result.recorder.trace()
    t, _, jerk = evaluate_jerk(trace.time_s, np.asarray(trace.vehicle_accel_m_s2), DEFAULT_JERK)
    changes = [*result.phases, (math.inf, P.INIT)]
    worst = 0.0
    for (start_s, entered), (end_s, _) in itertools.pairwise(changes):
        if entered is phase:
            window = (t >= start_s) & (t < end_s)
            if np.any(window):
                worst = max(worst, float(np.max(np.abs(jerk[window]))))
    return worst


@pytest.fixture(scope="module")
def upshift() -> OfflineResult:
    return run_offline(CosimScenario.single_shift(), CONFIG)


@pytest.fixture(scope="module")
def downshift() -> OfflineResult:
    return run_offline(CosimScenario.single_shift(downshift=True), CONFIG)


def test_the_sleeve_leaves_an_unloaded_driveline(upshift: OfflineResult) -> None:
    # pulled out of a wound driveline it gave 89 m/s³; what remains is the old gear's guide
    # ring letting go of the sleeve
    assert _jerk_in(upshift, P.DISENGAGE) < 12.0


def test_the_torque_reduction_keeps_to_its_jerk(upshift: OfflineResult) -> None:
    # the S-curve's rate comes from the TCU's rigid-vehicle calibration; the driveline it
    # unloads and the damping term beside it add a few per cent (the plain 1000 N·m/s ramp
    # gives several times the calibrated jerk)
    calibrated = CONFIG.torque_shaping.shift_jerk_max_m_s3
    assert _jerk_in(upshift, P.TORQUE_REDUCTION) <= 1.05 * calibrated


@pytest.mark.parametrize("direction", ["upshift", "downshift"])
def test_the_driveline_does_not_ring_after_a_shift(
    direction: str, request: pytest.FixtureRequest
) -> None:
    result: OfflineResult = request.getfixturevalue(direction)
    assert result.shifts and result.shifts[0][2].engaged
    timing = shift_timing(result.phases, result.shifts[0][0])
    shuffle = shuffle_p2p_m_s2(result.recorder.trace(), timing.in_gear_at_s)
    # undamped, with linear ramps: 0.43 (up) and 1.79 (down) m/s² peak to peak
    assert shuffle <= 0.1


def _tip_in(calibration: TcuConfig) -> tuple[float, float]:
    scenario = CosimScenario(
        driver_torque_nm=0.0,
        shifts=(),
        torque_steps=(TorqueStep(0.5, 60.0),),
        duration_s=2.0,
    )
    result = run_offline(scenario, calibration)
    quality = tip_quality(result.recorder.trace(), 0.5)
    return quality.jerk_max_m_s3, quality.ringing_p2p_m_s2


def test_active_damping_calms_a_tip_in() -> None:
    jerk_on, ringing_on = _tip_in(CONFIG)
    jerk_off, ringing_off = _tip_in(NO_DAMPING)
    assert jerk_on <= 10.0
    assert ringing_on * 3.0 <= ringing_off
    assert jerk_on < jerk_off


def _downshift_engagement_jerks(calibration: TcuConfig) -> list[float]:
    """The engagement's max |jerk| of the nominal downshift at three tooth phases."""
    jerks = []
    for phase in (0.0, 0.33, 0.67):
        result = run_offline(
            CosimScenario.single_shift(downshift=True), calibration, idle_dog_phase_fraction=phase
        )
        assert result.shifts and result.shifts[0][2].engaged
        jerks.append(result.shifts[0][2].jerk_engagement_max_m_s3)
    return sorted(jerks)


def test_the_motor_taking_the_residual_away_calms_the_downshifts_engagement() -> None:
    # through gear 1 the synchronizer must turn four times the upshift's inertia: alone it
    # passes that to the wheels (about 15 m/s³); with the motor's help about 7-10 m/s³
    off = dataclasses.replace(
        CONFIG,
        speed_sync=dataclasses.replace(CONFIG.speed_sync, engage_kp_nm_per_rad_s=0.0),
    )
    assisted = _downshift_engagement_jerks(CONFIG)
    alone = _downshift_engagement_jerks(off)
    assert assisted[1] <= 0.75 * alone[1]
    assert assisted[-1] < alone[-1]


def _restore_jerks(calibration: TcuConfig) -> list[float]:
    """The nominal upshift's max |jerk| while its torque returns, at six tooth phases."""
    jerks = []
    for phase in (0.0, 1 / 6, 2 / 6, 3 / 6, 4 / 6, 5 / 6):
        result = run_offline(
            CosimScenario.single_shift(), calibration, idle_dog_phase_fraction=phase
        )
        assert result.shifts and result.shifts[0][2].engaged
        jerks.append(_jerk_in(result, P.TORQUE_RESTORE))
    return jerks


def test_lash_damping_lets_the_dog_flanks_meet_softly_as_the_upshifts_torque_returns() -> None:
    # the new gear's wound guide-ring spring holds the dogs on their coast flanks; the
    # restoring torque takes the motor side across the backlash, and undamped the flanks
    # meet at about 1.6 rad/s (about 10 m/s³ at the wheels)
    no_lash = dataclasses.replace(
        CONFIG,
        torque_shaping=dataclasses.replace(CONFIG.torque_shaping, lash_damping_gain_nm_s_rad=0.0),
    )
    damped = _restore_jerks(CONFIG)
    undamped = _restore_jerks(no_lash)
    assert statistics.median(damped) <= 0.9 * statistics.median(undamped)
    assert max(damped) < max(undamped)
