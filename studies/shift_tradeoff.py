"""``tcu shift-grid --jerk-sweep``: the comfort-sport trade-off, the shift's torque phases at
several vehicle jerks over the grid's points at one vehicle speed."""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from can_io.command_line import UserError
from plant_sim.params import PlantParams
from studies.shift_grid import TRADEOFF_SPEED_M_S, _median, _run_one, grid_points
from tcu.config import TcuConfig, TcuConfigError


def jerk_values(text: str) -> list[float]:
    try:
        values = [float(item) for item in text.split(",") if item.strip()]
    except ValueError:
        raise UserError(f"--jerk-sweep expects numbers separated by commas, got {text!r}") from None
    if not values:
        raise UserError("--jerk-sweep needs at least one value")
    return values


def with_shift_jerk(calibration: TcuConfig, jerk_m_s3: float) -> TcuConfig:
    try:
        shaping = dataclasses.replace(calibration.torque_shaping, shift_jerk_max_m_s3=jerk_m_s3)
    except TcuConfigError as exc:
        raise UserError(f"--jerk-sweep: {exc}") from None
    return dataclasses.replace(calibration, torque_shaping=shaping)


def run_tradeoff(
    args: argparse.Namespace,
    calibration: TcuConfig,
    params: PlantParams,
    synchronizers: Sequence[str],
) -> int:
    values = jerk_values(args.jerk_sweep)
    calibrations = [with_shift_jerk(calibration, v) for v in values]
    points = grid_points(speeds_m_s=(TRADEOFF_SPEED_M_S,), synchronizers=synchronizers)
    jobs = [(p, c, params, 0.0) for c in calibrations for p in points]
    if args.workers <= 1:
        rows = [_run_one(job) for job in jobs]
    else:
        with ProcessPoolExecutor(args.workers) as pool:
            rows = list(pool.map(_run_one, jobs))
    summary: list[dict[str, Any]] = []
    for index, value in enumerate(values):
        mine = rows[index * len(points) : (index + 1) * len(points)]
        for sync in synchronizers:
            ours = [r for r in mine if r.point.synchronizer == sync]
            summary.append(
                {
                    "shift_jerk_max_m_s3": value,
                    "synchronizer": sync,
                    "engaged": sum(r.engaged for r in ours),
                    "points": len(ours),
                    "t_p_median_s": _median([r.t_p_s for r in ours]),
                    "jerk_median_m_s3": _median([r.jerk_max_m_s3 for r in ours]),
                    "jerk_max_m_s3": max(r.jerk_max_m_s3 for r in ours),
                    "request_to_in_gear_median_s": _median([r.request_to_in_gear_s for r in ours]),
                }
            )
    if args.json:
        print(json.dumps({"tradeoff": summary, "rows": [r.as_dict() for r in rows]}, indent=2))
    else:
        print(
            "shift jerk m/s³  sync    engaged  t_p ms (median)  jerk m/s³ (median, max)  "
            "req->IN_GEAR ms (median)"
        )
        for item in summary:
            print(
                f"{item['shift_jerk_max_m_s3']:15g}  {item['synchronizer']:<7} "
                f"{item['engaged']:>3}/{item['points']:<4} {item['t_p_median_s'] * 1e3:15.0f}  "
                f"{item['jerk_median_m_s3']:10.2f} {item['jerk_max_m_s3']:10.2f}  "
                f"{item['request_to_in_gear_median_s'] * 1e3:24.0f}"
            )
    if args.out is not None:
        document = {"tradeoff": summary, "rows": [r.as_dict() for r in rows]}
        (args.out / "tradeoff.json").write_text(json.dumps(document, indent=2) + "\n")
        _write_tradeoff_plot(summary, synchronizers, args.out / "tradeoff.png")
    return 0


def _write_tradeoff_plot(
    summary: Sequence[dict[str, Any]], synchronizers: Sequence[str], path: Path
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for sync in synchronizers:
        ours = [item for item in summary if item["synchronizer"] == sync]
        ax.plot(
            [item["t_p_median_s"] for item in ours],
            [item["jerk_median_m_s3"] for item in ours],
            marker="o",
            label=sync,
        )
        for item in ours:
            ax.annotate(
                f"{item['shift_jerk_max_m_s3']:g}",
                (item["t_p_median_s"], item["jerk_median_m_s3"]),
                fontsize=7,
            )
    ax.set_xlabel("t_p, median (s)")
    ax.set_ylabel("whole-shift max |jerk|, median (m/s³)")
    ax.set_title("comfort - sport: the torque phases' vehicle jerk")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
