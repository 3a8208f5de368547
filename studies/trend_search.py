"""Search of the spring synchronizer's mechanism parameters for the paper's trend directions.

The paper states nine directions for Tables 3-6 (EM inertia up: t_s and jerk up; shift force
up: t_s down, jerk up; spring stiffness up: t_s up, jerk down; speed difference up: t_s down,
jerk up, and both up again when it is too large). With the shipped parameters eight hold and
t_s falls with EM inertia (docs/model-results.md, "Known deviations"). This module samples the
parameters that decide the mechanism (dog-slot offset, preload, spring damping, limiter
margin, chamfer angles, sleeve mass and damping, ring inertia, the sign of the speed
difference relative to the offset) by Latin hypercube and records, for every variant, which
directions hold and the Table 5/6 cells. It answers "is there a variant of this model in
which all nine hold, with t_s rising clearly with inertia?" with data instead of argument.

Each variant runs reduced sweeps (3 inertias, 3 forces, 2 stiffnesses, 4 speed differences;
12 engagements, about 0.1 s) so thousands of variants take minutes. Results are JSON lines,
written as they arrive.

    python -m studies.trend_search run --samples 3000 --seed 7 --out search.jsonl
    python -m studies.trend_search summary search.jsonl
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from collections import Counter
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from plant_sim.driver import RPM, run_engagement
from plant_sim.params import ParameterError, PlantParams, load_params, with_overrides
from studies.runner import Range

# "speed_difference_sign" < 0.5 runs the sweeps at -dw: the speed difference then turns the dog
# gear away from the slots instead of towards them (the mirror image of reversing the offset).
# "limiter_margin_rad" is the limiter angle beyond the dog offset (the limiter must not block
# the slots). Every other name is a parameter of plant_sim.params.
SPACE: dict[str, Range] = {
    "spring.dog_offset_fraction": Range(0.0, 1.0),
    "speed_difference_sign": Range(0.0, 1.0),
    "spring.preload_torque_nm": Range(0.0, 8.0),
    "spring.spring_damping_nm_s_rad": Range(0.01, 5.0, log=True),
    "limiter_margin_rad": Range(0.005, 0.15, log=True),
    "sleeve.chamfer_half_angle_rad": Range(0.55, 1.25),
    "sleeve.dog_chamfer_half_angle_rad": Range(0.55, 1.25),
    "sleeve.mass_kg": Range(0.5, 3.0, log=True),
    "sleeve.axial_damping_n_s_m": Range(30.0, 1000.0, log=True),
    "spring.ring_inertia_kg_m2": Range(1e-4, 5e-3, log=True),
}

# Reduced sweeps at 30 rpm / 150 N unless varied; Table 6 at J_m = 0.12 (paper_tables.csv).
INERTIAS_KG_M2 = (0.13, 0.15, 0.17)
FORCES_N = (100.0, 200.0, 300.0)
STIFFNESSES_NM_RAD = (30.0, 70.0)
SPEED_DIFFERENCES_RPM = (30.0, 60.0, 90.0, 180.0)
PAPER_T5 = {"t_s_s": (0.0966, 0.1178, 0.1304), "jerk_max_m_s3": (6.6383, 6.9772, 7.8970)}
PAPER_T6 = {"t_s_s": (0.0914, 0.0844, 0.0812), "jerk_max_m_s3": (5.9122, 6.9596, 7.7760)}
DIRECTIONS = (
    "inertia_t_s_up",
    "inertia_jerk_up",
    "force_t_s_down",
    "force_jerk_up",
    "stiffness_t_s_up",
    "stiffness_jerk_down",
    "speed_diff_t_s_down",
    "speed_diff_jerk_up",
    "speed_diff_too_large_both_up",
)


def _increasing(values: Sequence[float]) -> bool:
    return all(b > a for a, b in itertools.pairwise(values))


def _decreasing(values: Sequence[float]) -> bool:
    return all(b < a for a, b in itertools.pairwise(values))


def trend_sweeps(params: PlantParams, sign: float = 1.0) -> dict[str, Any]:
    """Run the reduced sweeps; t_s is NaN where a point did not engage."""

    def point(
        overrides: dict[str, float], dw_rpm: float = 30.0, force_n: float = 150.0
    ) -> tuple[float, float]:
        p = with_overrides(params, overrides) if overrides else params
        m = run_engagement(p, "spring", sign * dw_rpm * RPM, force_n, timeout_s=0.4).metrics
        return m.t_s_s, m.jerk_max_m_s3

    sweeps = {
        "inertia": [point({"powertrain.em_inertia_kg_m2": j}) for j in INERTIAS_KG_M2],
        "force": [point({"powertrain.em_inertia_kg_m2": 0.12}, force_n=f) for f in FORCES_N],
        "stiffness": [point({"spring.spring_stiffness_nm_rad": k}) for k in STIFFNESSES_NM_RAD],
        "speed_diff": [point({}, dw_rpm=d) for d in SPEED_DIFFERENCES_RPM],
    }
    return {
        name: {"t_s_s": [r[0] for r in rows], "jerk_max_m_s3": [r[1] for r in rows]}
        for name, rows in sweeps.items()
    }


def directions(sweeps: dict[str, Any]) -> dict[str, bool]:
    """Which of the paper's nine directions hold in ``sweeps`` (from :func:`trend_sweeps`)."""
    j, f = sweeps["inertia"], sweeps["force"]
    k, d = sweeps["stiffness"], sweeps["speed_diff"]
    ts_d, jerk_d = d["t_s_s"], d["jerk_max_m_s3"]
    return {
        "inertia_t_s_up": _increasing(j["t_s_s"]),
        "inertia_jerk_up": _increasing(j["jerk_max_m_s3"]),
        "force_t_s_down": _decreasing(f["t_s_s"]),
        "force_jerk_up": _increasing(f["jerk_max_m_s3"]),
        "stiffness_t_s_up": _increasing(k["t_s_s"]),
        "stiffness_jerk_down": _decreasing(k["jerk_max_m_s3"]),
        "speed_diff_t_s_down": ts_d[1] < ts_d[0],
        "speed_diff_jerk_up": _increasing(jerk_d[:3]),
        "speed_diff_too_large_both_up": ts_d[3] > min(ts_d[:3]) and jerk_d[3] > jerk_d[2],
    }


