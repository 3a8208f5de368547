"""``tcu run``: the TCU service on the configured bus(es) until stopped."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from can_io.bus import BusOpenError
from can_io.codec import ContractError
from can_io.command_line import UserError
from can_io.lockstep import LockstepError
from can_io.service_support import in_process_bus_note
from tcu.commands.common import add_bus_options, late_run_note
from tcu.config import TcuConfigError
from tcu.service import (
    TIME_MODES,
    PhaseChange,
    ServiceConfigError,
    TcuService,
    load_service_config,
    with_bus_overrides,
)
from tcu.types import ShiftPhase


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_bus_options(parser)
    parser.add_argument(
        "--time-mode",
        choices=TIME_MODES,
        help="realtime (wall clock, default) or lockstep (with a lockstep plant-sim)",
    )
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--log", type=Path, help="write the traffic as a candump -L log")
    parser.add_argument(
        "--quiet", action="store_true", help="print only the summary at the end, no phase changes"
    )


def _report(service: TcuService) -> None:
    if service.node.phase is ShiftPhase.INIT:
        missing = service.node.missing_inputs()
        if missing:
            print(
                f"[{service.now_s():8.3f} s] waiting: no valid inputs from {', '.join(missing)}; "
                "no commands sent",
                file=sys.stderr,
                flush=True,
            )


def run(args: argparse.Namespace) -> int:
    try:
        config = load_service_config(args.config)
        config = with_bus_overrides(config, args.interface, args.channel, args.bitrate)
        overrides = {}
        if args.time_mode is not None:
            overrides["time_mode"] = args.time_mode
        if args.duration is not None:
            overrides["duration_s"] = args.duration
        if args.log is not None:
            overrides["log_path"] = args.log
        if overrides:
            from dataclasses import replace

            config = replace(config, **overrides)
    except (ServiceConfigError, TcuConfigError, BusOpenError, ContractError) as exc:
        raise UserError(str(exc)) from None

    def on_phase(change: PhaseChange) -> None:
        if not args.quiet:
            print(f"[{change.time_s:8.3f} s] phase {change.phase.name}", flush=True)

    try:
        service = TcuService(config, on_phase=on_phase, on_report=_report)
    except (BusOpenError, ContractError, ValueError) as exc:
        raise UserError(str(exc)) from None
    buses = config.buses
    print(
        f"TCU on act={buses.act.interface}:{buses.act.channel} "
        f"pt={buses.pt.interface}:{buses.pt.channel}, {config.time_mode}, strategy "
        f"{config.calibration.strategy.engage}",
        flush=True,
    )
    if config.time_mode == "lockstep":
        lockstep = config.lockstep
        print(
            f"waiting up to {lockstep.startup_timeout_s:g} s for the lockstep peers "
            f"{', '.join(lockstep.peers)}",
            flush=True,
        )
    note = in_process_bus_note(buses)
    if note is not None:
        print(note, file=sys.stderr, flush=True)
    try:
        service.run()
    except LockstepError as exc:
        raise UserError(str(exc)) from None
    finally:
        service.close()
    stats = service.scheduler.stats()
    outputs = service.node.last_outputs
    fault = outputs.fault_code.name if outputs is not None else "NONE"
    shifts = outputs.shift_count if outputs is not None else 0
    print(
        f"stopped at {service.now_s():.3f} s: phase {service.node.phase.name}, fault {fault}, "
        f"{shifts} shifts; scheduler {stats.ticks} ticks, {stats.overruns} overruns, "
        f"lateness p99 {stats.lateness_p99_s * 1e6:.0f} us, "
        f"max {stats.lateness_max_s * 1e6:.0f} us; "
        f"RX faults {service.node.rx_fault_count()} "
        f"(start-up timeouts {service.node.rx_startup_timeouts()}, not faults)"
        + (f"; lost lockstep peers {', '.join(service.lost_peers)}" if service.lost_peers else ""),
        flush=True,
    )
    if config.time_mode == "realtime":
        late = late_run_note(stats, service.node.rx_fault_count(), service.base_period_s)
        if late is not None:
            print(f"tcu run: {late}", file=sys.stderr, flush=True)
    return 0
