"""``tcu soak``: the healthy soak (:mod:`studies.soak`) from the command line.

Registered as a subcommand of the ``tcu`` command line; it lives here because it needs both
sides (they meet only through the bus-free path's I/O types, as on the bus).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path
from typing import Any

from can_io.command_line import UserError
from plant_sim.params import ParameterError, load_params, params_to_dict
from studies.cluster import ClusterError, add_scheduler_argument, scheduler_of
from studies.soak import (
    DELAY_RANGE_S,
    DRIVER_TORQUE_RANGE_NM,
    VEHICLE_SPEED_RANGE_M_S,
    SoakItem,
    SoakSettings,
    run_episode,
    run_soak,
    summarise,
)
from studies.sweep_store import ResultStore, StoreError
from tcu.config import STRATEGY_NAMES, TcuConfigError, load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = (
        f"Each episode starts in a random gear at {VEHICLE_SPEED_RANGE_M_S[0]:g}-"
        f"{VEHICLE_SPEED_RANGE_M_S[1]:g} m/s with {DRIVER_TORQUE_RANGE_NM[0]:g}-"
        f"{DRIVER_TORQUE_RANGE_NM[1]:g} N·m of driver torque and shifts up and down, each "
        f"request {DELAY_RANGE_S[0]:g}-{DELAY_RANGE_S[1]:g} s after the last IN_GEAR. "
        "Exit status 0 when every shift completed, 1 otherwise."
    )
    parser.add_argument(
        "--shifts", type=int, default=1000, metavar="N", help="shifts in all (default 1000)"
    )
    parser.add_argument(
        "--per-episode",
        type=int,
        default=4,
        metavar="K",
        help="shifts per episode, one simulation each (default 4)",
    )
    parser.add_argument(
        "--synchronizer",
        choices=("both", "spring", "cone"),
        default="both",
        help="both (default: even seeds spring, odd seeds cone), spring or cone",
    )
    parser.add_argument(
        "--seed", type=int, default=0, metavar="S", help="seed of the first episode (default 0)"
    )
    parser.add_argument(
        "--replay",
        type=int,
        default=None,
        metavar="SEED",
        help="run only the episode of SEED and print each of its shifts",
    )
    parser.add_argument(
        "--strategy",
        choices=STRATEGY_NAMES,
        default=None,
        help="engagement shift-force strategy (default: the calibration's)",
    )
    parser.add_argument("--config", type=Path, help="TCU calibration TOML (default: shipped)")
    parser.add_argument(
        "--plant-params",
        type=Path,
        help="plant parameter TOML: the keys it sets, over the shipped set (default: the "
        "shipped set)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        metavar="W",
        help="worker processes (default: one per CPU)",
    )
    add_scheduler_argument(parser, "the episodes")
    parser.add_argument(
        "--results",
        type=Path,
        help="keep each finished episode in this JSON-lines file; a rerun resumes from it",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def _check(args: argparse.Namespace) -> None:
    if args.shifts < 1:
        raise UserError(f"--shifts must be at least 1, got {args.shifts}")
    if not 1 <= args.per_episode <= 100:
        raise UserError(f"--per-episode must be in [1, 100], got {args.per_episode}")
    if args.workers < 1:
        raise UserError(f"--workers must be at least 1, got {args.workers}")
    if args.seed < 0 or (args.replay is not None and args.replay < 0):
        raise UserError("seeds must be 0 or more")
    if args.results is not None and args.replay is None:
        try:  # before the long run, not after its first episode
            with open(args.results, "a"):
                pass
        except OSError as exc:
            raise UserError(f"cannot write --results {args.results}: {exc.strerror}") from None


def _replay_command(args: argparse.Namespace, seed: int) -> str:
    parts = ["tcu soak", f"--replay {seed}", f"--per-episode {args.per_episode}"]
    if args.synchronizer != "both":
        parts.append(f"--synchronizer {args.synchronizer}")
    for flag, value in (
        ("--strategy", args.strategy),
        ("--config", args.config),
        ("--plant-params", args.plant_params),
    ):
        if value is not None:
            parts.append(f"{flag} {value}")
    return " ".join(parts)


def _print_summary(summary: dict[str, Any], args: argparse.Namespace) -> None:
    rate = summary["success_rate"]
    print(
        f"healthy soak: {summary['completed']} of {summary['shifts']} shifts completed "
        f"({100.0 * rate:.2f} %)"
    )
    print(
        f"  engaged {summary['engaged']}, ENGAGE_TIMEOUT {summary['engage_timeouts']}, "
        f"latched faults {summary['latched_faults']}, SAFE_NEUTRAL {summary['safe_neutral']}, "
        f"FAULT_LATCHED {summary['fault_latched']}"
    )
    print(
        f"  tooth butts resolved: {summary['tooth_butts']} "
        f"(in {summary['shifts_with_a_tooth_butt']} shifts)"
    )
    for name, figures in summary["by_synchronizer"].items():
        print(f"  {name} ({figures['shifts']} shifts)        p50      p95      max")
        for label, key, scale, unit in (
            ("t_s engaging time", "t_s_s", 1000.0, "ms"),
            ("engagement jerk", "jerk_engagement_m_s3", 1.0, "m/s^3"),
            ("request -> IN_GEAR", "request_to_in_gear_s", 1000.0, "ms"),
        ):
            values = figures[key]
            if values["p50"] is None:
                continue
            cells = "".join(f"{values[p] * scale:9.1f}" for p in ("p50", "p95", "max"))
            print(f"    {label:20s}{cells}  {unit}")
    for failure in summary["failures"]:
        print(
            f"  FAILED seed {failure['seed']} ({failure['synchronizer']}), shift to gear "
            f"{failure['gear']} requested at {failure['at_s']:.3f} s: {failure['reason']}; "
            f"replay: {_replay_command(args, failure['seed'])}"
        )


def run(args: argparse.Namespace) -> int:
    _check(args)
    try:
        calibration = dataclasses.asdict(load_config(args.config))
        params = params_to_dict(load_params(args.plant_params))
    except (TcuConfigError, ParameterError) as exc:
        raise UserError(str(exc)) from None
    settings = SoakSettings(
        shifts=args.shifts if args.replay is None else args.per_episode,
        shifts_per_episode=args.per_episode,
        synchronizer=args.synchronizer,
        first_seed=args.seed if args.replay is None else args.replay,
        strategy=args.strategy,
    )
    if args.replay is not None:
        record = run_episode(SoakItem(settings.episode(0), calibration, params, args.strategy))
        records = [record]
        episode = settings.episode(0)
        print(
            f"episode {episode.seed}: {episode.synchronizer} synchronizer, gear "
            f"{episode.initial_gear} at {episode.vehicle_speed_m_s:.2f} m/s, driver torque "
            f"{episode.driver_torque_nm:.1f} N·m, idle dog phase "
            f"{episode.idle_dog_phase_fraction:.3f}"
        )
        for shift in record["shifts"]:
            print(f"  {json.dumps(shift)}")
    else:
        store = None
        if args.results is not None:
            try:
                store = ResultStore(args.results)
            except StoreError as exc:
                raise UserError(str(exc)) from None
        done = [0]

        def progress(count: int) -> None:
            done[0] += count
            if sys.stderr.isatty():
                print(f"\r{done[0]}/{settings.episodes} episodes", end="", file=sys.stderr)

        try:
            records = run_soak(
                settings,
                calibration,
                params,
                workers=args.workers,
                scheduler=scheduler_of(args.scheduler),
                store=store,
                progress=progress,
            )
        except (ClusterError, OSError) as exc:
            raise UserError(str(exc)) from None
        except KeyboardInterrupt:
            ran = done[0]
            if sys.stderr.isatty() and ran:
                print(file=sys.stderr)
            done[0] = 0  # the progress line is ended
            if store is not None:
                kept = store.count_on_disk()
                note = f"{kept} episodes kept in {args.results} (the same command resumes)"
            else:
                note = f"{ran} episodes run, not kept (--results FILE keeps them)"
            print(f"tcu soak: interrupted: {note}", file=sys.stderr)
            raise
        finally:
            if sys.stderr.isatty() and done[0]:
                print(file=sys.stderr)
    summary = summarise(records)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(summary, args)
    return 0 if not summary["failures"] else 1
