"""The command-line shell both services' commands share (``tcu``, ``plant-sim``).

A command is a name, a help line and the module that defines it (``add_arguments(parser)``,
``run(args) -> int``). Only the module of the command being run is loaded, so a command's
heavy imports (the simulator's numba and scipy) cost nothing to the others and to ``--help``.
Errors the user can fix are printed as one line and exit with status 2; Ctrl-C exits 130,
SIGTERM 143.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

SIM_EXTRA_HINT = "pip install 'spring-amt-tcu[sim]'"


@dataclass(frozen=True)
class Command:
    """One subcommand: its name, the module that defines it and its help line."""

    name: str
    module: str
    help: str
    # needs the plant and the co-simulation (the ``sim`` extra), not the TCU alone
    simulator: bool = False


class UserError(Exception):
    """An error caused by input the user controls; printed without a traceback."""


class MissingSimulator(Exception):
    """A simulator command in an installation without the ``sim`` extra."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is: it ends as after Ctrl-C (worker processes
    stopped, results kept), with status 143."""


def _terminate(_signum: int, _frame: object) -> None:
    raise Terminated


# the project's own packages: one of them missing is a broken installation, not a missing extra
OWN_PACKAGES = ("can_io", "tcu", "plant_sim", "cosim")


def _missing_simulator(prog: str, command: Command, exc: ModuleNotFoundError) -> MissingSimulator:
    """``exc`` as the one-line error of a simulator command without its extra; raises ``exc``
    itself where that is not what it means."""
    top = (exc.name or "").split(".")[0]
    if not command.simulator or top in OWN_PACKAGES:
        raise exc
    return MissingSimulator(
        f"{prog} {command.name}: error: needs the simulator, which this installation lacks "
        f"({exc}): {SIM_EXTRA_HINT}"
    )


def _load(prog: str, command: Command) -> Any:
    try:
        return importlib.import_module(command.module)
    except ModuleNotFoundError as exc:
        raise _missing_simulator(prog, command, exc) from exc


def build_parser(
    prog: str, description: str, commands: Sequence[Command], argv: Sequence[str] = ()
) -> argparse.ArgumentParser:
    """Every command's help line, and the arguments of the one ``argv`` names."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    first = next((arg for arg in argv if not arg.startswith("-")), None)
    for command in commands:
        subparser = sub.add_parser(command.name, help=command.help, description=command.help)
        if command.name == first:
            module = _load(prog, command)
            module.add_arguments(subparser)
            subparser.set_defaults(_run=module.run)
    return parser


def run_command_line(
    prog: str, description: str, commands: Sequence[Command], argv: Sequence[str] | None
) -> int:
    """Parse ``argv`` (default: the process's arguments), run the command, map its ending
    to an exit status."""
    arguments = sys.argv[1:] if argv is None else list(argv)
    try:
        # the command's module loads here, for the simulator's numba and the plant: seconds
        # on a cold start, so a Ctrl-C may well land in it
        parser = build_parser(prog, description, commands, arguments)
    except KeyboardInterrupt:
        return 130
    except MissingSimulator as exc:
        print(exc, file=sys.stderr)
        return 2
    args = parser.parse_args(arguments)
    command = next(command for command in commands if command.name == args.command)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        # some commands load a dependency only where they need it
        try:
            return int(args._run(args))
        except ModuleNotFoundError as exc:
            raise _missing_simulator(prog, command, exc) from exc
    except MissingSimulator as exc:
        print(exc, file=sys.stderr)
        return 2
    except UserError as exc:
        print(f"{prog} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except Terminated:
        return 143
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # e.g. `| head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
