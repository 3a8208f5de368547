"""``tcu shift-grid``: shifts over a grid of operating points (studies/shift_grid.py), or with
``--jerk-sweep`` the comfort-sport trade-off over them (studies/shift_tradeoff.py)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from can_io.command_line import UserError
from plant_sim.params import ParameterError, PlantParams, load_params, with_overrides
from studies.shift_grid import (
    TRADEOFF_SPEED_M_S,
    bands,
    format_band_table,
    format_table,
    grid_points,
    run_grid,
    write_plot,
)
from studies.shift_tradeoff import run_tradeoff
from tcu.config import TcuConfigError, load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", type=Path, help="TCU calibration TOML (default: tcu/data/tcu_default.toml)"
    )
    parser.add_argument(
        "--plant-params",
        type=Path,
        help="plant parameter TOML: the keys it sets, over the shipped set (default: the "
        "shipped set)",
    )
    parser.add_argument(
        "--plant-scale",
        action="append",
        default=[],
        metavar="KEY=FACTOR",
        help="scale one plant parameter (e.g. powertrain.half_shaft_stiffness_nm_rad=0.7); "
        "repeatable",
    )
    parser.add_argument(
        "--synchronizer",
        choices=("spring", "cone", "both"),
        default="both",
        help="which synchronizers to run (default both)",
    )
    parser.add_argument(
        "--workers", type=int, default=2, help="processes running points (default 2)"
    )
    parser.add_argument(
        "--phases",
        type=int,
        default=1,
        metavar="N",
        help="run every point with the idle gear's dog teeth at N phases across a pitch "
        "and report each figure's median and worst (default 1: phase 0 only)",
    )
    parser.add_argument(
        "--jerk-sweep",
        metavar="LIST",
        help="instead of the grid: the comfort-sport trade-off, the shift's torque phases at "
        "each of these vehicle jerks (torque_shaping.shift_jerk_max_m_s3, comma-separated, "
        f"m/s³) over the points at {TRADEOFF_SPEED_M_S:g} m/s, up and down",
    )
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument(
        "--out",
        type=Path,
        help="also write the rows (with --phases: and the bands) and a plot here: grid.json and "
        "grid.png (with --jerk-sweep: tradeoff.json and tradeoff.png)",
    )


def _params(args: argparse.Namespace) -> PlantParams:
    try:
        params = load_params(args.plant_params)
        overrides: dict[str, float] = {}
        for item in args.plant_scale:
            key, sep, factor_text = item.partition("=")
            if not sep:
                raise UserError(f"--plant-scale expects KEY=FACTOR, got {item!r}")
            try:
                factor = float(factor_text)
            except ValueError:
                raise UserError(
                    f"--plant-scale {key}: factor {factor_text!r} is not a number"
                ) from None
            if not (math.isfinite(factor) and factor > 0.0):
                raise UserError(f"--plant-scale {key}: factor must be > 0, got {factor_text}")
            value = params.get(key)
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise UserError(f"--plant-scale {key}: not a numeric parameter")
            overrides[key] = float(value) * factor
        return with_overrides(params, overrides) if overrides else params
    except ParameterError as exc:
        raise UserError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    if not 1 <= args.workers <= 64:
        raise UserError(f"--workers must be in [1, 64], got {args.workers}")
    if not 1 <= args.phases <= 64:
        raise UserError(f"--phases must be in [1, 64], got {args.phases}")
    try:
        calibration = load_config(args.config)
    except TcuConfigError as exc:
        raise UserError(str(exc)) from None
    params = _params(args)
    if args.out is not None:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
            probe = args.out / ".shift-grid-probe"
            probe.write_text("")
            probe.unlink()
        except OSError as exc:
            raise UserError(f"--out {args.out}: cannot write there ({exc.strerror})") from None
    synchronizers = ("spring", "cone") if args.synchronizer == "both" else (args.synchronizer,)
    if args.jerk_sweep is not None:
        return run_tradeoff(args, calibration, params, synchronizers)
    points = grid_points(synchronizers=synchronizers)
    rows = run_grid(points, calibration, params, args.workers, args.phases)
    document: dict[str, Any] = {"rows": [r.as_dict() for r in rows]}
    grid = bands(rows) if args.phases > 1 else []
    if grid:
        document["bands"] = [b.as_dict() for b in grid]
    if args.json:
        print(json.dumps(document, indent=2))
    else:
        print(format_band_table(grid) if grid else format_table(rows))
    if args.out is not None:
        (args.out / "grid.json").write_text(json.dumps(document, indent=2) + "\n")
        write_plot(grid or bands(rows), args.out / "grid.png")
    return 0
