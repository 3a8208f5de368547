"""The EM torque for comfort: S-curve torque shaping in the vehicle's terms, an observer of
the torque the input shaft transmits and of the driveline's twist rate, and active damping.

All three are pure and stepped once per TCU cycle; see docs/shift-quality.md.
"""

from __future__ import annotations

import math

from tcu.config import TcuConfig


def torque_rate_limit_nm_s(config: TcuConfig, ratio: float, jerk_m_s3: float) -> float:
    """EM torque rate (N·m/s) at which the wheel torque through ``ratio`` changes the vehicle's
    acceleration at ``jerk_m_s3``; never above ``sequencer.torque_ramp_rate_nm_s``."""
    d = config.driveline
    wheel_rate_nm_s = jerk_m_s3 * d.vehicle_mass_kg * d.wheel_radius_m
    return min(
        config.sequencer.torque_ramp_rate_nm_s, wheel_rate_nm_s / (ratio * d.final_drive_ratio)
    )


def shift_ramp_time_s(config: TcuConfig, ratio: float, torque_nm: float) -> float:
    """How long the shift's S-curve takes between 0 and ``torque_nm`` (within the motor's
    torque) through ``ratio``: its straight part plus the two corners (s; 0 for no number)."""
    if not math.isfinite(torque_nm):
        return 0.0
    shaping = config.torque_shaping
    rate_nm_s = torque_rate_limit_nm_s(config, ratio, shaping.shift_jerk_max_m_s3)
    torque_nm = min(abs(torque_nm), config.limits.motor_torque_max_nm)
    return torque_nm / rate_nm_s + 2.0 * shaping.jerk_rise_s


class TorqueShaper:
    """A value that follows its goal as an S-curve: rate within ±``rate_max``, the rate itself
    changing at most ``rate_max / rise_s`` per second, arriving at the goal without overshoot.

    The rate limit is given on every update (it depends on the gear the torque goes through);
    the goal may jump at any time."""

    def __init__(self, rise_s: float) -> None:
        self.rise_s = rise_s
        self.value = 0.0
        self.rate = 0.0

    def reset(self, value: float) -> None:
        """Continue from ``value`` at rest."""
        self.value = value
        self.rate = 0.0

    def at(self, goal: float) -> bool:
        return self.value == goal and self.rate == 0.0

    def update(self, goal: float, rate_max: float, dt_s: float) -> float:
        accel = rate_max / self.rise_s
        error = goal - self.value
        step = accel * dt_s
        # the fastest rate from which braking at ``accel`` still stops at the goal (discrete)
        stop_rate = accel * (math.sqrt(0.25 * dt_s * dt_s + 2.0 * abs(error) / accel) - 0.5 * dt_s)
        wanted = math.copysign(min(rate_max, stop_rate), error)
        self.rate += max(-step, min(step, wanted - self.rate))
        value = self.value + self.rate * dt_s
        if (goal - value) * error <= 0.0 or (abs(error) <= step * dt_s and abs(self.rate) <= step):
            self.value = goal  # arrived (or would pass it): stop there
            self.rate = 0.0
        else:
            self.value = value
        return self.value


