"""``plant-sim experiment NAME``: the plant's own experiments (Tables 2-6,
plant_sim/commands/experiment.py) and Table 10, which needs the TCU's shift-force strategies as
well (cosim/controllers.py)."""

from __future__ import annotations

import argparse
from pathlib import Path

from plant_sim.cli import UserError
from plant_sim.commands import experiment

CONTROLLERS = "controllers"
# the plant experiment's options that Table 10 does not take
NOT_FOR_CONTROLLERS = ("values", "results", "scheduler", "workers", "phase_band")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    experiment.add_arguments(parser, (*experiment.EXPERIMENT_NAMES, CONTROLLERS))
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


def run(args: argparse.Namespace) -> int:
    if args.name != CONTROLLERS:
        if args.tcu_config is not None:
            raise UserError("--tcu-config applies only to the controllers experiment")
        if args.fit_saturations:
            raise UserError("--fit-saturations applies only to the controllers experiment")
        return experiment.run(args)
    given = [
        "--" + name.replace("_", "-")
        for name in NOT_FOR_CONTROLLERS
        if getattr(args, name) is not None
    ]
    if given:
        raise UserError(f"{', '.join(given)} does not apply to the controllers experiment")
    params, jerk = experiment.experiment_inputs(args)
    from cosim.controllers import run_experiment

    return int(run_experiment(args, params, jerk))
