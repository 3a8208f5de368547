"""Whole-shift figures that need both sides: when the TCU reached IN_GEAR after a request
(its phases) and how the vehicle's acceleration rang after it (the plant's trace)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from plant_sim.metrics import DEFAULT_JERK, ShiftTrace, evaluate_jerk
from tcu.types import ShiftPhase

# the shuffle is judged in this window after IN_GEAR (s): the torque is back, what remains
# of the driveline's oscillation is what the passengers feel as ringing
SHUFFLE_WINDOW_S = (0.1, 0.5)


@dataclass(frozen=True)
class ShiftTiming:
    """A request's shift as the TCU ran it (s; NaN where it did not happen)."""

    request_to_in_gear_s: float
    in_gear_at_s: float


def shift_timing(phases: Sequence[tuple[float, ShiftPhase]], requested_at_s: float) -> ShiftTiming:
    """When the first shift after ``requested_at_s`` ended in IN_GEAR (``phases``: the TCU's
    phase changes, in time order)."""
    started = False
    for time_s, phase in phases:
        if time_s < requested_at_s:
            continue
        if phase is not ShiftPhase.IN_GEAR:
            started = True
        elif started:
            return ShiftTiming(time_s - requested_at_s, time_s)
    return ShiftTiming(math.nan, math.nan)


def shuffle_p2p_m_s2(trace: ShiftTrace, in_gear_at_s: float) -> float:
    """Peak-to-peak of the filtered vehicle acceleration in :data:`SHUFFLE_WINDOW_S` after
    ``in_gear_at_s`` (m/s², the jerk evaluation's filter); NaN if the trace ends before."""
    if not math.isfinite(in_gear_at_s):
        return math.nan
    t, accel, _ = evaluate_jerk(
        np.asarray(trace.time_s, dtype=float),
        np.asarray(trace.vehicle_accel_m_s2, dtype=float),
        DEFAULT_JERK,
    )
    start_s, end_s = (in_gear_at_s + w for w in SHUFFLE_WINDOW_S)
    if t.size == 0 or t[-1] < end_s - 1.0 / DEFAULT_JERK.sample_rate_hz:
        return math.nan
    window = (t >= start_s) & (t <= end_s)
    return float(np.ptp(accel[window])) if np.any(window) else math.nan


@dataclass(frozen=True)
class TipQuality:
    """How the vehicle answered a step in the driver's torque demand in gear."""

    jerk_max_m_s3: float  # max |jerk| from the step to the end of the trace
    ringing_p2p_m_s2: float  # peak-to-peak of the filtered acceleration once it first
    # reached its final value (the mean of the trace's last 0.1 s): the overshoot and ringing


def tip_quality(trace: ShiftTrace, at_s: float) -> TipQuality:
    """Jerk and ringing after a driver torque step at ``at_s`` (NaN if the trace is short)."""
    t, accel, jerk = evaluate_jerk(
        np.asarray(trace.time_s, dtype=float),
        np.asarray(trace.vehicle_accel_m_s2, dtype=float),
        DEFAULT_JERK,
    )
    after = t >= at_s
    if t.size == 0 or t[-1] - at_s < 0.3:
        return TipQuality(math.nan, math.nan)
    final = float(np.mean(accel[t >= t[-1] - 0.1]))
    start = float(accel[np.flatnonzero(after)[0]])
    rising = final >= start
    reached = np.flatnonzero(after & ((accel >= final) if rising else (accel <= final)))
    ringing = float(np.ptp(accel[reached[0] :])) if reached.size else math.nan
    return TipQuality(float(np.max(np.abs(jerk[after]))), ringing)
