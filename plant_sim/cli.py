"""The plant's own commands: its experiments, its calibration and the plant as CAN nodes.

Every one needs the simulator (the ``sim`` extra) and says so in one line where it is missing
(can_io/command_line.py). The installed ``plant-sim`` command adds the ones that need the TCU
as well (Table 10's controllers, ``tune``) from the layer above (cosim/cli.py); ``main`` here
runs the plant's alone.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from can_io.command_line import Command, UserError, run_command_line

__all__ = ["COMMANDS", "UserError", "main"]

DESCRIPTION = (
    "Simulated EV powertrain and two-speed AMT (spring-based or cone synchronizer): offline "
    "experiments, calibration, tuning of the TCU's shift-force strategies, and the plant as "
    "CAN nodes."
)

COMMANDS: tuple[Command, ...] = (
    Command(
        "experiment",
        "plant_sim.commands.experiment",
        "run an offline experiment of the plant: compare, stiffness, speed-diff, inertia, force "
        "(Tables 2-6)",
        simulator=True,
    ),
    Command(
        "calibrate",
        "plant_sim.commands.calibrate",
        "fit free plant parameters (scipy.optimize) to a table of measured shift results",
        simulator=True,
    ),
    Command(
        "run",
        "plant_sim.commands.run",
        "run the simulated plant as the SAC, INV, TSM and VCU nodes of the DBC on the configured "
        "bus(es), until SIGINT/SIGTERM or --duration; prints the shift KPIs at the end",
        simulator=True,
    ),
)


def main(argv: Sequence[str] | None = None) -> int:
    return run_command_line("plant-sim", DESCRIPTION, COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
