"""Soak: many lockstep shifts with random conditions and random catalogue faults.

Each shift is one lockstep co-simulation (its own channel): a random upshift or downshift,
random vehicle speed (so the speed difference to synchronise varies), EM inertia and torque
spring stiffness within ranges, and with probability ``fault_probability`` one random fault
from the catalogue at a random time within the shift. A run ends 50 ms after the shift ended
(IN_GEAR, SAFE_NEUTRAL or FAULT_LATCHED) or at ``max_s``.

Counted per shift: unhandled exceptions (raised out of the run, or swallowed by the core's
last line of defence: ``internal_error_count``), unsafe commands (harness monitor), and the
outcome: completed, a documented reaction (old gear with a latched code, SAFE_NEUTRAL,
FAULT_LATCHED) or undocumented (still shifting at ``max_s``, or in gear with no fault code
but not in the requested gear).

Every shift draws from its own random stream (``shift_rng(seed, index)``), so any shift of a
soak replays alone: ``--only INDEX`` with the soak's ``--seed``; ``--workers N`` runs shifts in
N processes with the same results as one.

Run: ``.venv/bin/python tests/faults/soak.py --shifts 2000 --seed 1 --workers 2`` (prints a JSON
summary).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import random
import sys
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from harness import Monitor

from can_io.faulty_bus import FRAME_FAULT_KINDS, FrameFault
from cosim.run import CosimScenario, run_cosim
from plant_sim.faults import PLANT_FAULT_KINDS, PlantFault, PlantFaultInjector
from plant_sim.nodes import ShiftEvent
from plant_sim.params import load_params
from plant_sim.service import PlantService
from tcu.config import TcuConfig
from tcu.service import TcuService
from tcu.types import FaultCode, ShiftPhase

P = ShiftPhase
SHIFT_AT_S = 0.1
_END = {P.IN_GEAR, P.SAFE_NEUTRAL, P.FAULT_LATCHED}
_PLANT_MESSAGES = ("SAC_Status", "INV_Status", "TSM_Speeds", "VCU_Request", "VCU_Vehicle")
# every kind the injectors know, in their order (a seed picks the same episodes as before)
FRAME_KINDS = FRAME_FAULT_KINDS
PLANT_KINDS = PLANT_FAULT_KINDS


class _Done(Exception):
    """Ends a run early once the shift has ended (raised from the tick callback)."""


@dataclass
class SoakSummary:
    shifts: int = 0
    completed: int = 0
    documented_reaction: int = 0
    undocumented: int = 0
    unhandled_exceptions: int = 0
    unsafe_shifts: int = 0
    unsafe_commands: int = 0
    wall_s: float = 0.0
    by_fault: Counter[str] = field(default_factory=Counter)
    outcomes_by_fault: dict[str, Counter[str]] = field(default_factory=dict)
    failures: list[dict[str, Any]] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {
            "shifts": self.shifts,
            "completed": self.completed,
            "documented_reaction": self.documented_reaction,
            "undocumented": self.undocumented,
            "unhandled_exceptions": self.unhandled_exceptions,
            "unsafe_shifts": self.unsafe_shifts,
            "unsafe_commands": self.unsafe_commands,
            "wall_s": round(self.wall_s, 1),
            "by_fault": dict(self.by_fault),
            "outcomes_by_fault": {k: dict(v) for k, v in self.outcomes_by_fault.items()},
            "failures": self.failures[:20],
        }


def _random_fault(rng: random.Random) -> tuple[str, dict[str, Any]]:
    start = round(rng.uniform(SHIFT_AT_S, SHIFT_AT_S + 0.6), 3)
    if rng.random() < 0.55:
        kind = rng.choice(FRAME_KINDS)
        length = rng.uniform(0.005, 0.15)
        messages = (rng.choice(_PLANT_MESSAGES),)
        if kind == "babble":
            end = start + length
            return kind, {
                "plant_frame": (FrameFault(kind, start, end, flood_frames=4),),
                "tcu_frame": (FrameFault(kind, start, end, flood_frames=0),),
            }
        options: dict[str, Any] = {}
        if kind == "delay":
            # below and beyond the 1 ms messages' RX timeout (10 ms)
            options["delay_s"] = rng.uniform(0.001, 0.025)
        if kind == "drop":
            options["max_frames"] = rng.randint(1, 40)
        if kind == "wrong_dlc":
            options["dlc"] = rng.randint(0, 8)
        if kind == "counter_jump":
            options["max_frames"] = 1
            options["counter_jump"] = rng.randint(2, 15)
        fault = FrameFault(kind, start, start + length, messages, **options)
        return kind, {"plant_frame": (fault,)}
    kind = rng.choice(PLANT_KINDS)
    value = None
    if kind == "position_offset":
        value = rng.choice((-1, 1)) * rng.uniform(0.0005, 0.005)
    elif kind == "actuator_weak":
        value = rng.uniform(10.0, 150.0)
    elif kind == "position_noise":
        value = rng.uniform(0.0001, 0.002)
    end = math.inf if rng.random() < 0.5 else start + rng.uniform(0.01, 0.4)
    return kind, {"plant": (PlantFault(kind, start, end, value),)}


def _classify(tcu: TcuService, plant: PlantService, target: int, initial: int) -> str:
    out = tcu.node.last_outputs
    if out is None:
        return "undocumented"
    phase = out.phase
    engaged = plant.nodes.last_outputs.engaged_gear
    if phase is P.IN_GEAR:
        faulted = out.fault_code not in (FaultCode.NONE, FaultCode.GUARD_LIMITED)
        if engaged == target and int(out.current_gear) == target and not faulted:
            return "completed"
        # in the new gear with a code latched (e.g. an input lost during TORQUE_RESTORE:
        # the shift is completed, the code shown), or back in the old gear (abort)
        if engaged in (target, initial) and faulted:
            return "documented_reaction"
        return "undocumented"
    if phase in (P.SAFE_NEUTRAL, P.FAULT_LATCHED):
        return "documented_reaction"
    return "undocumented"


# long enough for the documented reactions: three entries of ENGAGE (first try, retry, abort
# to the old gear), each at its budget once more for every tooth butt it resolves (a
# resolution starts the budget anew), with the syncs between, then SAFE_NEUTRAL
_SEQ = TcuConfig().sequencer
_ENGAGE_MAX_S = _SEQ.engage_budget_s * (1 + TcuConfig().tooth_butt.attempts)
RUN_S = SHIFT_AT_S + 3.0 * (_ENGAGE_MAX_S + _SEQ.speed_sync_budget_s) + 0.5


def run_one(rng: random.Random, index: int, max_s: float = RUN_S) -> dict[str, Any]:
    upshift = rng.random() < 0.5
    initial, target = (1, 2) if upshift else (2, 1)
    speed = rng.uniform(5.0, 11.0) if upshift else rng.uniform(8.0, 16.0)
    params = load_params().replace(
        **{
            "powertrain.em_inertia_kg_m2": rng.uniform(0.10, 0.20),
            "spring.spring_stiffness_nm_rad": rng.uniform(35.0, 65.0),
        }
    )
    fault_kind, faults = ("none", {}) if rng.random() < 0.15 else _random_fault(rng)
    scenario = CosimScenario(
        initial_gear=initial,
        vehicle_speed_m_s=speed,
        driver_torque_nm=rng.uniform(20.0, 80.0) if upshift else rng.uniform(10.0, 40.0),
        shifts=(ShiftEvent(SHIFT_AT_S, target),),
        duration_s=max_s,
    )
    monitor = Monitor()
    state: dict[str, Any] = {"started": False, "ended_s": None}

    def on_tick(tcu: TcuService, plant: PlantService) -> None:
        monitor(tcu, plant)
        phase = tcu.node.phase
        now = tcu.now_s()
        if phase not in _END and phase is not P.INIT:
            state["started"] = True
            state["ended_s"] = None
        elif (state["started"] or now > SHIFT_AT_S + 0.2) and phase in _END:
            if state["ended_s"] is None:
                state["ended_s"] = now
            elif now - state["ended_s"] >= 0.05:
                state["tcu"], state["plant"] = tcu, plant
                raise _Done

    injector = PlantFaultInjector(faults["plant"], seed=index) if "plant" in faults else None
    exception = None
    services: tuple[TcuService, PlantService] | None = None
    try:
        result = run_cosim(
            scenario,
            plant_params=params,
            plant_frame_faults=faults.get("plant_frame", ()),
            tcu_frame_faults=faults.get("tcu_frame", ()),
            plant_faults=injector,
            on_tick=on_tick,
        )
        services = (result.tcu, result.plant)
    except _Done:
        services = (state["tcu"], state["plant"])
    except Exception:
        exception = traceback.format_exc(limit=3)
    outcome = "exception"
    internal = 0
    final = ""
    if services is not None:
        tcu, plant = services
        internal = tcu.node.core.internal_error_count
        outcome = _classify(tcu, plant, target, initial)
        out = tcu.node.last_outputs
        if out is not None:
            final = (
                f"{out.phase.name} at {tcu.now_s():.3f} s, TCU gear {out.current_gear.name}, "
                f"plant gear {plant.nodes.last_outputs.engaged_gear}, {out.fault_code.name}"
            )
    return {
        "index": index,
        "fault": fault_kind,
        "faults": repr(faults)[:300],
        "outcome": outcome,
        "final": final,
        "unsafe": monitor.unsafe[:3],
        "unsafe_count": len(monitor.unsafe),
        "exception": exception,
        "internal_errors": internal,
        "upshift": upshift,
        "speed_m_s": round(speed, 2),
    }


def shift_rng(seed: int, index: int) -> random.Random:
    """The random stream of shift ``index`` of the soak with ``seed`` (independent of others)."""
    return random.Random(f"fault-soak/{seed}/{index}")


def _run_indexed(job: tuple[int, int]) -> dict[str, Any]:
    seed, index = job
    row = run_one(shift_rng(seed, index), index)
    row["replay"] = f"tests/faults/soak.py --seed {seed} --only {index}"
    return row


def soak(shifts: int, seed: int = 1, progress: Path | None = None, workers: int = 1) -> SoakSummary:
    """Run ``shifts`` shifts (in ``workers`` processes); with ``progress``, the summary so far
    is rewritten there every 50 shifts (a long run interrupted still leaves its counts)."""
    summary = SoakSummary()
    started = time.perf_counter()
    jobs = [(seed, index) for index in range(shifts)]
    if workers > 1:
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            for row in pool.imap(_run_indexed, jobs):
                _count(summary, row, progress, started)
    else:
        for job in jobs:
            _count(summary, _run_indexed(job), progress, started)
    summary.wall_s = time.perf_counter() - started
    return summary


def _count(
    summary: SoakSummary, row: dict[str, Any], progress: Path | None, started: float
) -> None:
    summary.shifts += 1
    summary.by_fault[row["fault"]] += 1
    summary.outcomes_by_fault.setdefault(row["fault"], Counter())[row["outcome"]] += 1
    bad = False
    if row["exception"] is not None or row["internal_errors"]:
        summary.unhandled_exceptions += 1
        bad = True
    if row["unsafe_count"]:
        summary.unsafe_shifts += 1
        summary.unsafe_commands += row["unsafe_count"]
        bad = True
    if row["outcome"] == "completed":
        summary.completed += 1
    elif row["outcome"] == "documented_reaction":
        summary.documented_reaction += 1
    else:
        summary.undocumented += 1
        bad = True
    if bad:
        summary.failures.append(row)
    if progress is not None and summary.shifts % 50 == 0:
        summary.wall_s = time.perf_counter() - started
        progress.write_text(json.dumps(summary.as_dict(), indent=2) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shifts", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    parser.add_argument(
        "--only", type=int, default=None, metavar="INDEX", help="replay shift INDEX alone"
    )
    args = parser.parse_args(argv)
    if args.shifts < 0 or args.workers < 1:
        parser.error("--shifts must be >= 0 and --workers >= 1")
    if args.only is not None:
        row = _run_indexed((args.seed, args.only))
        print(json.dumps(row, indent=2))
        clean = not (row["exception"] or row["internal_errors"] or row["unsafe_count"])
        return 0 if clean and row["outcome"] != "undocumented" else 1
    summary = soak(args.shifts, args.seed, progress=args.out, workers=args.workers)
    text = json.dumps(summary.as_dict(), indent=2)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    clean = summary.unhandled_exceptions == 0 and summary.unsafe_shifts == 0
    return 0 if clean and summary.undocumented == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
