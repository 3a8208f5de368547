"""Shift-quality metrics (paper Sections 3.3, 5.5) computed from a recorded trace.

The trace type :class:`ShiftTrace` is plain arrays, so a trace recorded elsewhere (the CAN node
side, a bench logger) can be evaluated the same way: fill the required arrays, leave the
optional diagnostics as ``None``.

Jerk evaluation. Max |jerk| depends strongly on how acceleration is sampled and filtered, so the
evaluation is explicit (:class:`JerkEvaluation`): the vehicle acceleration is resampled at
``sample_rate_hz`` by linear interpolation, low-pass filtered with a Butterworth filter of
``filter_order`` at ``cutoff_hz`` (zero-phase forward-backward by default; ``zero_phase=False``
gives a causal filter as an on-board accelerometer chain would), and differentiated by central
differences. Defaults: 1 kHz, 2nd order, 30 Hz, zero-phase: a passenger feels the driveline
shuffle (a few Hz up to ~20 Hz), not the kHz tooth-contact ripple the model resolves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, filtfilt, lfilter, lfilter_zi


@dataclass(frozen=True)
class ShiftTrace:
    """A recorded shift, SI units, one sample per row, time strictly increasing.

    Required: time_s, sleeve_position_m (+ towards gear 2), sleeve_velocity_m_s,
    shift_force_n (actual actuator force), vehicle_accel_m_s2.
    Optional (``None`` if not available): motor_speed_rad_s, output_shaft_speed_rad_s,
    vehicle_speed_m_s, motor_torque_nm, sync_stage, friction_work_j (cumulative),
    spring_torque_nm, speed_difference_rad_s.
    """

    time_s: np.ndarray
    sleeve_position_m: np.ndarray
    sleeve_velocity_m_s: np.ndarray
    shift_force_n: np.ndarray
    vehicle_accel_m_s2: np.ndarray
    motor_speed_rad_s: np.ndarray | None = None
    output_shaft_speed_rad_s: np.ndarray | None = None
    vehicle_speed_m_s: np.ndarray | None = None
    motor_torque_nm: np.ndarray | None = None
    sync_stage: np.ndarray | None = None
    friction_work_j: np.ndarray | None = None
    spring_torque_nm: np.ndarray | None = None
    speed_difference_rad_s: np.ndarray | None = None

    @staticmethod
    def from_outputs(outputs: list) -> ShiftTrace:  # type: ignore[type-arg]
        """Build from a list of :class:`plant_sim.plant.PlantOutputs` (e.g. logged per tick)."""

        def col(name: str) -> np.ndarray:
            return np.array([getattr(o, name) for o in outputs], dtype=float)

        return ShiftTrace(
            time_s=col("time_s"),
            sleeve_position_m=col("sleeve_position_m"),
            sleeve_velocity_m_s=col("sleeve_velocity_m_s"),
            shift_force_n=col("shift_force_actual_n"),
            vehicle_accel_m_s2=col("vehicle_accel_m_s2"),
            motor_speed_rad_s=col("motor_speed_rad_s"),
            output_shaft_speed_rad_s=col("output_shaft_speed_rad_s"),
            vehicle_speed_m_s=col("vehicle_speed_m_s"),
            motor_torque_nm=col("motor_torque_nm"),
            sync_stage=col("sync_stage"),
            friction_work_j=col("friction_work_j"),
            spring_torque_nm=col("spring_torque_nm"),
            speed_difference_rad_s=col("speed_difference_rad_s"),
        )


@dataclass(frozen=True)
class JerkEvaluation:
    """How vehicle acceleration becomes jerk (see module docstring)."""

    sample_rate_hz: float = 1000.0
    cutoff_hz: float = 30.0
    filter_order: int = 2
    zero_phase: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sample_rate_hz) and self.sample_rate_hz > 0):
            raise ValueError(f"sample_rate_hz must be > 0, got {self.sample_rate_hz}")
        if not (math.isfinite(self.cutoff_hz) and 0 < self.cutoff_hz < self.sample_rate_hz / 2):
            raise ValueError(
                f"cutoff_hz must be within (0, sample_rate_hz/2), got {self.cutoff_hz}"
            )
        if self.filter_order < 1:
            raise ValueError(f"filter_order must be >= 1, got {self.filter_order}")


DEFAULT_JERK = JerkEvaluation()


@dataclass(frozen=True)
class MetricConfig:
    """Thresholds of the metric definitions."""

    neutral_band_m: float = 0.3e-3  # |x| below this is neutral
    contact_position_m: float = 1.1e-3  # |x| where the sleeve can first touch the synchronizer
    engaged_position_m: float = 9.8e-3  # |x| at or above this is engaged
    jerk: JerkEvaluation = DEFAULT_JERK
    engagement_post_s: float = 0.1  # the engagement jerk window ends this long after engaged


@dataclass(frozen=True)
class ShiftMetrics:
    """Shift-quality figures; NaN where the event did not occur in the trace."""

    t_s_s: float  # engaging time: sleeve from leaving neutral to the engaged position
    t_p_s: float  # power interruption: total time with (filtered) vehicle accel < 0
    jerk_max_m_s3: float  # max |d(accel)/dt| over the whole trace (configured evaluation)
    jerk_engagement_max_m_s3: float  # same, only from leaving neutral to engaged + post window
    work_j: float  # shift-motor work: integral of F*v from leaving neutral to engaged
    impact_speed_m_s: float  # sleeve speed on arrival at the engaged position (end stop)
    first_contact_speed_m_s: float  # sleeve speed at the first synchronizer contact (stage 2)
    friction_work_j: float  # synchronizer friction work over the trace
    engaged: bool

    def as_dict(self) -> dict[str, float | bool]:
        return {
            "t_s_s": self.t_s_s,
            "t_p_s": self.t_p_s,
            "jerk_max_m_s3": self.jerk_max_m_s3,
            "jerk_engagement_max_m_s3": self.jerk_engagement_max_m_s3,
            "work_j": self.work_j,
            "impact_speed_m_s": self.impact_speed_m_s,
            "first_contact_speed_m_s": self.first_contact_speed_m_s,
            "friction_work_j": self.friction_work_j,
            "engaged": self.engaged,
        }


def evaluate_jerk(
    time_s: np.ndarray, accel_m_s2: np.ndarray, evaluation: JerkEvaluation = DEFAULT_JERK
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time, filtered accel, jerk) on the evaluation grid."""
    dt = 1.0 / evaluation.sample_rate_hz
    t = np.arange(time_s[0], time_s[-1] + 0.5 * dt, dt)
    t = t[t <= time_s[-1]]
    a = np.interp(t, time_s, accel_m_s2)
    b, a_coef = butter(evaluation.filter_order, evaluation.cutoff_hz, fs=evaluation.sample_rate_hz)
    if evaluation.zero_phase and len(a) > 3 * (evaluation.filter_order + 1):
        a_f = filtfilt(b, a_coef, a, padtype="odd")
    else:
        # causal filter started from the initial value (no start-up step)
        a_f, _ = lfilter(b, a_coef, a, zi=lfilter_zi(b, a_coef) * a[0])
    jerk = np.gradient(a_f, dt) if len(a_f) > 1 else np.zeros_like(a_f)
    return t, a_f, jerk


