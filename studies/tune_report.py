"""What ``plant-sim tune`` reports: the acceptance runs of the tuned gains against the
references, the report, and the files it writes."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from plant_sim.params import (
    PlantParams,
)
from studies.tune import NOMINAL_CONDITION, Evaluator, compare, sample_conditions
from tcu.config import TcuConfig


def p95_jerk(runs: Sequence[dict[str, Any]]) -> float:
    """95th percentile of max |jerk| over ``runs``, a missed engagement counted as the worst
    (infinite) jerk: a controller cannot buy a low percentile by not engaging."""
    values = sorted(
        float(r["jerk_max_m_s3"])
        if r.get("engaged") and math.isfinite(r.get("jerk_max_m_s3", math.nan))
        else math.inf
        for r in runs
    )
    if not values:
        return math.nan
    # linear interpolation between order statistics (numpy's default), written out so an
    # infinite neighbour gives inf rather than inf - inf = nan
    position = 0.95 * (len(values) - 1)
    low, frac = int(position), position - int(position)
    if frac == 0.0 or values[low + 1] == values[low]:
        return values[low]
    return values[low] + frac * (values[low + 1] - values[low])


def acceptance_runs(
    strategy: str,
    tuned: TcuConfig,
    base: TcuConfig,
    params: PlantParams,
    evaluator: Evaluator,
    *,
    validate: int,
    seed: int,
) -> tuple[dict[str, list[dict[str, Any]]], dict[str, list[dict[str, Any]]]]:
    """The runs :func:`acceptance_report` reads: tuned, fuzzy and constant force (``base``'s
    gains) at the nominal point; tuned and fuzzy on ``validate`` random conditions drawn with
    seed ``seed + 1000`` (none and empty lists if ``validate`` is 0)."""
    nominal = compare(
        {
            "tuned": (strategy, tuned),
            "fuzzy": ("fuzzy-dual-pi", base),
            "constant": ("constant", base),
        },
        params,
        evaluator,
        [NOMINAL_CONDITION],
    )
    validation: dict[str, list[dict[str, Any]]] = {k: [] for k in nominal}
    if validate:
        validation = compare(
            {"tuned": (strategy, tuned), "fuzzy": ("fuzzy-dual-pi", base)},
            params,
            evaluator,
            sample_conditions(validate, seed + 1000),
        )
    return nominal, validation


def acceptance_report(
    nominal: dict[str, list[dict[str, Any]]], validation: dict[str, list[dict[str, Any]]]
) -> dict[str, Any]:
    """The issue's acceptance figures; the validation ones only if ``validation`` has runs."""
    tuned, fuzzy, constant = (nominal[k][0] for k in ("tuned", "fuzzy", "constant"))
    report: dict[str, Any] = {
        "nominal": {
            k: {
                m: nominal[k][0].get(m)
                for m in ("t_s_s", "command_to_engaged_s", "jerk_max_m_s3", "work_j", "engaged")
            }
            for k in nominal
        },
        "nominal_jerk_ratio_to_fuzzy": tuned["jerk_max_m_s3"] / fuzzy["jerk_max_m_s3"],
        "nominal_jerk_at_most_0.85_fuzzy": tuned["jerk_max_m_s3"] <= 0.85 * fuzzy["jerk_max_m_s3"],
        # t_s as the paper defines it, and the time from the command, which a slow start in
        # the neutral band cannot shorten
        "nominal_t_s_at_most_constant": tuned["t_s_s"] <= constant["t_s_s"]
        and tuned["command_to_engaged_s"] <= constant["command_to_engaged_s"],
        "validation_conditions": len(validation["tuned"]),
    }
    if validation["tuned"]:
        p95 = {k: p95_jerk(v) for k, v in validation.items()}
        report["validation_engaged"] = {
            k: sum(bool(r.get("engaged")) for r in v) for k, v in validation.items()
        }
        report["validation_p95_jerk"] = p95
        # the offline loop waits up to 0.6 s; the TCU's sequencer gives an engagement
        # sequencer.engage_budget_s (0.5 s by default), so a slow one matters beyond its jerk
        report["validation_slowest_engagement_s"] = {
            k: max(
                (
                    float(r["command_to_engaged_s"])
                    for r in v
                    if r.get("engaged") and math.isfinite(r.get("command_to_engaged_s", math.nan))
                ),
                default=math.nan,
            )
            for k, v in validation.items()
        }
        report["validation_p95_jerk_below_fuzzy"] = p95["tuned"] < p95["fuzzy"]
    return report


