"""The shift-force strategies' calibration sections (paper Section 5, Table 9), and the names
the calibration chooses them by; part of the TCU's calibration (:mod:`tcu.config`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from tcu.config_base import TcuConfigError, _choice, _num, _numbers, _Section


@dataclass(frozen=True, slots=True)
class ConstantForceConfig(_Section):
    """Constant shift force (Table 9: 250 N)."""

    SECTION: ClassVar[str] = "strategy.constant"
    force_n: float = _num(250.0, 0.0, 2000.0, "N")
    # no force once |target - x| is below this
    deadband_m: float = _num(0.0, 0.0, 0.005, "m")


@dataclass(frozen=True, slots=True)
class PiPositionConfig(_Section):
    """PI position control (Table 9: Kp 120, Ki 0.029; read as N/mm and N/(mm·s))."""

    SECTION: ClassVar[str] = "strategy.pi_position"
    kp_n_per_mm: float = _num(120.0, 0.0, 1e5, "N/mm")
    ki_n_per_mm_s: float = _num(0.029, 0.0, 1e5, "N/(mm·s)")


@dataclass(frozen=True, slots=True)
class DualPiConfig(_Section):
    """Dual-loop PI (Table 9): outer mm -> m/s, inner m/s -> N."""

    SECTION: ClassVar[str] = "strategy.dual_pi"
    outer_kp_m_s_per_mm: float = _num(0.066, 0.0, 100.0, "(m/s)/mm")
    outer_ki_m_s_per_mm_s: float = _num(0.001, 0.0, 100.0, "(m/s)/(mm·s)")
    inner_kp_n_per_m_s: float = _num(2000.0, 0.0, 1e6, "N/(m/s)")
    inner_ki_n_per_m: float = _num(0.1, 0.0, 1e6, "N/m")
    velocity_limit_m_s: float = _num(0.5, 0.001, 10.0, "m/s")


@dataclass(frozen=True, slots=True)
class DisengageDualPiConfig(DualPiConfig):
    """The disengagement's own dual-loop PI (``strategy.disengage = "dual-pi"``).

    Out of the dogs the sleeve moves free, with no synchronizer to damp it: an inner gain of
    Table 9's 2000 N/(m/s) on a 1.4 kg sleeve behind a 3 ms actuator lag and 1 ms samples
    limit-cycles (about 90 Hz, ±200 N) and the sleeve rattles between the rings; 600 N/(m/s)
    leaves it room on both sides (500-800 settle every soak episode, 1200 does not)."""

    SECTION: ClassVar[str] = "strategy.disengage_dual_pi"
    inner_kp_n_per_m_s: float = _num(600.0, 0.0, 1e6, "N/(m/s)")


@dataclass(frozen=True, slots=True)
class FuzzyDualPiConfig(_Section):
    """Dual-loop fuzzy PI (Table 9, tables 7/8): outer gains Kp0 + ΔKp, Ki0 + ΔKi.

    e (mm) and de/dt (mm/s) are quantised onto {-3..3} by ``ke_per_mm`` and ``kec_per_mm_s``;
    the defuzzified outputs (on {-3..3}) are scaled by ``kup`` and ``kui``.
    """

    SECTION: ClassVar[str] = "strategy.fuzzy_dual_pi"
    outer_kp0_m_s_per_mm: float = _num(0.05, 0.0, 100.0, "(m/s)/mm")
    outer_ki0_m_s_per_mm_s: float = _num(0.001, 0.0, 100.0, "(m/s)/(mm·s)")
    inner_kp_n_per_m_s: float = _num(2000.0, 0.0, 1e6, "N/(m/s)")
    inner_ki_n_per_m: float = _num(0.1, 0.0, 1e6, "N/m")
    velocity_limit_m_s: float = _num(0.5, 0.001, 10.0, "m/s")
    ke_per_mm: float = _num(3.0 / 8.5, 1e-6, 1e3, "1/mm")
    kec_per_mm_s: float = _num(3.0 / 200.0, 1e-6, 1e3, "1/(mm/s)")
    kup_m_s_per_mm: float = _num(0.01, 0.0, 100.0, "(m/s)/mm")
    kui_m_s_per_mm_s: float = _num(0.0003, 0.0, 100.0, "(m/s)/(mm·s)")


@dataclass(frozen=True, slots=True)
class ForceProfileConfig(_Section):
    """Force scheduled on the measured sleeve travel (not from the paper).

    ``travel_mm`` is the sleeve's distance from neutral towards the target gear, ``force_n``
    the force pushing towards it at each breakpoint; between breakpoints the force is
    interpolated linearly, beyond the ends it stays at the end values. The defaults push a
    constant 250 N (Table 9's constant force); ``plant-sim tune force-profile`` shapes it. The
    breakpoints are denser where the shipped synchronizer has its contacts (ring chamfers from
    1.1 mm, guide hole at 3.5 mm, dog slots at 8 mm, end stop at 10 mm). A sleeve blocked for
    ``stall_time_s`` (longer than the shipped plant's waits on the chamfers, about 25 ms at
    30 rpm) is pushed with at least ``stall_force_n``, the default force limit.
    """

    SECTION: ClassVar[str] = "strategy.force_profile"
    travel_mm: tuple[float, ...] = _numbers(
        (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.3, 3.6, 4.0, 4.5, 5.0, 5.5, 6.0, 7.0, 8.0, 9.0, 10.0),
        0.0,
        30.0,
        "mm",
    )
    force_n: tuple[float, ...] = _numbers((250.0,) * 18, 0.0, 2000.0, "N")
    # stall boost: the force is at least stall_force_n once the travel has not passed its
    # furthest point by stall_advance_mm for stall_time_s, until it does (0 N: off)
    stall_time_s: float = _num(0.04, 0.001, 1.0, "s")
    stall_force_n: float = _num(300.0, 0.0, 2000.0, "N")
    stall_advance_mm: float = _num(0.05, 0.001, 5.0, "mm")

    def _check(self) -> None:
        if len(self.travel_mm) < 2:
            raise TcuConfigError(
                f"{self.SECTION}.travel_mm needs at least 2 breakpoints, got {len(self.travel_mm)}"
            )
        if len(self.force_n) != len(self.travel_mm):
            raise TcuConfigError(
                f"{self.SECTION}.force_n has {len(self.force_n)} values; travel_mm has "
                f"{len(self.travel_mm)} breakpoints (one force per breakpoint)"
            )
        for i in range(1, len(self.travel_mm)):
            if not self.travel_mm[i] > self.travel_mm[i - 1]:
                raise TcuConfigError(
                    f"{self.SECTION}.travel_mm must increase strictly; "
                    f"travel_mm[{i}] = {self.travel_mm[i]:g} follows {self.travel_mm[i - 1]:g}"
                )


STRATEGY_NAMES: tuple[str, ...] = (
    "constant",
    "pi-position",
    "dual-pi",
    "fuzzy-dual-pi",
    "force-profile",
)
# the profile is laid out from neutral towards a gear: it has no meaning for a stroke to neutral
DISENGAGE_STRATEGY_NAMES: tuple[str, ...] = tuple(n for n in STRATEGY_NAMES if n != "force-profile")


@dataclass(frozen=True, slots=True)
class StrategyConfig(_Section):
    """Shift-force strategies for engagement and disengagement, with per-strategy gains."""

    SECTION: ClassVar[str] = "strategy"
    engage: str = _choice("fuzzy-dual-pi", STRATEGY_NAMES)
    disengage: str = _choice("dual-pi", DISENGAGE_STRATEGY_NAMES)
    # once the sleeve is beyond the engaged threshold (end of ENGAGE, TORQUE_RESTORE) it is
    # held against the end stop with this constant force instead of the engage strategy: a
    # position loop at the end stop would pull a bouncing sleeve back out of the gear
    hold_force_n: float = _num(50.0, 0.0, 500.0, "N")
    constant: ConstantForceConfig = field(default_factory=ConstantForceConfig)
    pi_position: PiPositionConfig = field(default_factory=PiPositionConfig)
    dual_pi: DualPiConfig = field(default_factory=DualPiConfig)
    disengage_dual_pi: DisengageDualPiConfig = field(default_factory=DisengageDualPiConfig)
    fuzzy_dual_pi: FuzzyDualPiConfig = field(default_factory=FuzzyDualPiConfig)
    force_profile: ForceProfileConfig = field(default_factory=ForceProfileConfig)
