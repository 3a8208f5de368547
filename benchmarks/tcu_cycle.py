"""Cost of one TCU cycle (inputs -> sequencer -> controllers -> guard -> outputs).

Runs TcuCore.step at 1 ms steps in closed loop with a minimal inline gearbox (sleeve mass,
motor inertia, vehicle inertia), shifting 1 -> 2 -> 1 repeatedly so every phase is timed,
and prints median / p99 / max µs of ``step`` alone, overall and per phase. Asserts nothing.

Usage: .venv/bin/python benchmarks/tcu_cycle.py [--cycles 60000] [--strategy fuzzy-dual-pi]
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import statistics
import time
from collections import defaultdict

from tcu.config import STRATEGY_NAMES, TcuConfig
from tcu.core import TcuCore
from tcu.types import (
    ActuatorState,
    InverterState,
    MotorMode,
    ShiftPhase,
    ShiftRequest,
    TcuInputs,
    TcuOutputs,
)


@dataclasses.dataclass
class MiniGearbox:
    """Just enough physics to walk the core through its phases (not the project's plant)."""

    x_m: float = -0.0085
    v_m_s: float = 0.0
    motor_rad_s: float = 125.0
    output_rad_s: float = 50.0
    torque_nm: float = 0.0
    gear: int = 1
    request: ShiftRequest = ShiftRequest.NONE

    def inputs(self, time_s: float) -> TcuInputs:
        return TcuInputs(
            time_s, self.x_m, self.v_m_s, 0.0, ActuatorState.ACTIVE, True,
            self.motor_rad_s, self.torque_nm, InverterState.TORQUE, True,
            self.output_rad_s, True, 80.0, self.request, 15.0, 0.0, True,
        )  # fmt: skip

    def step(self, out: TcuOutputs, dt_s: float) -> None:
        goal = out.motor_torque_request_nm if out.motor_mode is MotorMode.TORQUE else 0.0
        self.torque_nm += (goal - self.torque_nm) * 0.2
        force = out.shift_force_request_n if out.shift_actuator_enable else 0.0
        if not (self.gear and abs(self.torque_nm) > 5.0):
            self.v_m_s += (force - 50.0 * self.v_m_s) / 2.5 * dt_s
            self.x_m = max(-0.0085, min(0.0085, self.x_m + self.v_m_s * dt_s))
        if abs(self.x_m) < 0.006:
            self.gear = 0
        elif not self.gear:
            self.gear = 2 if self.x_m > 0 else 1
        if self.gear:
            ratio = 2.5 if self.gear == 1 else 1.3
            self.output_rad_s += self.torque_nm * ratio / 135.0 * dt_s
            self.motor_rad_s = self.output_rad_s * ratio
        else:
            self.motor_rad_s += self.torque_nm / 0.15 * dt_s


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=60_000)
    parser.add_argument("--strategy", choices=STRATEGY_NAMES, default="fuzzy-dual-pi")
    args = parser.parse_args()
    base = TcuConfig()
    config = dataclasses.replace(
        base, strategy=dataclasses.replace(base.strategy, engage=args.strategy)
    )
    core = TcuCore(config)
    box = MiniGearbox()
    dt_s = 0.001
    per_phase: dict[ShiftPhase, list[int]] = defaultdict(list)
    durations: list[int] = []
    clock = time.perf_counter_ns
    gc.collect()
    for cycle in range(args.cycles):
        if cycle % 1000 == 100:  # a new request every second, alternating gears
            box.request = ShiftRequest.GEAR_2 if box.gear == 1 else ShiftRequest.GEAR_1
        inputs = box.inputs(cycle * dt_s)
        start = clock()
        out = core.step(inputs, dt_s)
        elapsed = clock() - start
        durations.append(elapsed)
        per_phase[out.phase].append(elapsed)
        box.step(out, dt_s)

    def line(label: str, samples: list[int]) -> str:
        ordered = sorted(samples)
        p99 = ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]
        return (
            f"{label:18s} n={len(ordered):6d}  median {statistics.median(ordered) / 1e3:6.1f} µs"
            f"  p99 {p99 / 1e3:6.1f} µs  max {ordered[-1] / 1e3:7.1f} µs"
        )

    print(f"TcuCore.step, engage strategy {args.strategy}, {args.cycles} cycles of 1 ms")
    print(line("all cycles", durations))
    for phase in ShiftPhase:
        if per_phase[phase]:
            print(line(phase.name, per_phase[phase]))
    print(f"shifts completed: {out.shift_count}, fault code: {out.fault_code.name}, "
          f"guard clips: {core.guard.limited_count}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
