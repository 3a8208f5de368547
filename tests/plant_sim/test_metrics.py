"""Shift metrics on synthetic traces (usable on traces recorded elsewhere)."""

from __future__ import annotations

import numpy as np
import pytest

from plant_sim.metrics import JerkEvaluation, MetricConfig, ShiftTrace, compute_metrics
from plant_sim.plant import PlantOutputs


def _trace(t: np.ndarray, x: np.ndarray, a: np.ndarray, f: float = 100.0) -> ShiftTrace:
    v = np.gradient(x, t)
    return ShiftTrace(
        time_s=t,
        sleeve_position_m=x,
        sleeve_velocity_m_s=v,
        shift_force_n=np.full_like(t, f),
        vehicle_accel_m_s2=a,
    )


def test_engaging_time_work_and_power_interruption() -> None:
    t = np.arange(0.0, 0.5, 1e-4)
    # sleeve leaves neutral at 0.1 s and moves at 0.1 m/s: 9.8 mm reached at 0.1 + 0.098 s
    x = np.clip((t - 0.1) * 0.1, 0.0, 0.010)
    a = np.where(t < 0.2, -0.1, 0.2)
    m = compute_metrics(_trace(t, x, a), target_gear=2)
    assert m.engaged
    assert m.t_s_s == pytest.approx(0.098 - 0.003, abs=2e-4)  # from the 0.3 mm neutral band
    assert m.work_j == pytest.approx(100.0 * (9.8e-3 - 0.3e-3), rel=0.02)
    assert m.t_p_s == pytest.approx(0.2, abs=0.02)


def test_jerk_of_an_acceleration_ramp_and_filter_dependence() -> None:
    t = np.arange(0.0, 1.0, 1e-4)
    a = np.clip((t - 0.4) * 5.0, 0.0, 1.0)  # 5 m/s^3 for 0.2 s
    tr = _trace(t, np.zeros_like(t), a)
    m = compute_metrics(tr, 2)
    assert m.jerk_max_m_s3 == pytest.approx(5.0, rel=0.05)
    assert not m.engaged and np.isnan(m.t_s_s)
    # a 2 ms step is smoothed by the default 30 Hz filter but not by a 400 Hz one
    step = np.where(t > 0.5, 0.2, 0.0)
    soft = compute_metrics(_trace(t, np.zeros_like(t), step), 2).jerk_max_m_s3
    sharp = compute_metrics(
        _trace(t, np.zeros_like(t), step), 2, MetricConfig(jerk=JerkEvaluation(2000.0, 400.0))
    ).jerk_max_m_s3
    assert sharp > 5 * soft


def test_jerk_evaluation_rejects_bad_settings() -> None:
    with pytest.raises(ValueError, match="cutoff_hz"):
        JerkEvaluation(1000.0, 600.0)
    with pytest.raises(ValueError, match="sample_rate_hz"):
        JerkEvaluation(-1.0)


def test_trace_from_plant_outputs_and_target_gear_1() -> None:
    outs = []
    for k in range(400):
        t = k * 1e-3
        x = -min(max((t - 0.05) * 0.1, 0.0), 0.01)
        outs.append(
            PlantOutputs(
                t, x, -0.1, 50.0, 100.0, 0.0, 80.0, 10.0, -0.1, 0, 1, 0.0, 0.0, 0.0, 0.0, 0.0
            )
        )
    m = compute_metrics(ShiftTrace.from_outputs(outs), target_gear=1)
    assert m.engaged and m.t_s_s == pytest.approx(0.095, abs=2e-3)