def cell_errors(sweeps: dict[str, Any]) -> list[float]:
    """Relative errors of the 12 Table 5/6 cells the reduced sweeps cover."""
    errors = []
    for name, paper in (("inertia", PAPER_T5), ("force", PAPER_T6)):
        for metric, measured in paper.items():
            errors += [m / p - 1.0 for m, p in zip(sweeps[name][metric], measured, strict=True)]
    return errors


def variant_params(base: PlantParams, variant: dict[str, float]) -> tuple[PlantParams, float]:
    """The parameter set and speed-difference sign of one variant (ParameterError if invalid)."""
    overrides = {k: v for k, v in variant.items() if "." in k}
    offset = overrides.get("spring.dog_offset_fraction", base.spring.dog_offset_fraction)
    margin = variant.get("limiter_margin_rad")
    if margin is not None:
        overrides["spring.limiter_angle_rad"] = offset * math.pi / base.sleeve.teeth + margin
    sign = -1.0 if variant.get("speed_difference_sign", 1.0) < 0.5 else 1.0
    return with_overrides(base, overrides), sign


def evaluate(variant: dict[str, float]) -> dict[str, Any]:
    """One variant's record: its values, and either an error, or the points that did not
    engage, or the sweeps, directions and cell errors."""
    record: dict[str, Any] = {"variant": variant}
    try:
        params, sign = variant_params(load_params(), variant)
    except ParameterError as exc:
        record["error"] = str(exc)
        return record
    sweeps = trend_sweeps(params, sign)
    record["sweeps"] = sweeps
    not_engaged = sum(not math.isfinite(t) for sweep in sweeps.values() for t in sweep["t_s_s"])
    if not_engaged:
        record["not_engaged"] = not_engaged
        return record
    dirs = directions(sweeps)
    errors = cell_errors(sweeps)
    t_s_inertia = sweeps["inertia"]["t_s_s"]
    record.update(
        directions=dirs,
        holding=sum(dirs.values()),
        inertia_t_s_rise=t_s_inertia[-1] / t_s_inertia[0] - 1.0,
        cells_within_20pct=sum(abs(e) <= 0.2 for e in errors),
        cells_rms=math.sqrt(sum(e * e for e in errors) / len(errors)),
    )
    return record


