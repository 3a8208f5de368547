"""What ``plant-sim experiment`` shows and writes of a sweep: the table, and with ``--out`` the
table's CSV, each trace's CSV and a PNG like the paper's figures."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from plant_sim.metrics import JerkEvaluation
from studies.experiments import BAND_KEYS, ROW_KEYS, PointResult, Sweep


def format_table(sweep: Sweep, rows: Sequence[dict[str, Any]]) -> str:
    head = f"{sweep.title}\n  paper: {sweep.paper_trend}\n"
    if sweep.note:
        head += f"  note: {sweep.note}\n"
    cols = (
        "t_s [s]",
        "t_p [s]",
        "max|jerk| [m/s^3]",
        "engage jerk",
        "W [J]",
        "impact [m/s]",
        "W_fric [J]",
    )
    header = [f"{c:>12}" for c in cols]
    banded = bool(rows) and "t_s_band_s" in rows[0]
    if banded:
        header += [f"{'phases engaged':>14}", f"{'t_s band [s]':>22}", f"{'jerk band':>22}"]
        head += (
            f"  band: min / median / max over {rows[0]['phase_band_phases']} initial tooth "
            "phases (a half pitch)\n"
        )
    lines = [head, f"  {'case':>14} " + " ".join(header)]
    for row in rows:
        cells = []
        for k in ROW_KEYS:
            v = row[k]
            cells.append(
                f"{v:12.4f}"
                if isinstance(v, float) and math.isfinite(v)
                else f"{'not engaged' if k == 't_s_s' else 'nan':>12}"
            )
        if banded:
            engaged = f"{row['phase_band_engaged']} of {row['phase_band_phases']}"
            cells.append(f"{engaged:>14}")
            cells.extend(_format_band(row[key]) for key in BAND_KEYS)
        lines.append(f"  {row['label']:>14} " + " ".join(cells))
    return "\n".join(lines)


def _format_band(values: Sequence[float]) -> str:
    if not all(math.isfinite(v) for v in values):
        return f"{'none engaged':>22}"
    return f"{values[0]:>6.4f} {values[1]:>6.4f} {values[2]:>6.4f}".rjust(22)


def write_outputs(
    sweep: Sweep,
    results: Sequence[PointResult],
    rows: Sequence[dict[str, Any]],
    out_dir: Path,
    jerk: JerkEvaluation,
) -> list[Path]:
    """CSV of the table, CSV of each trace, and a PNG like the paper's figures."""
    from plant_sim.metrics import evaluate_jerk

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    table_path = out_dir / f"{sweep.name}.csv"
    with open(table_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    written.append(table_path)
    from cosim.figures import pyplot, save_figure

    plt = pyplot()

    fig, axes = plt.subplots(4, 1, figsize=(8, 11), sharex=True)
    for r in results:
        tr = r.trace
        if tr is None:
            continue
        tag = r.spec.label.replace(" ", "_").replace("*", "").replace("/", "_")
        trace_path = out_dir / f"{sweep.name}_{tag}_trace.csv"
        cols = {
            "time_s": tr.time_s,
            "sleeve_position_m": tr.sleeve_position_m,
            "sleeve_velocity_m_s": tr.sleeve_velocity_m_s,
            "shift_force_n": tr.shift_force_n,
            "motor_speed_rad_s": tr.motor_speed_rad_s,
            "output_shaft_speed_rad_s": tr.output_shaft_speed_rad_s,
            "vehicle_accel_m_s2": tr.vehicle_accel_m_s2,
            "sync_stage": tr.sync_stage,
            "spring_torque_nm": tr.spring_torque_nm,
            "speed_difference_rad_s": tr.speed_difference_rad_s,
        }
        step = max(1, len(tr.time_s) // 5000)
        with open(trace_path, "w", newline="") as fh:
            trace_writer = csv.writer(fh)
            trace_writer.writerow(cols.keys())
            arrays = [np.asarray(c)[::step] for c in cols.values()]
            trace_writer.writerows(zip(*arrays, strict=True))
        written.append(trace_path)
        t_j, a_f, jerk_arr = evaluate_jerk(tr.time_s, tr.vehicle_accel_m_s2, jerk)
        axes[0].plot(tr.time_s, np.asarray(tr.sleeve_position_m) * 1e3, label=r.spec.label)
        axes[1].plot(tr.time_s, tr.speed_difference_rad_s, label=r.spec.label)
        axes[2].plot(t_j, a_f, label=r.spec.label)
        axes[3].plot(t_j, jerk_arr, label=r.spec.label)
    axes[0].set_ylabel("sleeve x [mm]")
    axes[1].set_ylabel("dog - sleeve speed [rad/s]")
    axes[2].set_ylabel("vehicle accel [m/s^2]")
    axes[3].set_ylabel("vehicle jerk [m/s^3]")
    axes[3].set_xlabel("time [s]")
    axes[0].legend(fontsize=8)
    axes[0].set_title(
        sweep.title + f"\n(jerk: {jerk.sample_rate_hz:g} Hz, Butterworth "
        f"{jerk.filter_order} @ {jerk.cutoff_hz:g} Hz, "
        f"{'zero-phase' if jerk.zero_phase else 'causal'})",
        fontsize=9,
    )
    for ax in axes:
        ax.grid(True, alpha=0.3)
    written.append(save_figure(fig, out_dir / f"{sweep.name}.png"))
    return written
