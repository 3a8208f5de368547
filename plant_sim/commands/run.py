"""``plant-sim run``: the plant as CAN nodes (SAC, INV, TSM, VCU) on the configured bus(es)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

from can_io.bus import BusOpenError
from can_io.codec import ContractError
from can_io.command_line import UserError
from can_io.lockstep import LockstepError
from can_io.service_support import in_process_bus_note
from plant_sim.nodes import PLAYABLE_NODES
from plant_sim.params import ParameterError
from plant_sim.service import (
    TIME_MODES,
    PlantService,
    PlantServiceConfigError,
    load_plant_service_config,
    with_bus_overrides,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        type=Path,
        help="plant service TOML: [buses.act]/[buses.pt], [service], [scenario] "
        "(see deploy/config/)",
    )
    parser.add_argument("--interface", help="python-can interface for both logical buses")
    parser.add_argument("--channel", help="channel for both logical buses (e.g. vcan0)")
    parser.add_argument("--bitrate", type=int, help="nominal bitrate in bit/s (default 1000000)")
    parser.add_argument(
        "--time-mode", choices=TIME_MODES, help="realtime (default) or lockstep (with tcu run)"
    )
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument(
        "--nodes",
        help=f"comma-separated nodes to play (default all: {','.join(PLAYABLE_NODES)}); leave "
        "one out to let a real ECU take its place",
    )
    parser.add_argument("--synchronizer", choices=("spring", "cone"), help="override the scenario")
    parser.add_argument("--log", type=Path, help="write the traffic as a candump -L log")
    parser.add_argument("--kpi-out", type=Path, help="write the shift KPIs as JSON")
    parser.add_argument("--json", action="store_true", help="print the KPIs as JSON")


def run(args: argparse.Namespace) -> int:
    try:
        config = load_plant_service_config(args.config)
        config = with_bus_overrides(config, args.interface, args.channel, args.bitrate)
        changes: dict[str, object] = {}
        if args.time_mode is not None:
            changes["time_mode"] = args.time_mode
        if args.duration is not None:
            changes["duration_s"] = args.duration
        if args.nodes is not None:
            changes["nodes"] = tuple(n.strip() for n in args.nodes.split(",") if n.strip())
        if args.log is not None:
            changes["log_path"] = args.log
        if args.kpi_out is not None:
            changes["kpi_path"] = args.kpi_out
        if args.synchronizer is not None:
            changes["scenario"] = replace(config.scenario, synchronizer=args.synchronizer)
        if changes:
            config = replace(config, **changes)  # type: ignore[arg-type]
        service = PlantService(config)
    except (
        PlantServiceConfigError,
        ParameterError,
        BusOpenError,
        ContractError,
        ValueError,
    ) as exc:
        raise UserError(str(exc)) from None
    buses = config.buses
    print(
        f"plant ({', '.join(config.nodes)}; {config.scenario.synchronizer} synchronizer) on "
        f"act={buses.act.interface}:{buses.act.channel} "
        f"pt={buses.pt.interface}:{buses.pt.channel}, "
        f"{config.time_mode}",
        # with --json, stdout holds the JSON document alone
        file=sys.stderr if args.json else sys.stdout,
        flush=True,
    )
    if config.time_mode == "lockstep":
        lockstep = config.lockstep
        print(
            f"waiting up to {lockstep.startup_timeout_s:g} s for the lockstep peers "
            f"{', '.join(lockstep.peers)}",
            file=sys.stderr if args.json else sys.stdout,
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
    service.write_kpis()
    results = service.shift_results()
    if args.json:
        rows = [
            {
                key: None if isinstance(value, float) and not math.isfinite(value) else value
                for key, value in {
                    "requested_at_s": r.requested_at_s,
                    "target_gear": r.target_gear,
                    **r.metrics.as_dict(),
                }.items()
            }
            for r in results
        ]  # strict JSON: a figure that does not exist (not engaged) is null, not NaN
        print(json.dumps({"shifts": rows}, indent=2, allow_nan=False))
    else:
        for r in results:
            m = r.metrics
            print(
                f"shift to gear {r.target_gear} at {r.requested_at_s:.3f} s: "
                f"engaged={m.engaged} t_s={m.t_s_s * 1e3:.1f} ms t_p={m.t_p_s * 1e3:.1f} ms "
                f"max|jerk|={m.jerk_max_m_s3:.2f} m/s^3 W={m.work_j:.3f} J"
            )
        print(
            f"stopped at {service.now_s():.3f} s; "
            f"actuator safe stops {service.nodes.safe_stop_events}"
            + (f"; fell behind real time by {service.lag_s:.3f} s" if service.lag_s > 0 else ""),
            flush=True,
        )
    return 0
