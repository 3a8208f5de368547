"""``plant-sim experiment controllers``: the paper's Table 10 with the TCU's own controllers.

Each of the four shift-force strategies of :mod:`tcu.control.strategies` (constant force, PI
position, dual-loop PI, dual-loop fuzzy PI; gains from the TCU calibration, Table 9 by default)
drives the plant's engagement in closed loop. The conditions are those of Section 5: the sleeve
starts in neutral, the target dog gear turns 30 rpm faster than the sleeve, the EM is in torque
mode at 0 N*m, the spring stiffness is 50 N*m/rad, and there is no torque restoration.

What runs is the TCU's engagement force law, as in :class:`tcu.core.TcuCore`: the strategy
towards the engaged position, and the calibration's hold force once the sleeve is past the
engaged threshold. The loop runs at the TCU's 1 ms tick. The strategy sees the sleeve position
and velocity as SAC_Status carries them: one tick late, and rounded to the DBC resolution. The
sequencer and the output guard are not in the loop, because a Section 5 run is an engagement,
not a whole shift.

The experiment lives in the co-simulation harness because it needs both the TCU's code and the
plant. ``plant-sim experiment`` loads it by name; nothing in ``plant_sim/`` imports it.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from can_io.codec import Codec
from can_io.contract import MotorMode
from cosim.offline import TICK_S, on_the_bus
from plant_sim.driver import RPM, metric_config, trace_from_records
from plant_sim.metrics import JerkEvaluation, ShiftMetrics, ShiftTrace, compute_metrics
from plant_sim.params import PlantParams, with_overrides
from plant_sim.plant import Plant, PlantInputs
from studies.controller_saturations import (
    FittedSaturations,
    calibration_for,
    fit_saturations,
    paper_work_ratio,
)
from tcu.config import TcuConfig, TcuConfigError, load_config
from tcu.control.strategies import make_strategy

# Table 10 (50 N*m/rad, 30 rpm): t_s [s], max |jerk| [m/s^3], shift-motor work W [J]
PAPER_TABLE_10: dict[str, tuple[float, float, float]] = {
    "constant": (0.0868, 6.0816, 3.1340),
    "pi-position": (0.0888, 5.7207, 1.5774),
    "dual-pi": (0.0934, 5.1814, 0.9282),
    "fuzzy-dual-pi": (0.0962, 4.4855, 0.8063),
}
PAPER_LABELS = {
    "constant": "constant force",
    "pi-position": "PI position",
    "dual-pi": "dual-loop PI",
    "fuzzy-dual-pi": "dual-loop fuzzy PI",
}
METRICS = ("t_s_s", "jerk_max_m_s3", "work_j")
TOLERANCE = 0.25  # the acceptance band for each cell
SPEED_DIFFERENCE_RPM = 30.0
SPRING_STIFFNESS_NM_RAD = 50.0
TARGET_GEAR = 2


_CODEC: list[Codec] = []


def _codec() -> Codec:
    """One DBC codec per process (loading the DBC costs more than a whole engagement)."""
    if not _CODEC:
        _CODEC.append(Codec())
    return _CODEC[0]


@dataclass
class ControllerRun:
    strategy: str
    metrics: ShiftMetrics
    trace: ShiftTrace
    # from the first force command (t = 0) to the engaged position (NaN if never): unlike
    # t_s, it counts the time a slow start spends inside the neutral band
    command_to_engaged_s: float


def run_controller_engagement(
    strategy: str,
    params: PlantParams,
    calibration: TcuConfig,
    *,
    speed_difference_rpm: float = SPEED_DIFFERENCE_RPM,
    vehicle_speed_m_s: float = 10.0,
    timeout_s: float = 0.6,
    settle_s: float = 0.1,
    jerk: JerkEvaluation | None = None,
) -> ControllerRun:
    """One Section 5 engagement with ``strategy`` in closed loop (see the module docstring).
    Stops ``settle_s`` after the gear is engaged, or at ``timeout_s`` (t_s then NaN)."""
    codec = _codec()
    geometry = calibration.geometry
    law = make_strategy(strategy, calibration.strategy, calibration.limits.shift_force_max_n)
    target_m = geometry.sleeve_engaged_position_m  # gear 2 is at +x
    plant = Plant(
        params,
        "spring",
        initial_gear=0,
        vehicle_speed_m_s=vehicle_speed_m_s,
        speed_difference_rad_s=speed_difference_rpm * RPM,
        target_gear=TARGET_GEAR,
        record_every_s=1.0e-4,
    )
    outputs = plant.outputs()
    law.reset(outputs.sleeve_position_m, outputs.sleeve_velocity_m_s, target_m)
    engaged_at_s: float | None = None
    for _ in range(round(timeout_s / TICK_S)):
        # what the TCU received last tick: SAC_Status as the DBC carries it
        seen = on_the_bus(
            codec,
            "SAC_Status",
            {
                "SleevePosition_m": outputs.sleeve_position_m,
                "SleeveVelocity_m_s": outputs.sleeve_velocity_m_s,
            },
        )
        position_m, velocity_m_s = seen["SleevePosition_m"], seen["SleeveVelocity_m_s"]
        if abs(position_m) >= geometry.engaged_threshold_m and position_m * target_m > 0:
            force_n = math.copysign(calibration.strategy.hold_force_n, target_m)
        else:
            force_n = law.update(target_m, position_m, velocity_m_s, TICK_S)
        force_n = on_the_bus(codec, "TCU_ShiftCmd", {"ShiftForceRequest_N": force_n})[
            "ShiftForceRequest_N"
        ]
        outputs = plant.step(PlantInputs(force_n, True, MotorMode.TORQUE, 0.0, 0.0), TICK_S)
        if engaged_at_s is None and outputs.engaged_gear == TARGET_GEAR:
            engaged_at_s = outputs.time_s
        if engaged_at_s is not None and outputs.time_s >= engaged_at_s + settle_s - 1e-9:
            break
    trace = trace_from_records(plant.records())
    config = metric_config(params)
    if jerk is not None:
        config = dataclasses.replace(config, jerk=jerk)
    reached = np.flatnonzero(trace.sleeve_position_m >= config.engaged_position_m)
    command_to_engaged_s = (
        float(trace.time_s[reached[0]] - trace.time_s[0]) if reached.size else math.nan
    )
    return ControllerRun(
        strategy, compute_metrics(trace, TARGET_GEAR, config), trace, command_to_engaged_s
    )


def table_rows(runs: list[ControllerRun]) -> list[dict[str, Any]]:
    rows = []
    for run in runs:
        paper = PAPER_TABLE_10[run.strategy]
        row: dict[str, Any] = {"strategy": run.strategy, "engaged": run.metrics.engaged}
        for metric, value in zip(METRICS, paper, strict=True):
            ours = float(getattr(run.metrics, metric))
            row[metric] = ours
            row[f"paper_{metric}"] = value
            row[f"error_{metric}"] = ours / value - 1.0 if math.isfinite(ours) else math.nan
        rows.append(row)
    return rows


def orderings(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The strategies ordered by each metric (largest first), ours against the paper's."""
    out = {}
    for metric in METRICS:
        ours = sorted(rows, key=lambda r: -r[metric] if math.isfinite(r[metric]) else math.inf)
        paper = sorted(rows, key=lambda r: -r[f"paper_{metric}"])
        ours_names = [r["strategy"] for r in ours]
        paper_names = [r["strategy"] for r in paper]
        out[metric] = {"ours": ours_names, "paper": paper_names, "match": ours_names == paper_names}
    return out


