"""``plant-sim calibrate``: fit free parameters to measured shift results, print each cell."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from can_io.command_line import UserError
from studies.cluster import add_scheduler_argument, scheduler_of


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data",
        type=Path,
        default=None,
        help="measured results CSV (default: the paper's tables, studies/data/paper_tables.csv)",
    )
    parser.add_argument(
        "--params",
        type=Path,
        default=None,
        help="starting parameter TOML: the keys it sets, over the shipped set (default: the "
        'shipped set; base = "none" in the file starts from the documented defaults)',
    )
    parser.add_argument(
        "--free",
        action="append",
        default=None,
        metavar="SECTION.FIELD:LO:HI",
        help="a free parameter with bounds (repeatable; default: sleeve damping, "
        "tyre damping, half-shaft stiffness, sleeve mass)",
    )
    parser.add_argument("--max-evaluations", type=int, default=40)
    parser.add_argument(
        "--method",
        choices=("least_squares", "nelder-mead"),
        default="least_squares",
        help="optimiser (default least_squares)",
    )
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument(
        "--write", type=Path, default=None, help="write the fitted parameter set to this TOML file"
    )
    parser.add_argument(
        "--jerk-cutoff-hz",
        type=float,
        default=30.0,
        help="Butterworth low-pass cutoff of the jerk evaluation, one setting for every cell "
        "(default 30, as the experiments)",
    )
    parser.add_argument(
        "--jerk-rate-hz",
        type=float,
        default=1000.0,
        help="acceleration sample rate for jerk (default 1000)",
    )
    add_scheduler_argument(parser, "the simulations")
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="no fit: only print each cell's error for --params",
    )
    parser.add_argument(
        "--fit-phase",
        action="store_true",
        help="fit each engagement row's initial tooth phase (not printed in the paper) as a "
        "condition of the row, from its measured t_s; reported per row, never written into "
        "--write's parameters (with a fit: refitted at every evaluation)",
    )


def run(args: argparse.Namespace) -> int:
    import tomli_w

    from plant_sim.metrics import DEFAULT_JERK, JerkEvaluation
    from plant_sim.params import ParameterError, load_params, params_to_dict
    from studies import calibration as cal
    from studies import measured

    try:
        params = load_params(args.params)
        rows = measured.load_measured(args.data)
        free = [cal.parse_free(s) for s in args.free] if args.free else list(cal.DEFAULT_FREE)
    except (ParameterError, measured.DataError) as exc:
        raise UserError(str(exc)) from None
    if args.max_evaluations < 1:
        raise UserError("--max-evaluations must be >= 1")
    try:
        jerk = JerkEvaluation(
            args.jerk_rate_hz,
            args.jerk_cutoff_hz,
            DEFAULT_JERK.filter_order,
            DEFAULT_JERK.zero_phase,
        )
    except ValueError as exc:
        raise UserError(f"jerk evaluation: {exc}") from None
    t0 = time.perf_counter()
    from studies.cluster import ClusterError

    if args.report_only:
        from studies.phase_fit import fit_phases

        scheduler = scheduler_of(args.scheduler)
        try:
            phases = (
                fit_phases(params, rows, args.workers, jerk, scheduler) if args.fit_phase else None
            )
            cells = cal.evaluate(params, rows, args.workers, jerk, scheduler, phases)
        except ClusterError as exc:
            raise UserError(str(exc)) from None
        print(cal.format_report(cells, rows))
        return 0
    print(
        f"fitting {', '.join(f.name for f in free)} to "
        f"{sum(r.fit and r.runnable for r in rows)} cells"
    )
    try:
        result = cal.fit(
            params,
            rows,
            free,
            workers=args.workers,
            max_evaluations=args.max_evaluations,
            method=args.method,
            log=print,
            jerk=jerk,
            scheduler=scheduler_of(args.scheduler),
            fit_phase=args.fit_phase,
        )
    except (measured.DataError, ClusterError) as exc:
        raise UserError(str(exc)) from None
    print(
        f"rms relative error {result.cost_start:.4f} -> {result.cost_end:.4f} "
        f"({result.evaluations} evaluations, {time.perf_counter() - t0:.0f} s)"
    )
    for name, value in result.values.items():
        print(f"  {name} = {value:.6g}")
    print(cal.format_report(result.cells, rows))
    if args.write is not None:
        data = params_to_dict(result.params)
        data = {
            "meta": {
                "calibrated_by": "plant-sim calibrate",
                "data": str(args.data or "studies/data/paper_tables.csv"),
                "free": [f.name for f in free],
                "tooth_phase": "fitted per row (a condition)" if args.fit_phase else "as set",
                "rms_relative_error": result.cost_end,
            },
            **data,
        }
        try:
            args.write.write_text(tomli_w.dumps(data))
        except OSError as exc:
            raise UserError(f"cannot write {args.write}: {exc.strerror or exc}") from None
        print(f"wrote {args.write}")
    return 0
