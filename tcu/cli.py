"""The TCU's own commands: the service and the tools that talk to it over CAN.

They load nothing of the simulator. The installed ``tcu`` command adds the co-simulation's and
the studies' (``demo``, ``soak``, ``shift-grid``) from the layer above
(spring_amt_tcu/cli.py); ``main`` here runs the TCU's alone.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from can_io.command_line import Command, UserError, run_command_line

__all__ = ["COMMANDS", "UserError", "main"]

DESCRIPTION = (
    "Transmission control unit for a two-speed EV AMT with a spring-based synchronizer. "
    "Talks to the vehicle only over CAN (dbc/)."
)

COMMANDS: tuple[Command, ...] = (
    Command(
        "run",
        "tcu.commands.run",
        "run the TCU service: CAN RX supervision, shift sequencer, controllers, output guard "
        "and cyclic TX on the configured bus(es), until SIGINT/SIGTERM or --duration",
    ),
    Command(
        "shift",
        "tcu.commands.shift",
        "request gear 1 or 2 from a running TCU by sending one TESTER_ShiftRequest frame "
        "(same as: cansend vcan0 300#02)",
    ),
    Command(
        "clear-faults",
        "tcu.commands.clear_faults",
        "clear a running TCU's latched fault code by sending one TESTER_ClearFaults frame "
        "(same as: cansend vcan0 301#01); honoured only with no shift in progress",
    ),
    Command(
        "busload",
        "tcu.commands.busload",
        "print each CAN message's bus load and the total (worst-case bit stuffing)",
    ),
)


def main(argv: Sequence[str] | None = None) -> int:
    return run_command_line("tcu", DESCRIPTION, COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