def format_table(rows: list[dict[str, Any]]) -> str:
    head = (
        "Table 10: shift-force strategies (the TCU's controllers), 50 N*m/rad, 30 rpm\n"
        f"  cells within +-{TOLERANCE:.0%} of the paper are marked ok\n"
    )
    lines = [
        head,
        f"  {'strategy':>19} {'t_s [s]':>18} {'max|jerk| [m/s^3]':>22} {'W [J]':>20}",
    ]

    def cell(row: dict[str, Any], metric: str) -> str:
        ours, err = row[metric], row[f"error_{metric}"]
        if not math.isfinite(ours):
            return f"{'not engaged':>20}"
        mark = "ok" if abs(err) <= TOLERANCE else "  "
        return f"{ours:7.4f} ({err:+5.0%}) {mark} "

    for row in rows:
        cells = " ".join(cell(row, m) for m in METRICS)
        lines.append(f"  {PAPER_LABELS[row['strategy']]:>19} {cells}")
    paper_line = " ".join(
        f"{row['strategy']}: {row['paper_t_s_s']}/{row['paper_jerk_max_m_s3']}/"
        f"{row['paper_work_j']}"
        for row in rows
    )
    lines.append(f"  paper (t_s/jerk/W): {paper_line}")
    order = orderings(rows)
    for metric in ("jerk_max_m_s3", "work_j"):
        o = order[metric]
        verdict = "matches" if o["match"] else "differs from"
        lines.append(
            f"  order by {metric} (largest first): {' > '.join(o['ours'])}; "
            f"{verdict} the paper's {' > '.join(o['paper'])}"
        )
    within = sum(
        abs(row[f"error_{m}"]) <= TOLERANCE
        for row in rows
        for m in METRICS
        if math.isfinite(row[f"error_{m}"])
    )
    lines.append(f"  cells within +-{TOLERANCE:.0%}: {within}/{len(rows) * len(METRICS)}")
    return "\n".join(lines)


