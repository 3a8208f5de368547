"""Calibration of the driveline around the gearbox: the TCU's model of it, and how the torque
phases use it for comfort (shaped ramps, the zero-twist disengagement, active damping).

See docs/shift-quality.md for what each value does and how it was chosen."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from tcu.config_base import TcuConfigError, _num, _Section


@dataclass(frozen=True, slots=True)
class DrivelineConfig(_Section):
    """The TCU's model of the vehicle behind the gearbox (defaults: the shipped plant)."""

    SECTION: ClassVar[str] = "driveline"
    final_drive_ratio: float = _num(4.5, 1.0, 30.0, "")
    wheel_radius_m: float = _num(0.3, 0.05, 2.0, "m")
    # the mass the wheel torque accelerates (vehicle, with its rotating parts as a mass)
    vehicle_mass_kg: float = _num(1500.0, 50.0, 100_000.0, "kg")
    # EM rotor with the input shaft and its gears: what the motor torque accelerates before
    # it reaches the input shaft (the transmitted-torque estimate subtracts it)
    motor_side_inertia_kg_m2: float = _num(0.162, 0.001, 10.0, "kg·m²")


@dataclass(frozen=True, slots=True)
class TorqueShapingConfig(_Section):
    """The EM torque in the torque phases and in gear, in the vehicle's terms.

    The torque follows its goal as an S-curve: its rate is limited so that the wheel torque
    changes the vehicle's acceleration by at most ``*_jerk_max_m_s3`` (the rate therefore
    depends on the gear), and the rate itself changes within ``jerk_rise_s``.
    """

    SECTION: ClassVar[str] = "torque_shaping"
    # peak vehicle jerk of the torque reduction and restoration of a shift
    shift_jerk_max_m_s3: float = _num(5.0, 0.1, 1000.0, "m/s³")
    # peak vehicle jerk of a driver torque change in gear (tip-in, tip-out)
    in_gear_jerk_max_m_s3: float = _num(8.0, 0.1, 1000.0, "m/s³")
    # time for the torque rate to reach its limit (the S-curve's corners)
    jerk_rise_s: float = _num(0.03, 0.001, 1.0, "s")
    # the disengagement starts once the estimated torque the input shaft transmits (at the
    # motor, N·m) is within this: the shafts are unwound, the sleeve comes out unloaded
    transmitted_zero_nm: float = _num(4.0, 0.1, 100.0, "N·m")
    # and has stayed within it this long (the estimate passes zero also while ringing)
    transmitted_zero_hold_s: float = _num(0.01, 0.0, 1.0, "s")
    # bandwidth of the transmitted-torque observer on the motor speed (rad/s)
    observer_bandwidth_rad_s: float = _num(60.0, 1.0, 1000.0, "rad/s")
    # active damping: a torque against the driveline's twist rate (the motor's speed less the
    # wheels' as the vehicle speed gives it, both at the motor), in gear and in the torque
    # phases
    damping: bool = True
    damping_gain_nm_s_rad: float = _num(8.0, 0.0, 1000.0, "N·m/(rad/s)")
    damping_torque_max_nm: float = _num(40.0, 0.0, 500.0, "N·m")
    # the twist rate is washed out with this time constant (a tyre's slip, a wrong wheel
    # radius give it a steady part that is no oscillation)
    damping_washout_s: float = _num(0.3, 0.01, 10.0, "s")
    # once the reduction's S-curve is at zero the washout is this fast: a steady damping torque
    # there (a washout still biased by the last engagement's ringing) would hold the shafts
    # wound and the sleeve in gear
    damping_unload_washout_s: float = _num(0.05, 0.01, 10.0, "s")
    # and smoothed with this one (the vehicle speed comes every 10 ms in 0.01 m/s steps)
    damping_filter_s: float = _num(0.004, 0.0, 0.1, "s")
    # lash damping: a torque against the motor's speed relative to the output shaft (both at
    # the motor). In contact the two turn together and it is idle; across the dog teeth's
    # backlash, where a torque reversal lets the motor side run free, it slows the crossing
    # so the flanks meet softly (0: off)
    lash_damping_gain_nm_s_rad: float = _num(6.0, 0.0, 1000.0, "N·m/(rad/s)")
    lash_damping_torque_max_nm: float = _num(20.0, 0.0, 500.0, "N·m")

    def _check(self) -> None:
        for key in ("damping_washout_s", "damping_unload_washout_s"):
            if self.damping_filter_s >= getattr(self, key):
                raise TcuConfigError(
                    f"torque_shaping.damping_filter_s must be below torque_shaping.{key} "
                    f"({getattr(self, key):g} s)"
                )
