"""``tcu shift-grid``: whole-shift quality over the operating points, offline and in parallel.

Every point is one shift (up from gear 1, or down from gear 2) at a vehicle speed and driver
torque, with one synchronizer, run bus-free with the bus's timing and encoding
(:func:`cosim.offline.run_offline`); the figures are the demo's. The tooth phase the
engagement meets follows from everything before it (a millisecond more or less in any phase
turns the dog gear by a fraction of a pitch), so one run per point is one draw: ``--phases N``
runs each point with the idle gear's dog teeth at N phases across a pitch and reports the
median and the worst, as a vehicle, whose phase is random, meets them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from cosim.offline import run_offline
from cosim.quality import shift_timing, shuffle_p2p_m_s2
from cosim.run import CosimScenario
from plant_sim.nodes import ShiftEvent
from plant_sim.params import PlantParams
from tcu.config import TcuConfig

SPEEDS_M_S = (5.0, 10.0, 15.0)
TRADEOFF_SPEED_M_S = 10.0
TORQUES_NM = (20.0, 60.0, 100.0)
REQUEST_AT_S = 0.1
DURATION_S = 2.5  # the slowest shift (cone, 100 N·m) and the shuffle window after it


@dataclass(frozen=True)
class GridPoint:
    direction: str  # "up" (1 -> 2) or "down" (2 -> 1)
    vehicle_speed_m_s: float
    driver_torque_nm: float
    synchronizer: str

    def scenario(self) -> CosimScenario:
        up = self.direction == "up"
        return CosimScenario(
            synchronizer=self.synchronizer,
            initial_gear=1 if up else 2,
            vehicle_speed_m_s=self.vehicle_speed_m_s,
            driver_torque_nm=self.driver_torque_nm,
            shifts=(ShiftEvent(REQUEST_AT_S, 2 if up else 1),),
            duration_s=DURATION_S,
        )


@dataclass(frozen=True)
class GridRow:
    point: GridPoint
    dog_phase_fraction: float  # the idle gear's dog teeth behind the sleeve's, of a pitch
    engaged: bool
    jerk_max_m_s3: float
    jerk_engagement_max_m_s3: float
    t_p_s: float
    t_s_s: float
    request_to_in_gear_s: float
    shuffle_p2p_m_s2: float

    def as_dict(self) -> dict[str, Any]:
        row = asdict(self)
        row.update(row.pop("point"))
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in row.items()
        }


def grid_points(
    directions: Sequence[str] = ("up", "down"),
    speeds_m_s: Sequence[float] = SPEEDS_M_S,
    torques_nm: Sequence[float] = TORQUES_NM,
    synchronizers: Sequence[str] = ("spring", "cone"),
) -> list[GridPoint]:
    return [
        GridPoint(d, v, t, s)
        for s, d, v, t in itertools.product(synchronizers, directions, speeds_m_s, torques_nm)
    ]


def run_point(
    point: GridPoint, calibration: TcuConfig, params: PlantParams, dog_phase_fraction: float = 0.0
) -> GridRow:
    result = run_offline(
        point.scenario(), calibration, params, idle_dog_phase_fraction=dog_phase_fraction
    )
    nan = math.nan
    if not result.shifts:
        return GridRow(point, dog_phase_fraction, False, nan, nan, nan, nan, nan, nan)
    metrics = result.shifts[0][2]
    timing = shift_timing(result.phases, REQUEST_AT_S)
    shuffle = shuffle_p2p_m_s2(result.recorder.trace(), timing.in_gear_at_s)
    return GridRow(
        point,
        dog_phase_fraction,
        metrics.engaged,
        metrics.jerk_max_m_s3,
        metrics.jerk_engagement_max_m_s3,
        metrics.t_p_s,
        metrics.t_s_s,
        timing.request_to_in_gear_s,
        shuffle,
    )


def _run_one(job: tuple[GridPoint, TcuConfig, PlantParams, float]) -> GridRow:
    return run_point(*job)


def dog_phases(count: int) -> list[float]:
    """``count`` phases spread evenly over one pitch, from 0."""
    return [k / count for k in range(count)]


def run_grid(
    points: Sequence[GridPoint],
    calibration: TcuConfig,
    params: PlantParams,
    workers: int,
    phases: int = 1,
) -> list[GridRow]:
    """Each point at each of ``phases`` dog phases, in point order."""
    jobs = [(p, calibration, params, f) for p in points for f in dog_phases(phases)]
    if workers <= 1:
        return [_run_one(job) for job in jobs]
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(_run_one, jobs))


@dataclass(frozen=True)
class GridBand:
    """One point over its dog phases: how many engaged, and [min, median, max] per figure."""

    point: GridPoint
    runs: int
    engaged: int
    jerk_band_m_s3: tuple[float, float, float]
    jerk_engagement_band_m_s3: tuple[float, float, float]
    t_p_band_s: tuple[float, float, float]
    request_to_in_gear_band_s: tuple[float, float, float]
    shuffle_band_m_s2: tuple[float, float, float]

    def as_dict(self) -> dict[str, Any]:
        document = asdict(self)
        document.update(document.pop("point"))
        return {
            k: ([None if not math.isfinite(x) else x for x in v] if isinstance(v, tuple) else v)
            for k, v in document.items()
        }


def _band(values: Sequence[float]) -> tuple[float, float, float]:
    """[min, median, max] of the finite values (a run that never reached the figure: NaN);
    any NaN makes the max NaN, so a missing figure is never hidden by the others."""
    finite = sorted(v for v in values if math.isfinite(v))
    if not finite:
        return (math.nan, math.nan, math.nan)
    worst = finite[-1] if len(finite) == len(values) else math.nan
    return (finite[0], _median(finite), worst)


def bands(rows: Sequence[GridRow]) -> list[GridBand]:
    """The rows of :func:`run_grid` gathered per point, in point order."""
    by_point: dict[GridPoint, list[GridRow]] = {}
    for row in rows:
        by_point.setdefault(row.point, []).append(row)
    return [
        GridBand(
            point,
            len(mine),
            sum(r.engaged for r in mine),
            _band([r.jerk_max_m_s3 for r in mine]),
            _band([r.jerk_engagement_max_m_s3 for r in mine]),
            _band([r.t_p_s for r in mine]),
            _band([r.request_to_in_gear_s for r in mine]),
            _band([r.shuffle_p2p_m_s2 for r in mine]),
        )
        for point, mine in by_point.items()
    ]


def format_band_table(grid: Sequence[GridBand]) -> str:
    lines = [
        "sync    dir   v m/s  T N·m  engaged  jerk m/s³ med / max  eng. jerk med / max  "
        "t_p ms med  req->IN_GEAR ms med / max"
    ]

    def num(value: float, scale: float = 1.0, fmt: str = "6.2f") -> str:
        width = int(fmt.split(".")[0])
        return f"{value * scale:{fmt}}" if math.isfinite(value) else "-".rjust(width)

    for b in grid:
        p = b.point
        lines.append(
            f"{p.synchronizer:<7} {p.direction:<4} {p.vehicle_speed_m_s:6.1f} "
            f"{p.driver_torque_nm:6.0f}  {b.engaged:>3}/{b.runs:<4} "
            f"{num(b.jerk_band_m_s3[1], fmt='9.2f')} / {num(b.jerk_band_m_s3[2])}  "
            f"{num(b.jerk_engagement_band_m_s3[1], fmt='9.2f')} / "
            f"{num(b.jerk_engagement_band_m_s3[2])}  "
            f"{num(b.t_p_band_s[1], 1e3, '10.0f')}  "
            f"{num(b.request_to_in_gear_band_s[1], 1e3, '15.0f')} / "
            f"{num(b.request_to_in_gear_band_s[2], 1e3, '5.0f')}"
        )
    runs = sum(b.runs for b in grid)
    engaged = sum(b.engaged for b in grid)
    medians = [b.jerk_band_m_s3[1] for b in grid]
    worst = [b.jerk_band_m_s3[2] for b in grid]
    lines.append(
        f"{engaged} of {runs} engaged; whole-shift jerk: median of the points' medians "
        f"{_median(medians):.2f} m/s³, worst {_max(worst):.2f} m/s³; "
        f"{sum(1 for w in worst if w <= 10.0)} of {len(grid)} points at most 10 m/s³ "
        "at every phase"
    )
    return "\n".join(lines)


def _max(values: Sequence[float]) -> float:
    """The largest value; NaN if any is NaN (a point that did not complete)."""
    if any(not math.isfinite(v) for v in values):
        return math.nan
    return max(values) if values else math.nan


def format_table(rows: Sequence[GridRow]) -> str:
    lines = [
        "sync    dir   v m/s  T N·m  engaged  jerk m/s³  eng. jerk  t_p ms  req->IN_GEAR ms  "
        "shuffle m/s²"
    ]

    def num(value: float, scale: float = 1.0, fmt: str = "8.2f") -> str:
        return f"{value * scale:{fmt}}" if math.isfinite(value) else "       -"

    for r in rows:
        p = r.point
        lines.append(
            f"{p.synchronizer:<7} {p.direction:<4} {p.vehicle_speed_m_s:6.1f} "
            f"{p.driver_torque_nm:6.0f}  {'yes' if r.engaged else 'NO ':<7} "
            f"{num(r.jerk_max_m_s3, fmt='9.2f')}  {num(r.jerk_engagement_max_m_s3, fmt='9.2f')} "
            f"{num(r.t_p_s, 1e3, '7.0f')}  {num(r.request_to_in_gear_s, 1e3, '15.0f')}  "
            f"{num(r.shuffle_p2p_m_s2, fmt='12.3f')}"
        )
    finite = [r.jerk_max_m_s3 for r in rows if math.isfinite(r.jerk_max_m_s3)]
    engaged = sum(r.engaged for r in rows)
    lines.append(
        f"{engaged} of {len(rows)} engaged; whole-shift jerk max "
        f"{max(finite) if finite else math.nan:.2f} m/s³"
    )
    return "\n".join(lines)


def write_plot(grid: Sequence[GridBand], path: Path) -> None:
    """Whole-shift jerk and request -> IN_GEAR per point (median, a line up to the worst
    phase), one column per synchronizer."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    synchronizers = sorted({b.point.synchronizer for b in grid})
    fig, axes = plt.subplots(
        2, len(synchronizers), figsize=(6 * len(synchronizers), 6), squeeze=False
    )
    for column, sync in enumerate(synchronizers):
        mine = [b for b in grid if b.point.synchronizer == sync]
        labels = [
            f"{b.point.direction} {b.point.vehicle_speed_m_s:g}/{b.point.driver_torque_nm:g}"
            for b in mine
        ]
        x = range(len(mine))
        for row, (figure, title) in enumerate(
            (
                ("jerk_band_m_s3", f"{sync}: whole-shift max |jerk| (m/s³)"),
                ("request_to_in_gear_band_s", f"{sync}: request -> IN_GEAR (s)"),
            )
        ):
            medians = [getattr(b, figure)[1] for b in mine]
            above = [max(0.0, getattr(b, figure)[2] - getattr(b, figure)[1]) for b in mine]
            axes[row][column].bar(x, medians, yerr=[[0.0] * len(mine), above], capsize=2)
            axes[row][column].set_title(title)
            axes[row][column].set_xticks(list(x), labels, rotation=90, fontsize=7)
        axes[0][column].axhline(10.0, color="r", linestyle="--", linewidth=1)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _median(values: Sequence[float]) -> float:
    finite = sorted(v for v in values if math.isfinite(v))
    return finite[len(finite) // 2] if finite else math.nan
