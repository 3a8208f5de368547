"""Reference shift drivers for offline experiments (not the TCU; it never imports tcu/).

Two documented open-loop sequences drive the pure :class:`~plant_sim.plant.Plant` at a 1 ms
tick, like a TCU would:

* :func:`run_engagement` (paper Section 4, Tables 3-6): sleeve in neutral, target dog gear
  ``speed_difference`` ahead of the output shaft, EM in torque mode at 0 N*m, constant shift
  force from t = 0 until engaged; torque restoration left out.
* :func:`run_whole_shift` (Table 2, t_p): 1 -> 2 upshift from a steady drive: EM torque ramp to
  zero, disengage to neutral, EM speed control (inverter speed PI) until |dw| < threshold,
  engage with constant force, EM torque ramp back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from can_io.contract import MotorMode
from plant_sim import model as m
from plant_sim.metrics import MetricConfig, ShiftMetrics, ShiftTrace, compute_metrics
from plant_sim.params import PlantParams
from plant_sim.plant import Plant, PlantInputs

TICK_S = 1.0e-3
RPM = 2.0 * math.pi / 60.0


def trace_from_records(rec: np.ndarray) -> ShiftTrace:
    """Convert plant records (columns ``model.R_*``) into a :class:`ShiftTrace`."""
    return ShiftTrace(
        time_s=rec[:, m.R_T].copy(),
        sleeve_position_m=rec[:, m.R_X].copy(),
        sleeve_velocity_m_s=rec[:, m.R_V].copy(),
        shift_force_n=rec[:, m.R_F].copy(),
        vehicle_accel_m_s2=rec[:, m.R_ACC].copy(),
        motor_speed_rad_s=rec[:, m.R_WM].copy(),
        output_shaft_speed_rad_s=rec[:, m.R_WS].copy(),
        vehicle_speed_m_s=rec[:, m.R_VV].copy(),
        motor_torque_nm=rec[:, m.R_TM].copy(),
        sync_stage=rec[:, m.R_STAGE].copy(),
        friction_work_j=rec[:, m.R_WFR].copy(),
        spring_torque_nm=rec[:, m.R_TSP].copy(),
        speed_difference_rad_s=rec[:, m.R_DW].copy(),
    )


HOLD_KP_N_M = 1.0e5  # neutral-hold position gain: 150 N at 1.5 mm
HOLD_KD_N_S_M = 600.0  # neutral-hold velocity gain


def _hold_neutral(x: np.ndarray, force_limit_n: float) -> float:
    """Force-limited position PD of the reference driver holding the sleeve at x = 0."""
    f = -HOLD_KP_N_M * x[m.X_S] - HOLD_KD_N_S_M * x[m.V_S]
    return float(min(max(f, -force_limit_n), force_limit_n))


@dataclass(frozen=True)
class RunResult:
    trace: ShiftTrace
    metrics: ShiftMetrics


def metric_config(params: PlantParams) -> MetricConfig:
    return MetricConfig(
        neutral_band_m=params.sleeve.neutral_band_m,
        engaged_position_m=params.sleeve.engaged_detect_m,
    )


def run_engagement(
    params: PlantParams,
    synchronizer: str = "spring",
    speed_difference_rad_s: float = 30 * RPM,
    shift_force_n: float = 150.0,
    *,
    target_gear: int = 2,
    vehicle_speed_m_s: float = 10.0,
    timeout_s: float = 0.6,
    settle_s: float = 0.1,
    record_every_s: float = 1.0e-4,
    metric_config_override: MetricConfig | None = None,
) -> RunResult:
    """Engagement from neutral with constant force (Section 4). Stops ``settle_s`` after the
    gear is engaged, or at ``timeout_s`` (then t_s is NaN)."""
    plant = Plant(
        params,
        synchronizer,
        initial_gear=0,
        vehicle_speed_m_s=vehicle_speed_m_s,
        speed_difference_rad_s=speed_difference_rad_s,
        target_gear=target_gear,
        record_every_s=record_every_s,
    )
    sign = 1.0 if target_gear == 2 else -1.0
    inputs = PlantInputs(sign * shift_force_n, True, MotorMode.TORQUE, 0.0, 0.0)
    plant.apply_inputs(inputs)
    n_max = round(timeout_s / TICK_S)
    engaged_at = None
    for k in range(n_max):
        plant.advance(TICK_S)
        if engaged_at is None and sign * plant.x[m.X_S] >= params.sleeve.engaged_detect_m:
            engaged_at = k
        if engaged_at is not None and (k - engaged_at) * TICK_S >= settle_s:
            break
    trace = trace_from_records(plant.records())
    cfg = metric_config_override or metric_config(params)
    return RunResult(trace, compute_metrics(trace, target_gear, cfg))


def run_whole_shift(
    params: PlantParams,
    synchronizer: str = "spring",
    *,
    drive_torque_nm: float = 30.0,
    vehicle_speed_m_s: float = 10.0,
    shift_force_n: float = 150.0,
    disengage_force_n: float = 150.0,
    sync_threshold_rad_s: float = 30 * RPM,
    torque_ramp_s: float = 0.25,
    pre_s: float = 0.05,
    post_s: float = 0.2,
    timeout_s: float = 2.0,
    record_every_s: float = 1.0e-4,
    metric_config_override: MetricConfig | None = None,
) -> RunResult:
    """1 -> 2 upshift, the five steps of Section 3.2 (t_p over the whole trace).

    The EM speed control (inverter speed PI) targets the synchronous speed plus
    ``sync_threshold_rad_s`` at the target dog gear and the engagement starts once the speed
    difference is within 3 % of that residual, with the EM then in torque mode at 0 N*m; so the
    residual speed difference at engagement is the threshold (30 rpm, as in the paper).
    """
    pt = params.powertrain
    plant = Plant(
        params,
        synchronizer,
        initial_gear=1,
        vehicle_speed_m_s=vehicle_speed_m_s,
        motor_torque_nm=drive_torque_nm,
        record_every_s=record_every_s,
    )
    phase = "pre"
    t_phase = 0.0
    n_max = round(timeout_s / TICK_S)
    restore_target = drive_torque_nm
    done_at = None
    settled = 0
    for k in range(n_max):
        t = k * TICK_S
        x = plant.x
        if phase == "pre":
            inp = PlantInputs(0.0, False, MotorMode.TORQUE, drive_torque_nm)
            if t >= pre_s:
                phase, t_phase = "ramp_down", t
        if phase == "ramp_down":
            frac = max(0.0, 1.0 - (t - t_phase) / torque_ramp_s)
            inp = PlantInputs(0.0, False, MotorMode.TORQUE, drive_torque_nm * frac)
            if frac <= 0.0:
                phase, t_phase = "disengage", t
        if phase == "disengage":
            # position PD towards neutral, force-limited: pulls the sleeve out and stops it there
            inp = PlantInputs(_hold_neutral(x, disengage_force_n), True, MotorMode.TORQUE, 0.0)
            if abs(x[m.X_S]) <= params.sleeve.neutral_band_m and abs(x[m.V_S]) < 0.02:
                phase, t_phase = "speed_sync", t
        if phase == "speed_sync":
            target_speed = (x[m.W_S] + sync_threshold_rad_s) * pt.gear2_ratio
            inp = PlantInputs(
                _hold_neutral(x, disengage_force_n), True, MotorMode.SPEED, 0.0, target_speed
            )
            dw = x[m.W_G] / pt.gear2_ratio - x[m.W_S]
            if abs(dw - sync_threshold_rad_s) <= 0.03 * max(abs(sync_threshold_rad_s), 0.5):
                settled += 1
            else:
                settled = 0
            if settled >= 20:  # 20 ms inside the band
                phase, t_phase = "engage", t
        if phase == "engage":
            inp = PlantInputs(shift_force_n, True, MotorMode.TORQUE, 0.0)
            if x[m.X_S] >= params.sleeve.engaged_detect_m:
                phase, t_phase = "restore", t
        if phase == "restore":
            frac = min(1.0, (t - t_phase) / torque_ramp_s)
            # the constant force is kept while the torque comes back (no bounce off the stop)
            inp = PlantInputs(shift_force_n, True, MotorMode.TORQUE, restore_target * frac)
            if frac >= 1.0 and done_at is None:
                done_at = t
        plant.apply_inputs(inp)
        plant.advance(TICK_S)
        if done_at is not None and t - done_at >= post_s:
            break
    trace = trace_from_records(plant.records())
    cfg = metric_config_override or metric_config(params)
    return RunResult(trace, compute_metrics(trace, 2, cfg))
