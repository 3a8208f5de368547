"""``tcu demo``: a full shift, TCU and plant in one process on python-can's virtual bus.

Registered as a subcommand of the ``tcu`` command line; it lives here because it needs both
services (they still meet only through CAN frames).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from can_io.bus import BusOpenError
from can_io.command_line import UserError
from can_io.trafficlog import check_log_path, check_writable
from cosim.quality import shift_timing, shuffle_p2p_m_s2, tip_quality
from cosim.run import CosimResult, CosimScenario, run_cosim
from plant_sim.nodes import ShiftEvent, TorqueStep
from plant_sim.params import ParameterError, load_params
from plant_sim.service import ShiftResult
from tcu.commands.common import late_run_note
from tcu.config import STRATEGY_NAMES, TcuConfigError, load_config

# a tip-in or tip-out steps the driver's torque at this time; the run then lasts this long
TIP_AT_S = 0.5
TIP_DURATION_S = 2.0

# the last request leaves the run this long to complete its shift (the healthy soak at
# 49a5c06: request -> IN_GEAR at most 1.54 s with the spring synchronizer, 2.61 s with the
# cone, whose blocking phase at speed is slow and butts)
SHIFT_ROOM_S = 3.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--downshift", action="store_true", help="shift 2->1 instead of 1->2")
    parser.add_argument(
        "--strategy",
        choices=STRATEGY_NAMES,
        default=None,
        help="engagement shift-force strategy (default: the calibration's, fuzzy-dual-pi)",
    )
    parser.add_argument(
        "--synchronizer",
        choices=("spring", "cone"),
        default="spring",
        help="spring-based synchronizer (default) or the traditional cone synchronizer",
    )
    parser.add_argument(
        "--config", type=Path, help="TCU calibration TOML (default: tcu/data/tcu_default.toml)"
    )
    parser.add_argument(
        "--plant-params",
        type=Path,
        help="plant parameter TOML: the keys it sets, over the shipped set (default: the "
        "shipped set)",
    )
    parser.add_argument(
        "--time-mode",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="lockstep: deterministic simulated time (default); realtime: both sides "
        "free-running on the wall clock",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="simulated time (default 2 s)",
    )
    parser.add_argument(
        "--shift-every",
        type=float,
        default=None,
        metavar="S",
        help="request a shift every S seconds from 0.1 s, alternating gears, while the run "
        f"has {SHIFT_ROOM_S:g} s left to complete it (default: one shift at 0.1 s)",
    )
    parser.add_argument(
        "--vehicle-speed",
        type=float,
        default=None,
        metavar="M_S",
        help="vehicle speed at the start (default 8 m/s, 12 m/s with --downshift)",
    )
    parser.add_argument(
        "--driver-torque",
        type=float,
        default=None,
        metavar="NM",
        help="the driver's torque demand (default 60 N·m, 30 N·m with --downshift)",
    )
    tip = parser.add_mutually_exclusive_group()
    tip.add_argument(
        "--tip-in",
        action="store_true",
        help=f"no shift: the driver's torque steps from 0 to --driver-torque at {TIP_AT_S:g} s "
        "in the starting gear",
    )
    tip.add_argument(
        "--tip-out",
        action="store_true",
        help=f"no shift: the driver's torque steps from --driver-torque to 0 at {TIP_AT_S:g} s "
        "in the starting gear",
    )
    parser.add_argument("--log", type=Path, help="write the bus traffic as a candump -L log")
    parser.add_argument("--plot", type=Path, help="write a PNG of the shift (like Fig. 12)")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")


def _scenario(args: argparse.Namespace) -> CosimScenario:
    base = CosimScenario.single_shift(
        downshift=args.downshift, synchronizer=args.synchronizer, strategy=args.strategy
    )
    tipping = args.tip_in or args.tip_out
    if tipping and args.shift_every is not None:
        raise UserError("--tip-in and --tip-out run without shifts: leave out --shift-every")
    default_s = TIP_DURATION_S if tipping else base.duration_s
    duration_s = args.duration if args.duration is not None else default_s
    if not (math.isfinite(duration_s) and 0.05 <= duration_s <= 3600):
        raise UserError(f"--duration must be in [0.05, 3600] s, got {duration_s}")
    vehicle_speed_m_s = base.vehicle_speed_m_s
    if args.vehicle_speed is not None:
        vehicle_speed_m_s = args.vehicle_speed
        if not (math.isfinite(vehicle_speed_m_s) and 1.0 <= vehicle_speed_m_s <= 30.0):
            raise UserError(f"--vehicle-speed must be in [1, 30] m/s, got {vehicle_speed_m_s:g}")
    driver_torque_nm = base.driver_torque_nm
    if args.driver_torque is not None:
        driver_torque_nm = args.driver_torque
        if not (math.isfinite(driver_torque_nm) and 0.0 <= driver_torque_nm <= 250.0):
            raise UserError(f"--driver-torque must be in [0, 250] N·m, got {driver_torque_nm:g}")
    shifts = base.shifts
    if args.shift_every is not None:
        if not (math.isfinite(args.shift_every) and args.shift_every >= 0.3):
            raise UserError(f"--shift-every must be at least 0.3 s, got {args.shift_every}")
        gear = base.shifts[0].gear
        events = []
        at_s = base.shifts[0].at_s
        while at_s <= duration_s - SHIFT_ROOM_S + 1e-9:
            events.append(ShiftEvent(round(at_s, 6), gear))
            gear = 1 if gear == 2 else 2
            at_s += args.shift_every
        if not events:
            raise UserError(
                f"--shift-every needs --duration of at least {at_s + SHIFT_ROOM_S:g} s (a shift "
                f"at {at_s:g} s and {SHIFT_ROOM_S:g} s to complete it), got {duration_s:g}"
            )
        shifts = tuple(events)
    torque_steps: tuple[TorqueStep, ...] = ()
    if tipping:
        if duration_s < TIP_AT_S + 0.5:
            raise UserError(
                f"--tip-in and --tip-out need --duration of at least {TIP_AT_S + 0.5:g} s"
            )
        shifts = ()
        step_to_nm = driver_torque_nm if args.tip_in else 0.0
        torque_steps = (TorqueStep(TIP_AT_S, step_to_nm),)
        driver_torque_nm = 0.0 if args.tip_in else driver_torque_nm
    elif shifts and duration_s <= shifts[0].at_s:
        raise UserError(
            f"--duration {duration_s:g} s ends before the shift is requested at "
            f"{shifts[0].at_s:g} s (the default {base.duration_s:g} s lets it complete)"
        )
    return CosimScenario(
        synchronizer=base.synchronizer,
        strategy=base.strategy,
        initial_gear=base.initial_gear,
        vehicle_speed_m_s=vehicle_speed_m_s,
        driver_torque_nm=driver_torque_nm,
        shifts=shifts,
        torque_steps=torque_steps,
        duration_s=duration_s,
        time_mode=args.time_mode,
    )


def result_document(result: CosimResult) -> dict[str, Any]:
    """The machine-readable form of a run (what ``--json`` prints)."""
    scenario = result.scenario
    stats = result.tcu.scheduler.stats()
    calibration = result.tcu.config.calibration
    return {
        "scenario": {
            "synchronizer": scenario.synchronizer,
            "strategy": calibration.strategy.engage,
            "time_mode": scenario.time_mode,
            "duration_s": scenario.duration_s,
            "vehicle_speed_m_s": scenario.vehicle_speed_m_s,
            "driver_torque_nm": scenario.driver_torque_nm,
            "shifts": [{"at_s": e.at_s, "gear": e.gear} for e in scenario.shifts],
        },
        "phases": [{"time_s": round(p.time_s, 6), "phase": p.phase.name} for p in result.phases],
        "fault_codes": [
            {"time_s": round(t, 6), "fault_code": code.name} for t, code in result.tcu.fault_changes
        ],
        "phase_durations_s": {k: round(v, 6) for k, v in result.phase_durations_s().items()},
        "shifts": [_shift_document(result, s) for s in result.shifts],
        "torque_steps": [_tip_document(result, step) for step in scenario.torque_steps],
        "final": {
            "phase": result.tcu.node.phase.name,
            "fault_code": (
                result.tcu.node.last_outputs.fault_code.name
                if result.tcu.node.last_outputs is not None
                else "NONE"
            ),
            "engaged_gear": result.plant.nodes.last_outputs.engaged_gear,
        },
        "scheduler": {
            "ticks": stats.ticks,
            "overruns": stats.overruns,
            "missed_ticks": stats.missed_ticks,
            "lateness_median_s": stats.lateness_median_s,
            "lateness_p99_s": stats.lateness_p99_s,
            "lateness_max_s": stats.lateness_max_s,
        },
        "rx_faults": result.tcu.node.rx_fault_count(),
    }


def _shift_document(result: CosimResult, shift: ShiftResult) -> dict[str, Any]:
    phases = [(p.time_s, p.phase) for p in result.phases]
    timing = shift_timing(phases, shift.requested_at_s)
    recorder = result.plant.nodes.recorder
    shuffle = shuffle_p2p_m_s2(recorder.trace(), timing.in_gear_at_s) if recorder else math.nan
    return {
        "requested_at_s": shift.requested_at_s,
        "target_gear": shift.target_gear,
        **{k: _json_number(v) for k, v in shift.metrics.as_dict().items()},
        "request_to_in_gear_s": _json_number(timing.request_to_in_gear_s),
        "shuffle_p2p_m_s2": _json_number(shuffle),
    }


def _tip_document(result: CosimResult, step: TorqueStep) -> dict[str, Any]:
    recorder = result.plant.nodes.recorder
    quality = tip_quality(recorder.trace(), step.at_s) if recorder else None
    return {
        "at_s": step.at_s,
        "torque_nm": step.torque_nm,
        "jerk_max_m_s3": _json_number(quality.jerk_max_m_s3 if quality else math.nan),
        "ringing_p2p_m_s2": _json_number(quality.ringing_p2p_m_s2 if quality else math.nan),
    }


def _json_number(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def format_result(document: dict[str, Any]) -> str:
    scenario = document["scenario"]
    lines = [
        f"shift demo: {scenario['synchronizer']} synchronizer, strategy "
        f"{scenario['strategy']}, {scenario['time_mode']}, {scenario['duration_s']:g} s, "
        f"{scenario['vehicle_speed_m_s']:g} m/s, driver {scenario['driver_torque_nm']:g} N·m",
        "",
        "phases and fault codes (TCU):",
    ]
    events = [(p["time_s"], p["phase"]) for p in document["phases"]]
    events += [(f["time_s"], f"  fault code {f['fault_code']}") for f in document["fault_codes"]]
    for time_s, text in sorted(events, key=lambda event: event[0]):
        lines.append(f"  {time_s * 1e3:9.1f} ms  {text}")
    lines += ["", "phase durations:"]
    for name, duration_s in document["phase_durations_s"].items():
        lines.append(f"  {name:<17} {duration_s * 1e3:8.1f} ms")
    for shift in document["shifts"]:
        lines += [
            "",
            f"shift to gear {shift['target_gear']} requested at "
            f"{shift['requested_at_s'] * 1e3:.0f} ms (plant-side KPIs):",
            f"  engaged                  {'yes' if shift['engaged'] else 'NO'}",
            f"  t_s  engaging time       {_ms(shift['t_s_s'])}",
            f"  t_p  power interruption  {_ms(shift['t_p_s'])}",
            f"  max |jerk| whole shift   {_num(shift['jerk_max_m_s3'], 'm/s^3')}",
            f"  max |jerk| engagement    {_num(shift.get('jerk_engagement_max_m_s3'), 'm/s^3')}",
            f"  request -> IN_GEAR       {_ms(shift['request_to_in_gear_s'])}",
            f"  shuffle after IN_GEAR    {_num(shift['shuffle_p2p_m_s2'], 'm/s^2')} p-p",
            f"  W    shift-motor work    {_num(shift['work_j'], 'J')}",
            f"  sleeve impact speed      {_num(shift['impact_speed_m_s'], 'm/s')}",
            f"  synchronizer friction    {_num(shift['friction_work_j'], 'J')}",
        ]
    for step in document["torque_steps"]:
        lines += [
            "",
            f"driver torque to {step['torque_nm']:g} N·m at {step['at_s'] * 1e3:.0f} ms "
            "(plant-side):",
            f"  max |jerk| after it      {_num(step['jerk_max_m_s3'], 'm/s^3')}",
            f"  ringing once reached     {_num(step['ringing_p2p_m_s2'], 'm/s^2')} p-p",
        ]
    final = document["final"]
    sched = document["scheduler"]
    lines += [
        "",
        f"end: phase {final['phase']}, fault {final['fault_code']}, "
        f"plant in gear {final['engaged_gear']}",
        f"scheduler: {sched['ticks']} ticks, {sched['overruns']} overruns, lateness "
        f"median {sched['lateness_median_s'] * 1e6:.0f} us, p99 "
        f"{sched['lateness_p99_s'] * 1e6:.0f} us; RX faults {document['rx_faults']}",
    ]
    return "\n".join(lines)


def _ms(value: float | None) -> str:
    return "     -" if value is None else f"{value * 1e3:8.1f} ms"


def _num(value: float | None, unit: str) -> str:
    return "     -" if value is None else f"{value:8.3f} {unit}"


def _check_outputs(args: argparse.Namespace) -> None:
    """--log and --plot, checked before the run rather than found unwritable after it."""
    if args.log is not None:
        check_log_path(args.log)
    if args.plot is not None:
        if args.plot.suffix.lower() != ".png":
            raise UserError(
                f"--plot {args.plot}: the plot is a PNG, give a file name ending in .png"
            )
        check_writable(args.plot, "plot")


def run(args: argparse.Namespace) -> int:
    scenario = _scenario(args)
    try:
        _check_outputs(args)
        calibration = load_config(args.config)
        params = load_params(args.plant_params)
    except (TcuConfigError, ParameterError, BusOpenError) as exc:
        raise UserError(str(exc)) from None
    try:
        result = run_cosim(scenario, calibration, params, log_path=args.log)
    except (ValueError, BusOpenError) as exc:  # a config combination the services refuse
        raise UserError(str(exc)) from None
    document = result_document(result)
    if args.plot is not None:
        from cosim.plot import plot_shift

        plot_shift(result, args.plot)
    if args.json:
        print(json.dumps(document, indent=2))
    else:
        print(format_result(document))
        if args.log is not None:
            print(f"candump log: {args.log}")
        if args.plot is not None:
            print(f"plot: {args.plot}")
    if scenario.time_mode == "realtime":
        tcu = result.tcu
        late = late_run_note(tcu.scheduler.stats(), tcu.node.rx_fault_count(), tcu.base_period_s)
        if late is not None:
            print(f"tcu demo: {late}", file=sys.stderr)
    return _exit_status(scenario, document)


def _exit_status(scenario: CosimScenario, document: dict[str, Any]) -> int:
    """0 when every requested shift engaged (a tip-in or tip-out requests none); otherwise
    1, with a line on stderr saying which shift did not."""
    missed = [shift for shift in document["shifts"] if not shift["engaged"]]
    if not missed:
        return 0
    first = missed[0]
    print(
        f"tcu demo: {len(missed)} of {len(scenario.shifts)} requested shifts did not engage "
        f"(first: to gear {first['target_gear']}, requested at "
        f"{first['requested_at_s']:.3f} s)",
        file=sys.stderr,
    )
    return 1
