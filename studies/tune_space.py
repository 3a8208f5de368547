"""What ``plant-sim tune`` searches: each strategy's calibration section and the bounds of its
gains, and the calibration with a candidate's gains in it."""

from __future__ import annotations

import dataclasses

from studies.runner import Range
from tcu.config import TcuConfig, config_from_mapping


def _log_range(lo: float, hi: float, log: bool = True) -> Range:
    """A searched gain's range, log-scaled unless ``log=False``."""
    return Range(lo, hi, log)


# Searched parameters per strategy: the calibration section and field, with bounds inside the
# calibration's own ranges (tcu/config.py).
_DUAL = {
    "outer_kp_m_s_per_mm": _log_range(0.005, 2.0),
    "outer_ki_m_s_per_mm_s": _log_range(1e-4, 1.0),
    "inner_kp_n_per_m_s": _log_range(100.0, 20000.0),
    "inner_ki_n_per_m": _log_range(1e-3, 1000.0),
    "velocity_limit_m_s": _log_range(0.05, 1.5),
}
TUNABLE: dict[str, tuple[str, dict[str, Range]]] = {
    "constant": ("constant", {"force_n": Range(50.0, 300.0)}),
    "pi-position": (
        "pi_position",
        {"kp_n_per_mm": _log_range(5.0, 1000.0), "ki_n_per_mm_s": _log_range(1e-3, 100.0)},
    ),
    "dual-pi": ("dual_pi", dict(_DUAL)),
    # the forces at the calibration's breakpoints, each from 0 to the force limit (searched())
    "force-profile": ("force_profile", {}),
    "fuzzy-dual-pi": (
        "fuzzy_dual_pi",
        {
            "outer_kp0_m_s_per_mm": _log_range(0.005, 2.0),
            "outer_ki0_m_s_per_mm_s": _log_range(1e-4, 1.0),
            "inner_kp_n_per_m_s": _log_range(100.0, 20000.0),
            "inner_ki_n_per_m": _log_range(1e-3, 1000.0),
            "velocity_limit_m_s": _log_range(0.05, 1.5),
            "ke_per_mm": _log_range(0.05, 3.0),
            "kec_per_mm_s": _log_range(1e-3, 0.2),
            "kup_m_s_per_mm": _log_range(1e-3, 0.5),
            "kui_m_s_per_mm_s": _log_range(1e-5, 0.01),
        },
    ),
}


def searched(strategy: str, base: TcuConfig) -> tuple[str, dict[str, Range]]:
    """The calibration section and the searched parameters of ``strategy``: :data:`TUNABLE`'s
    gains, or for ``force-profile`` one force per breakpoint of ``base``'s profile, named
    ``force_n[i]``, linear over [0, limits.shift_force_max_n]; the breakpoints stay."""
    section, bounds = TUNABLE[strategy]
    if strategy == "force-profile":
        limit_n = base.limits.shift_force_max_n
        count = len(base.strategy.force_profile.travel_mm)
        bounds = {f"force_n[{i}]": Range(0.0, limit_n) for i in range(count)}
    return section, bounds


def engaging_with(calibration: TcuConfig, strategy: str) -> TcuConfig:
    """``calibration`` with ``strategy.engage = strategy``."""
    return dataclasses.replace(
        calibration, strategy=dataclasses.replace(calibration.strategy, engage=strategy)
    )


def with_gains(calibration: TcuConfig, strategy: str, gains: dict[str, float]) -> TcuConfig:
    """``calibration`` with ``gains`` in the strategy's section (validated: TcuConfigError).
    A name ``field[i]`` sets element i of a list field."""
    document = dataclasses.asdict(calibration)
    section, _ = TUNABLE[strategy]
    table = document["strategy"][section]
    for name, value in gains.items():
        field_name, index = _element(name)
        if index is None:
            table[field_name] = value
        else:
            table[field_name] = [*table[field_name]]
            table[field_name][index] = value
    return config_from_mapping(document)


def _element(name: str) -> tuple[str, int | None]:
    """``"force_n[3]"`` -> ``("force_n", 3)``; a plain field name -> ``(name, None)``."""
    if name.endswith("]"):
        field_name, index = name[:-1].split("[")
        return field_name, int(index)
    return name, None


def gains_of_calibration(calibration: TcuConfig, strategy: str) -> dict[str, float]:
    """The searched parameters' values in ``calibration`` (names as :func:`searched`)."""
    section, bounds = searched(strategy, calibration)
    table = getattr(calibration.strategy, section)
    gains = {}
    for name in bounds:
        field_name, index = _element(name)
        value = getattr(table, field_name)
        gains[name] = float(value if index is None else value[index])
    return gains