def sample_variants(samples: int, seed: int) -> list[dict[str, float]]:
    from scipy.stats import qmc

    names = list(SPACE)
    unit = qmc.LatinHypercube(d=len(names), seed=seed).random(samples)
    return [{n: SPACE[n].at(float(u)) for n, u in zip(names, row, strict=True)} for row in unit]


def summarise(records: Iterable[dict[str, Any]]) -> str:
    records = list(records)
    ok = [r for r in records if "directions" in r]
    lines = [
        f"variants {len(records)}: engaged at every point {len(ok)}, "
        f"invalid {sum('error' in r for r in records)}, "
        f"not engaged somewhere {sum('not_engaged' in r for r in records)}"
    ]
    if not ok:
        return "\n".join(lines)
    held = Counter(r["holding"] for r in ok)
    lines.append("directions holding: " + ", ".join(f"{n}: {held[n]}" for n in sorted(held)))
    failed = Counter(d for r in ok for d, holds in r["directions"].items() if not holds)
    lines.append("most often failed: " + ", ".join(f"{d} {n}" for d, n in failed.most_common()))
    all_nine = [r for r in ok if r["holding"] == len(DIRECTIONS)]
    if all_nine:
        rises = sorted(r["inertia_t_s_rise"] for r in all_nine)
        lines.append(
            f"all nine hold: {len(all_nine)}; t_s rise 0.13 -> 0.17 kg*m^2 median "
            f"{rises[len(rises) // 2]:+.1%}, max {rises[-1]:+.1%} (paper +35.0%); "
            f"with -dw {sum(r['variant'].get('speed_difference_sign', 1) < 0.5 for r in all_nine)}"
        )
    strong = [r for r in ok if r["inertia_t_s_rise"] > 0.10]
    lines.append(
        f"t_s rises > 10 % with inertia: {len(strong)}; of these stiffness_t_s_up holds in "
        f"{sum(r['directions']['stiffness_t_s_up'] for r in strong)}"
    )
    best = min(ok, key=lambda r: r["cells_rms"])
    lines.append(
        f"best Table 5/6 fit: {best['cells_within_20pct']}/12 cells within 20 %, "
        f"rms {best['cells_rms']:.1%}, {best['holding']} directions"
    )
    return "\n".join(lines)


def _read_records(path: Path) -> list[dict[str, Any]]:
    records = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}:{number}: not a JSON record ({exc.msg})") from None
        complete = ("directions", "holding", "inertia_t_s_rise", "cells_rms", "cells_within_20pct")
        if (
            not isinstance(record, dict)
            or not isinstance(record.get("variant"), dict)
            or ("directions" in record and not all(k in record for k in complete))
        ):
            raise ValueError(f"{path}:{number}: not a trend-search record")
        records.append(record)
    return records


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m studies.trend_search",
        description="Sample the spring synchronizer's mechanism parameters and record which of "
        "the paper's nine trend directions hold (docs/model.md).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run_p = sub.add_parser("run", help="evaluate sampled variants, write JSON lines")
    run_p.add_argument("--samples", type=int, default=3000, help="variants (default 3000)")
    run_p.add_argument("--seed", type=int, default=7, help="Latin hypercube seed (default 7)")
    run_p.add_argument("--out", type=Path, required=True, help="JSON-lines output file")
    run_p.add_argument("--workers", type=int, default=None, help="processes (default: all)")
    sum_p = sub.add_parser("summary", help="summarise a results file")
    sum_p.add_argument("results", type=Path)
    args = parser.parse_args(argv)
    if args.command == "summary":
        try:
            print(summarise(_read_records(args.results)))
        except (OSError, ValueError) as exc:
            print(f"trend_search: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.samples < 1 or (args.workers is not None and args.workers < 1) or args.seed < 0:
        print("trend_search: --samples and --workers must be >= 1, --seed >= 0", file=sys.stderr)
        return 2
    variants = sample_variants(args.samples, args.seed)
    try:
        out = args.out.open("w")
    except OSError as exc:
        print(f"trend_search: cannot write {args.out}: {exc}", file=sys.stderr)
        return 2
    records = []
    with out, ProcessPoolExecutor(args.workers) as pool:
        for record in pool.map(evaluate, variants, chunksize=4):
            out.write(json.dumps(record) + "\n")
            out.flush()
            records.append(record)
    print(summarise(records))
    return 0


if __name__ == "__main__":
    sys.exit(main())
