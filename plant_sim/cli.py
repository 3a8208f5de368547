"""The plant's own command: the plant as CAN nodes.

It needs the simulator (the ``sim`` extra) and says so in one line where it is missing
(can_io/command_line.py). The installed ``plant-sim`` command adds the studies (the paper's
experiments, calibration, tuning) from the layer above (spring_amt_tcu/cli.py); ``main`` here
runs the plant's alone.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from can_io.command_line import Command, UserError, run_command_line

__all__ = ["COMMANDS", "DESCRIPTION", "UserError", "main"]

DESCRIPTION = (
    "Simulated EV powertrain and two-speed AMT (spring-based or cone synchronizer): offline "
    "experiments, calibration, tuning of the TCU's shift-force strategies, and the plant as "
    "CAN nodes."
)

COMMANDS: tuple[Command, ...] = (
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
