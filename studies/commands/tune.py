"""``plant-sim tune STRATEGY``: the command (arguments checked before the search starts); the
search is :mod:`studies.tune`."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from plant_sim.params import (
    ParameterError,
    load_params,
)
from studies.cluster import add_scheduler_argument, scheduler_of
from studies.sweep_store import ResultStore, StoreError
from studies.tune import CONDITION_RANGES, NOMINAL_SHARE, Evaluator, sample_conditions, tune
from studies.tune_report import (
    _writable,
    acceptance_report,
    acceptance_runs,
    format_report,
    write_calibration,
    write_outputs,
)
from studies.tune_space import searched
from tcu.config import STRATEGY_NAMES, TcuConfigError, load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("strategy", choices=STRATEGY_NAMES, help="the strategy to tune")
    parser.add_argument(
        "--params",
        type=Path,
        help="plant parameter TOML: the keys it sets, over the shipped set (default: the "
        "shipped set)",
    )
    parser.add_argument(
        "--tcu-config", type=Path, help="TCU calibration to start from (default: Table 9 gains)"
    )
    parser.add_argument(
        "--conditions",
        type=int,
        default=12,
        help="random conditions per candidate, besides the nominal point (default 12)",
    )
    parser.add_argument(
        "--generations", type=int, default=12, help="differential-evolution generations (12)"
    )
    parser.add_argument(
        "--population",
        type=int,
        default=6,
        help="population per searched parameter (scipy's popsize, default 6)",
    )
    parser.add_argument(
        "--nominal-share",
        type=float,
        default=NOMINAL_SHARE,
        help="the nominal point's share of the objective, in [0, 1) "
        f"(default {NOMINAL_SHARE}; 0: the random conditions alone)",
    )
    parser.add_argument("--seed", type=int, default=1, help="seed of search and conditions")
    parser.add_argument(
        "--validate",
        type=int,
        default=200,
        help="random conditions for the robustness check afterwards (default 200; 0: skip it, "
        "the nominal comparison is still reported)",
    )
    parser.add_argument("--write", type=Path, help="write the tuned TCU calibration TOML here")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="write the report JSON, the validation runs as CSV and plots (convergence, "
        "jerk and t_s over the validation conditions)",
    )
    parser.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    parser.add_argument(
        "--results",
        type=Path,
        metavar="FILE",
        help="store every shift as it finishes; rerunning with the same file resumes",
    )
    add_scheduler_argument(parser, "the shifts")
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from can_io.command_line import UserError
    from studies.cluster import ClusterError

    for flag in ("conditions", "generations", "population"):
        if getattr(args, flag) < 1:
            raise UserError(f"--{flag} must be >= 1")
    if args.validate < 0 or (args.workers is not None and args.workers < 1):
        raise UserError("--validate must be >= 0 and --workers >= 1")
    if args.seed < 0:
        raise UserError("--seed must be >= 0")
    if not 0.0 <= args.nominal_share < 1.0:  # also refuses nan
        raise UserError(f"--nominal-share must be in [0, 1), got {args.nominal_share}")
    # a long run must not end in an unwritable output: check both before it starts
    if args.write is not None and not _writable(args.write):
        raise UserError(f"cannot write {args.write} (missing directory or no permission)")
    if args.out is not None:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot create --out {args.out}: {exc.strerror or exc}") from None
    try:
        params = load_params(args.params)
        base = load_config(args.tcu_config)
        store = ResultStore(args.results) if args.results is not None else None
    except (ParameterError, TcuConfigError, StoreError) as exc:
        raise UserError(str(exc)) from None

    def say(line: str) -> None:
        if not args.json:
            print(line, flush=True)

    conditions = sample_conditions(args.conditions, args.seed)
    workers = args.workers or os.cpu_count() or 1
    bar = None
    if not args.no_progress and not args.json and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(desc=f"tune {args.strategy}", unit="shift", file=sys.stderr)
    try:
        with Evaluator(
            workers, scheduler_of(args.scheduler), store, bar.update if bar is not None else None
        ) as ev:
            nominal_part = (
                f" and the nominal point ({args.nominal_share:.0%} of the objective)"
                if args.nominal_share > 0.0
                else ""
            )
            say(
                f"tuning {args.strategy}: {len(searched(args.strategy, base)[1])} parameters, "
                f"{len(conditions)} conditions{nominal_part}, {args.generations} generations"
            )
            result = tune(
                args.strategy,
                params,
                base,
                ev,
                conditions=conditions,
                nominal_share=args.nominal_share,
                generations=args.generations,
                population=args.population,
                seed=args.seed,
                log=say,
            )
            nominal, validation = acceptance_runs(
                args.strategy,
                result.calibration,
                base,
                params,
                ev,
                validate=args.validate,
                seed=args.seed,
            )
    except (ClusterError, OSError) as exc:
        raise UserError(str(exc)) from None
    finally:
        if bar is not None:
            bar.close()
    report: dict[str, Any] = {
        "strategy": args.strategy,
        "gains": result.gains,
        "objective": result.objective,
        "start_objective": result.start_objective,
        "generations": len(result.history),
        "history": result.history,
        "candidates_evaluated": result.evaluations,
        "shifts_run": result.shifts_run,
        "seconds": round(result.elapsed_s, 1),
        "conditions": conditions,
        "nominal_share": args.nominal_share,
        "condition_ranges": CONDITION_RANGES,
    }
    report["acceptance"] = acceptance_report(nominal, validation)
    if args.write is not None:
        header = (
            f"TCU calibration tuned by `plant-sim tune {args.strategy}` "
            f"(seed {args.seed}, {len(conditions)} conditions, nominal share "
            f"{args.nominal_share:g}, {len(result.history)} generations, "
            f"population {args.population})\n"
            f"objective {result.objective['objective']:.4f} "
            f"(start {result.start_objective['objective']:.4f}); see docs/model-results.md"
        )
        try:
            write_calibration(result.calibration, args.write, header)
        except OSError as exc:
            raise UserError(f"cannot write {args.write}: {exc}") from None
    try:
        written = write_outputs(report, validation, args.out) if args.out is not None else []
    except OSError as exc:
        raise UserError(f"cannot write to {args.out}: {exc.strerror or exc}") from None
    if args.json:
        print(json.dumps(report, indent=2, default=float))
        return 0
    print(format_report(report))
    for path in written:
        print(f"  wrote {path}")
    if args.write is not None:
        print(f"  wrote {args.write} (strategy.engage = {args.strategy!r})")
    return 0
