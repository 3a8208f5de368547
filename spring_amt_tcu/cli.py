"""The installed ``tcu`` and ``plant-sim`` commands: each package's own commands, the
co-simulation's and the studies'. This is the one module that names every layer; each command's
module is loaded only when that command runs (can_io/command_line.py)."""

from __future__ import annotations

from collections.abc import Sequence

import plant_sim.cli
import tcu.cli
from can_io.command_line import Command, run_command_line

TCU_COMMANDS: tuple[Command, ...] = (
    *tcu.cli.COMMANDS,
    Command(
        "demo",
        "cosim.demo",
        "run a 1->2 upshift (or --downshift): TCU and simulated plant in one process on "
        "python-can's virtual bus, lockstep by default; prints phases and shift KPIs",
        simulator=True,
    ),
    Command(
        "soak",
        "studies.commands.soak",
        "run many healthy shifts in a row (random operating points, request times and tooth "
        "phases, both synchronizers) on the bus-free path and report every one that does not "
        "complete",
        simulator=True,
    ),
    Command(
        "shift-grid",
        "studies.commands.shift_grid",
        "run shifts over a grid of operating points (direction, vehicle speed, driver torque, "
        "synchronizer) offline in parallel; prints whole-shift jerk, t_p, request -> IN_GEAR "
        "and shuffle per point",
        simulator=True,
    ),
)

PLANT_SIM_COMMANDS: tuple[Command, ...] = (
    Command(
        "experiment",
        "studies.commands.experiment",
        "run an offline experiment: compare, stiffness, speed-diff, inertia, force (Tables 2-6), "
        "controllers (Table 10, the TCU's shift-force strategies in closed loop)",
        simulator=True,
    ),
    Command(
        "calibrate",
        "studies.commands.calibrate",
        "fit free plant parameters (scipy.optimize) to a table of measured shift results",
        simulator=True,
    ),
    *plant_sim.cli.COMMANDS,
    Command(
        "tune",
        "studies.commands.tune",
        "tune a shift-force strategy of the TCU over a distribution of conditions "
        "(differential evolution); writes a TCU calibration TOML",
        simulator=True,
    ),
)


def tcu_main(argv: Sequence[str] | None = None) -> int:
    return run_command_line("tcu", tcu.cli.DESCRIPTION, TCU_COMMANDS, argv)


def plant_sim_main(argv: Sequence[str] | None = None) -> int:
    return run_command_line("plant-sim", plant_sim.cli.DESCRIPTION, PLANT_SIM_COMMANDS, argv)
