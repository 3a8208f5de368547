"""The ``tcu`` command line: one subcommand per module in :mod:`tcu.commands`.

Each command module exposes ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
Errors the user can fix (bad config, missing bus) are printed as one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from collections.abc import Sequence

# Modules listed here are loaded lazily so that `tcu --help` stays fast.
COMMAND_MODULES: tuple[str, ...] = (
    "tcu.commands.run",
    "tcu.commands.shift",
    "tcu.commands.clear_faults",
    "cosim.demo",  # needs the plant as well: lives in the co-simulation harness
    "cosim.soak_command",
    "cosim.shift_grid",
    "tcu.commands.busload",
)


class UserError(Exception):
    """An error caused by input the user controls; printed without a traceback."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tcu",
        description="Transmission control unit for a two-speed EV AMT with a spring-based "
        "synchronizer. Talks to the vehicle only over CAN (dbc/).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module_name in COMMAND_MODULES:
        module = importlib.import_module(module_name)
        command = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(command)
        command.set_defaults(_run=module.run)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is: it ends as after Ctrl-C (worker processes
    stopped, results kept), with status 143."""


def _terminate(_signum: int, _frame: object) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    try:
        # the commands' modules load here, numba and the plant among them: seconds on a
        # cold start, so a Ctrl-C may well land in it
        parser = build_parser()
    except KeyboardInterrupt:
        return 130
    args = parser.parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(args._run(args))
    except UserError as exc:
        print(f"tcu {args.command}: error: {exc}", file=sys.stderr)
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


if __name__ == "__main__":
    sys.exit(main())
