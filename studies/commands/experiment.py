"""``plant-sim experiment NAME``: the paper's Tables 2-6 (the plant alone) and Table 10 (the
TCU's shift-force strategies in closed loop with it, studies/controllers.py), offline."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from can_io.command_line import UserError
from studies.cluster import add_scheduler_argument, scheduler_of

if TYPE_CHECKING:
    from plant_sim.metrics import JerkEvaluation
    from plant_sim.params import PlantParams

# the paper's Tables 2-6, the plant alone
PLANT_EXPERIMENTS = ("compare", "stiffness", "speed-diff", "inertia", "force")
# Table 10: the TCU's strategies on the plant
CONTROLLERS = "controllers"
# the plant experiments' options that Table 10 does not take
NOT_FOR_CONTROLLERS = ("values", "results", "scheduler", "workers", "phase_band")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", choices=(*PLANT_EXPERIMENTS, CONTROLLERS))
    parser.add_argument(
        "--params",
        type=Path,
        default=None,
        help="parameter TOML: the keys it sets, over the shipped calibrated set (default: "
        "the shipped set)",
    )
    parser.add_argument(
        "--values",
        type=str,
        default=None,
        help="comma-separated swept values replacing the table's own",
    )
    parser.add_argument("--json", action="store_true", help="print rows as JSON")
    parser.add_argument("--out", type=Path, default=None, help="write CSV and PNG plots here")
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local processes, or workers of --scheduler local (default: all cores)",
    )
    parser.add_argument(
        "--results",
        type=Path,
        default=None,
        metavar="FILE",
        help="keep every finished point in this JSON-lines file as it arrives; a rerun with "
        "the same file takes the stored points and runs only the missing ones (resume)",
    )
    add_scheduler_argument(parser, "the points")
    parser.add_argument(
        "--jerk-rate-hz",
        type=float,
        default=1000.0,
        help="acceleration sample rate for jerk (default 1000)",
    )
    parser.add_argument(
        "--jerk-cutoff-hz",
        type=float,
        default=30.0,
        help="Butterworth low-pass cutoff for jerk (default 30)",
    )
    parser.add_argument("--jerk-order", type=int, default=2, help="filter order (default 2)")
    parser.add_argument(
        "--jerk-causal", action="store_true", help="causal filter instead of zero-phase"
    )
    parser.add_argument(
        "--phase-band",
        type=int,
        default=None,
        metavar="N",
        help="also run every point at N initial tooth phases across a half pitch (2-64) and "
        "add each figure's min / median / max over them (t_s_band_s, jerk_band_m_s3): the "
        "phase is not printed in the paper and random in a vehicle",
    )
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument(
        "--tcu-config",
        type=Path,
        default=None,
        metavar="FILE",
        help="controllers only: TCU calibration TOML with the strategies' gains "
        "(default: tcu/data/tcu_default.toml, Table 9)",
    )
    parser.add_argument(
        "--fit-saturations",
        action="store_true",
        help="controllers only: fit the two limits Table 9 does not print (the PI position "
        "loop's force limit, the dual loops' allowable sleeve velocity) to the paper's W "
        "ratios, report them, and run the table with them",
    )


def experiment_inputs(args: argparse.Namespace) -> tuple[PlantParams, JerkEvaluation]:
    """The plant parameters and the jerk evaluation ``args`` ask for, checked."""
    from plant_sim.metrics import JerkEvaluation
    from plant_sim.params import ParameterError, load_params

    try:
        params = load_params(args.params)
    except ParameterError as exc:
        raise UserError(str(exc)) from None
    try:
        jerk = JerkEvaluation(
            args.jerk_rate_hz, args.jerk_cutoff_hz, args.jerk_order, not args.jerk_causal
        )
    except ValueError as exc:
        raise UserError(f"jerk evaluation: {exc}") from None
    return params, jerk


def run(args: argparse.Namespace) -> int:
    if args.name != CONTROLLERS:
        if args.tcu_config is not None:
            raise UserError("--tcu-config applies only to the controllers experiment")
        if args.fit_saturations:
            raise UserError("--fit-saturations applies only to the controllers experiment")
        return _run_plant_experiment(args)
    given = [
        "--" + name.replace("_", "-")
        for name in NOT_FOR_CONTROLLERS
        if getattr(args, name) is not None
    ]
    if given:
        raise UserError(f"{', '.join(given)} does not apply to the controllers experiment")
    params, jerk = experiment_inputs(args)
    from studies.controllers import run_experiment

    return int(run_experiment(args, params, jerk))


def _run_plant_experiment(args: argparse.Namespace) -> int:
    from plant_sim.params import ParameterError
    from studies.cluster import ClusterError
    from studies.experiment_report import format_table, write_outputs
    from studies.experiments import (
        SWEEPS,
        phase_fractions,
        point_count,
        run_sweep,
    )
    from studies.sweep_store import ResultStore, StoreError

    params, jerk = experiment_inputs(args)
    values = None
    if args.values:
        try:
            values = [float(v) for v in args.values.split(",")]
        except ValueError:
            raise UserError(
                f"--values must be comma-separated numbers, got {args.values!r}"
            ) from None
    if args.workers is not None and args.workers < 1:
        raise UserError("--workers must be >= 1")
    if args.phase_band is not None:
        if args.name == "compare":
            raise UserError(
                "--phase-band applies to the engagement experiments (stiffness, speed-diff, "
                "inertia, force), not to compare's whole shifts"
            )
        try:
            phase_fractions(args.phase_band)
        except ValueError as exc:
            raise UserError(str(exc)) from None
    store = None
    if args.results is not None:
        try:
            store = ResultStore(args.results)
        except StoreError as exc:
            raise UserError(str(exc)) from None
    sweep = SWEEPS[args.name]
    n_points = point_count(args.name, values, args.phase_band)
    bar = None
    if not args.no_progress and not args.json and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=n_points, desc=args.name, unit="pt", file=sys.stderr)
    t0 = time.perf_counter()
    try:
        outcome = run_sweep(
            args.name,
            params,
            values,
            args.workers,
            jerk,
            keep_traces=args.out is not None,
            progress=bar.update if bar is not None else None,
            store=store,
            scheduler=scheduler_of(args.scheduler),
            phase_band=args.phase_band,
        )
    except (ParameterError, ValueError, ClusterError, OSError) as exc:
        raise UserError(str(exc)) from None
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
            bar = None
        if store is not None:
            kept = store.count_on_disk()
            note = f"{kept} points kept in {args.results} (the same command resumes)"
        else:
            note = "no points kept (--results FILE keeps them)"
        print(f"plant-sim experiment: interrupted: {note}", file=sys.stderr)
        raise
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - t0
    if args.json:
        clean = [{k: _json_value(v) for k, v in row.items()} for row in outcome.rows]
        print(json.dumps(clean, indent=2))
    else:
        print(format_table(sweep, outcome.rows))
        scheduler = scheduler_of(args.scheduler)
        where = f" on the Dask cluster {scheduler}" if scheduler else ""
        runs = f", {n_points} runs" if n_points != len(outcome.rows) else ""
        print(f"  ({len(outcome.rows)} points{runs} in {elapsed:.1f} s{where})")
        if store is not None:
            ran = store.added
            print(f"  results: {args.results} ({n_points - ran} taken from it, {ran} run now)")
    if args.out is not None:
        try:
            written = write_outputs(sweep, outcome.results, outcome.rows, args.out, jerk)
        except OSError as exc:
            raise UserError(f"cannot write to {args.out}: {exc.strerror or exc}") from None
        for path in written:
            if not args.json:
                print(f"  wrote {path}")
    return 0


def _json_value(value: object) -> object:
    """NaN and infinities as null (JSON has none), inside a band's list too."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [_json_value(v) for v in value]
    return value