def _writable(path: Path) -> bool:
    if path.is_dir():
        return False
    if path.exists():
        return os.access(path, os.W_OK)
    parent = path.parent if str(path.parent) else Path(".")
    return parent.is_dir() and os.access(parent, os.W_OK)


def write_calibration(calibration: TcuConfig, path: Path, header: str) -> None:
    import tomli_w

    text = tomli_w.dumps(dataclasses.asdict(calibration))
    path.write_text("".join(f"# {line}\n" for line in header.splitlines()) + text)


def write_outputs(
    report: dict[str, Any], validation: dict[str, list[dict[str, Any]]], out_dir: Path
) -> list[Path]:
    import csv

    from cosim.figures import pyplot, save_figure

    plt = pyplot()

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    path = out_dir / "tune_report.json"
    path.write_text(json.dumps(report, indent=2, default=float))
    written.append(path)
    if validation.get("tuned"):
        path = out_dir / "tune_validation.csv"
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(
                ("candidate", "condition", "t_s_s", "jerk_max_m_s3", "work_j", "engaged")
            )
            for name, runs in validation.items():
                for index, r in enumerate(runs):
                    writer.writerow(
                        (name, index, r["t_s_s"], r["jerk_max_m_s3"], r["work_j"], r["engaged"])
                    )
        written.append(path)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    axes[0].plot(range(1, len(report["history"]) + 1), report["history"], marker="o")
    axes[0].set_xlabel("generation")
    axes[0].set_ylabel("best objective")
    axes[0].set_title(f"tune {report['strategy']}", fontsize=9)
    for name, runs in validation.items():
        jerk = [r["jerk_max_m_s3"] for r in runs if r.get("engaged")]
        t_s = [r["t_s_s"] for r in runs if r.get("engaged")]
        if jerk:
            axes[1].hist(jerk, bins=30, alpha=0.5, label=name)
            axes[2].hist(t_s, bins=30, alpha=0.5, label=name)
    axes[1].set_xlabel("max |jerk| [m/s^3]")
    axes[2].set_xlabel("t_s [s]")
    for ax in axes[1:]:
        ax.set_ylabel("conditions")
        ax.legend(fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    written.append(save_figure(fig, out_dir / "tune.png"))
    return written


def format_report(report: dict[str, Any]) -> str:
    o, s = report["objective"], report["start_objective"]
    lines = [
        f"tuned {report['strategy']}: objective {o['objective']:.4f} (start {s['objective']:.4f})"
        f"; jerk / fuzzy {o['jerk_ratio']:.3f}, lateness {o['lateness']:.3f}, "
        f"not engaged {o['not_engaged']:.0%}",
        f"  {report['candidates_evaluated']} candidates, {report['shifts_run']} shifts run, "
        f"{report['seconds']} s",
        "  gains: " + ", ".join(f"{k} = {v:.6g}" for k, v in report["gains"].items()),
    ]
    acc = report.get("acceptance")
    if acc:
        lines.append("  nominal point (30 rpm, shipped plant):")
        for name, m in acc["nominal"].items():
            lines.append(
                f"    {name:>8}: t_s {m['t_s_s']:.4f} s (from the command "
                f"{m['command_to_engaged_s']:.4f} s), max|jerk| {m['jerk_max_m_s3']:.3f} "
                f"m/s^3, W {m['work_j']:.3f} J"
            )
        lines.append(
            f"  jerk tuned / fuzzy {acc['nominal_jerk_ratio_to_fuzzy']:.3f} (target <= 0.85: "
            f"{'met' if acc['nominal_jerk_at_most_0.85_fuzzy'] else 'not met'}); t_s and time "
            f"from the command <= constant's: "
            f"{'met' if acc['nominal_t_s_at_most_constant'] else 'not met'}"
        )
    if acc and "validation_p95_jerk" in acc:
        p95 = acc["validation_p95_jerk"]
        lines.append(
            f"  {acc['validation_conditions']} random conditions: p95 max|jerk| tuned "
            f"{p95['tuned']:.3f}, fuzzy {p95['fuzzy']:.3f} "
            f"({'below' if acc['validation_p95_jerk_below_fuzzy'] else 'not below'}; a missed "
            "engagement counts as the worst); engaged "
            + ", ".join(f"{k} {v}" for k, v in acc["validation_engaged"].items())
            + "; slowest engagement from the command "
            + ", ".join(f"{k} {v:.3f} s" for k, v in acc["validation_slowest_engagement_s"].items())
        )
    return "\n".join(lines)