class DrivelineObserver:
    """What the TCU knows of the driveline beyond the gearbox, from the signals it receives.

    ``transmitted_nm``: the torque the input shaft transmits, at the motor (N·m): the reported
    EM torque less what accelerates the motor side, from a disturbance observer on the motor
    speed (corrected on each new INV_Status sample). NaN until the inverter's values are valid.
    ``twist_rate_rad_s``: how fast the driveline winds up, at the motor (rad/s): the output
    shaft's speed less the wheels' (vehicle speed / wheel radius), through the gear, washed out
    and smoothed; NaN out of gear.
    """

    def __init__(self, config: TcuConfig) -> None:
        d = config.driveline
        s = config.torque_shaping
        self.inertia_kg_m2 = d.motor_side_inertia_kg_m2
        self.final_drive_ratio = d.final_drive_ratio
        self.wheel_radius_m = d.wheel_radius_m
        self.bandwidth_rad_s = s.observer_bandwidth_rad_s
        self.washout_s = s.damping_washout_s
        self.filter_s = s.damping_filter_s
        self.speed_estimate_rad_s = math.nan
        self.transmitted_nm = math.nan
        self.sample_time_s = math.nan
        self.twist_rate_rad_s = math.nan
        self.lash_rate_rad_s = math.nan
        self._twist_mean_rad_s = math.nan
        self._ratio = math.nan

    def reset(self) -> None:
        self.speed_estimate_rad_s = math.nan
        self.transmitted_nm = math.nan
        self.sample_time_s = math.nan
        self.reset_twist()

    def reset_twist(self) -> None:
        """Forget the twist rate (out of gear, or the gear changed)."""
        self.twist_rate_rad_s = math.nan
        self.lash_rate_rad_s = math.nan
        self._twist_mean_rad_s = math.nan
        self._ratio = math.nan

    def update_transmitted(
        self,
        motor_speed_rad_s: float,
        motor_torque_nm: float,
        fresh: bool,
        now_s: float,
        dt_s: float,
    ) -> float:
        """Step the torque observer one cycle; ``fresh``: a new INV_Status sample arrived."""
        if math.isnan(self.speed_estimate_rad_s):
            if not fresh:
                return self.transmitted_nm
            self.speed_estimate_rad_s = motor_speed_rad_s
            self.transmitted_nm = motor_torque_nm  # at rest until the samples say otherwise
            self.sample_time_s = now_s
            return self.transmitted_nm
        self.speed_estimate_rad_s += (
            dt_s * (motor_torque_nm - self.transmitted_nm) / self.inertia_kg_m2
        )
        if fresh:
            # a double pole at the bandwidth, corrected once per sample interval
            interval_s = min(max(now_s - self.sample_time_s, dt_s), 0.5 / self.bandwidth_rad_s)
            self.sample_time_s = now_s
            error = motor_speed_rad_s - self.speed_estimate_rad_s
            w = self.bandwidth_rad_s
            self.speed_estimate_rad_s += min(1.0, 2.0 * w * interval_s) * error
            self.transmitted_nm -= self.inertia_kg_m2 * w * w * interval_s * error
        return self.transmitted_nm

    def update_twist(
        self,
        output_shaft_rad_s: float,
        vehicle_speed_m_s: float,
        ratio: float,
        dt_s: float,
        washout_s: float | None = None,
    ) -> float:
        """Step the twist-rate filter one cycle in the gear with ``ratio`` (``washout_s``: this
        cycle's washout time constant, default the calibration's)."""
        wheel_rad_s = vehicle_speed_m_s / self.wheel_radius_m
        raw = ratio * (output_shaft_rad_s - self.final_drive_ratio * wheel_rad_s)
        if ratio != self._ratio or math.isnan(self._twist_mean_rad_s):
            # a new gear: a driveline at rest has no twist rate (the washout takes out what a
            # tyre's slip or a wrong wheel radius adds), so the first value is oscillation
            self._ratio = ratio
            self._twist_mean_rad_s = 0.0
            self.twist_rate_rad_s = 0.0
        washout_s = self.washout_s if washout_s is None else washout_s
        self._twist_mean_rad_s += (raw - self._twist_mean_rad_s) * min(1.0, dt_s / washout_s)
        washed = raw - self._twist_mean_rad_s
        smooth = min(1.0, dt_s / self.filter_s) if self.filter_s > 0.0 else 1.0
        self.twist_rate_rad_s += (washed - self.twist_rate_rad_s) * smooth
        return self.twist_rate_rad_s

    def update_lash(
        self, motor_speed_rad_s: float, fresh: bool, output_shaft_rad_s: float, ratio: float
    ) -> float:
        """The motor's speed less the output shaft's through the gear (rad/s at the motor),
        taken when a motor speed sample arrives, beside the output shaft's speed of that
        moment (compared with a speed predicted between samples, it would carry the
        prediction's error into the damping); held in between."""
        if fresh:
            self.lash_rate_rad_s = motor_speed_rad_s - ratio * output_shaft_rad_s
        return self.lash_rate_rad_s


def lash_damping_torque_nm(config: TcuConfig, lash_rate_rad_s: float) -> float:
    """The lash damping's torque (N·m) against the motor's speed relative to the output
    shaft; 0 when off or unknown."""
    s = config.torque_shaping
    if not s.damping or not math.isfinite(lash_rate_rad_s):
        return 0.0
    torque_nm = -s.lash_damping_gain_nm_s_rad * lash_rate_rad_s
    return max(-s.lash_damping_torque_max_nm, min(s.lash_damping_torque_max_nm, torque_nm))


def damping_torque_nm(config: TcuConfig, twist_rate_rad_s: float) -> float:
    """The active damping's torque (N·m) against the twist rate; 0 when off or unknown."""
    s = config.torque_shaping
    if not s.damping or not math.isfinite(twist_rate_rad_s):
        return 0.0
    torque_nm = -s.damping_gain_nm_s_rad * twist_rate_rad_s
    return max(-s.damping_torque_max_nm, min(s.damping_torque_max_nm, torque_nm))