def format_fitted(fitted: FittedSaturations) -> str:
    return (
        "  fitted, not printed in the paper (each to one W ratio against the constant force):\n"
        f"    PI position force limit {fitted.pi_position_force_limit_n:.1f} N: W ratio "
        f"{fitted.pi_position_work_ratio:.3f} (paper {paper_work_ratio('pi-position'):.3f})\n"
        f"    allowable sleeve velocity of both dual loops {fitted.velocity_limit_m_s:.4f} m/s: "
        f"W ratio {fitted.dual_pi_work_ratio:.3f} (paper {paper_work_ratio('dual-pi'):.3f})\n"
        "    every t_s, every jerk and the fuzzy loop's W are predictions"
    )


def write_outputs(
    runs: list[ControllerRun], rows: list[dict[str, Any]], out_dir: Path
) -> list[Path]:
    """Table CSV, per-strategy trace CSVs, and PNGs like Figs. 21-31."""
    from cosim.figures import pyplot, save_figure
    from tcu.control.fuzzy import DELTA_KI_RULES, DELTA_KP_RULES, fired_rules

    plt = pyplot()

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    table = out_dir / "controllers.csv"
    with open(table, "w", newline="") as fh:
        table_writer = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        table_writer.writeheader()
        table_writer.writerows(rows)
    written.append(table)
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for run in runs:
        tr = run.trace
        path = out_dir / f"controllers_{run.strategy}_trace.csv"
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(("time_s", "sleeve_position_m", "sleeve_velocity_m_s", "shift_force_n"))
            writer.writerows(
                zip(
                    tr.time_s,
                    tr.sleeve_position_m,
                    tr.sleeve_velocity_m_s,
                    tr.shift_force_n,
                    strict=True,
                )
            )
        written.append(path)
        label = PAPER_LABELS[run.strategy]
        axes[0].plot(tr.time_s, np.asarray(tr.sleeve_position_m) * 1e3, label=label)
        axes[1].plot(tr.time_s, tr.sleeve_velocity_m_s, label=label)
        axes[2].plot(tr.time_s, tr.shift_force_n, label=label)
    axes[0].set_ylabel("sleeve x [mm]")
    axes[1].set_ylabel("sleeve velocity [m/s]")
    axes[2].set_ylabel("shift force [N]")
    axes[2].set_xlabel("time [s]")
    axes[0].legend(fontsize=8)
    axes[0].set_title("Engagement with each shift-force strategy (Figs. 21-30)", fontsize=9)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    written.append(save_figure(fig, out_dir / "controllers.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [r["work_j"] for r in rows], 0.4, label="this model")
    ax.bar(x + 0.2, [r["paper_work_j"] for r in rows], 0.4, label="paper")
    ax.set_xticks(x, [PAPER_LABELS[r["strategy"]] for r in rows], fontsize=8)
    ax.set_ylabel("shift-motor work W [J]")
    ax.set_title("Shift-motor work per strategy (Fig. 31)", fontsize=9)
    ax.legend(fontsize=8)
    written.append(save_figure(fig, out_dir / "controllers_work.png"))

    # the fuzzy outputs on the quantised domain (Figs. 28-29), centre-average defuzzified
    grid = np.linspace(-3.0, 3.0, 61)
    fig = plt.figure(figsize=(10, 4.5))
    for index, (rules, name) in enumerate(((DELTA_KP_RULES, "dKp"), (DELTA_KI_RULES, "dKi"))):
        surface = np.zeros((grid.size, grid.size))
        for i, e in enumerate(grid):
            for j, ec in enumerate(grid):
                fired = list(fired_rules(float(e), float(ec)))
                total = sum(s for _, _, s in fired)
                surface[i, j] = sum(s * float(rules[a][b]) for a, b, s in fired) / total
        ax3 = fig.add_subplot(1, 2, index + 1, projection="3d")
        ec_grid, e_grid = np.meshgrid(grid, grid)
        ax3.plot_surface(e_grid, ec_grid, surface, cmap="viridis")
        ax3.set_xlabel("e (quantised)")
        ax3.set_ylabel("de/dt (quantised)")
        ax3.set_zlabel(f"{name} (before scaling)")
    written.append(save_figure(fig, out_dir / "controllers_fuzzy_surfaces.png"))
    return written


def run_experiment(args: argparse.Namespace, params: PlantParams, jerk: JerkEvaluation) -> int:
    """``plant-sim experiment controllers``: ``args`` of :mod:`studies.commands.experiment`,
    with the plant parameters and jerk evaluation it has already read and checked."""
    from can_io.command_line import UserError

    try:
        calibration = load_config(args.tcu_config)
    except TcuConfigError as exc:
        raise UserError(str(exc)) from None
    params = with_overrides(params, {"spring.spring_stiffness_nm_rad": SPRING_STIFFNESS_NM_RAD})
    fitted = None
    if args.fit_saturations:
        try:
            fitted = fit_saturations(
                lambda name, cal: (
                    run_controller_engagement(name, params, cal, jerk=jerk).metrics.work_j
                ),
                calibration,
            )
        except ValueError as exc:
            raise UserError(f"--fit-saturations: {exc}") from None
    runs = [
        run_controller_engagement(
            name,
            params,
            calibration if fitted is None else calibration_for(name, calibration, fitted),
            jerk=jerk,
        )
        for name in PAPER_TABLE_10
    ]
    rows = table_rows(runs)
    if args.json:
        clean = [
            {
                k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in r.items()
            }
            for r in rows
        ]
        document: dict[str, Any] = {"rows": clean, "orderings": orderings(rows)}
        if fitted is not None:
            document["fitted_saturations"] = fitted.as_dict()
        print(json.dumps(document, indent=2))
    else:
        print(format_table(rows))
        if fitted is not None:
            print(format_fitted(fitted))
    if args.out is not None:
        try:
            written = write_outputs(runs, rows, args.out)
        except OSError as exc:
            raise UserError(f"cannot write to {args.out}: {exc.strerror or exc}") from None
        for path in written:
            if not args.json:
                print(f"  wrote {path}")
    if not all(r["engaged"] for r in rows):
        print("  some strategies did not engage within 0.6 s", file=sys.stderr)
        return 1
    return 0