def first_engaged_s(trace: ShiftTrace, target_gear: int, config: MetricConfig) -> float | None:
    """When the sleeve first reaches ``target_gear``'s engaged position in the trace."""
    sign = 1.0 if target_gear == 2 else -1.0
    u = sign * np.asarray(trace.sleeve_position_m, dtype=float)
    engaged = np.flatnonzero(u >= config.engaged_position_m)
    return float(trace.time_s[int(engaged[0])]) if engaged.size else None


def compute_metrics(
    trace: ShiftTrace, target_gear: int, config: MetricConfig | None = None
) -> ShiftMetrics:
    """Metrics of one shift towards ``target_gear`` (1: negative x, 2: positive x)."""
    config = config or MetricConfig()
    t = np.asarray(trace.time_s, dtype=float)
    sign = 1.0 if target_gear == 2 else -1.0
    u = sign * np.asarray(trace.sleeve_position_m, dtype=float)
    v = np.asarray(trace.sleeve_velocity_m_s, dtype=float)
    f = np.asarray(trace.shift_force_n, dtype=float)
    nan = float("nan")

    engaged_idx = np.flatnonzero(u >= config.engaged_position_m)
    t_s = nan
    work = nan
    impact = nan
    i_start = None
    i_end = None
    if engaged_idx.size:
        i_end = int(engaged_idx[0])
        # the engagement starts when the sleeve last leaves the neutral band before it first
        # reaches the synchronizer (contact_position_m): wiggles in neutral before the
        # engagement do not count, a bounce back into neutral after the first contact does
        other = np.flatnonzero(u[: i_end + 1] < -config.neutral_band_m)
        i_other = int(other[-1]) + 1 if other.size else 0
        reach = np.flatnonzero(u[i_other : i_end + 1] >= config.contact_position_m)
        i_contact = i_other + int(reach[0]) if reach.size else i_end
        before = np.flatnonzero(u[i_other : i_contact + 1] <= config.neutral_band_m)
        if before.size:
            i_start = i_other + int(before[-1])
            t_s = float(t[i_end] - t[i_start])
            seg = slice(i_start, i_end + 1)
            work = float(np.trapezoid(f[seg] * v[seg], t[seg]))
        impact = float(abs(v[i_end]))
    first_contact = nan
    if trace.sync_stage is not None:
        st = np.asarray(trace.sync_stage)
        idx = np.flatnonzero(st >= 2)
        if idx.size:
            first_contact = float(abs(v[idx[0]]))
    _, a_f, jerk = evaluate_jerk(t, np.asarray(trace.vehicle_accel_m_s2, dtype=float), config.jerk)
    dt = 1.0 / config.jerk.sample_rate_hz
    t_p = float(np.count_nonzero(a_f < 0.0) * dt)
    jerk_eng = nan
    if i_start is not None and i_end is not None:
        t_j = np.arange(len(jerk)) * dt + t[0]
        window = (t_j >= t[i_start]) & (t_j <= t[i_end] + config.engagement_post_s)
        if np.any(window):
            jerk_eng = float(np.max(np.abs(jerk[window])))
    fw = nan
    if trace.friction_work_j is not None and len(trace.friction_work_j):
        fw = float(trace.friction_work_j[-1] - trace.friction_work_j[0])
    return ShiftMetrics(
        t_s_s=t_s,
        t_p_s=t_p,
        jerk_max_m_s3=float(np.max(np.abs(jerk))) if jerk.size else nan,
        jerk_engagement_max_m_s3=jerk_eng,
        work_j=work,
        impact_speed_m_s=impact,
        first_contact_speed_m_s=first_contact,
        friction_work_j=fw,
        engaged=bool(engaged_idx.size),
    )
