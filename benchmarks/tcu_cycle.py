"""Cost of one TCU cycle on the CAN path: decode inputs → RX supervision → sequencer →
controller → output guard → encode + E2E, i.e. ``TcuNode.receive(frames)`` + ``TcuNode.tick``.

The TCU runs in closed loop with the project's plant behind its CAN nodes
(:class:`plant_sim.nodes.PlantNodes`), frame to frame with one tick of transport delay and no
bus in between, shifting 1 → 2 → 1 every second so every phase is timed. The input frames
arrive at their DBC cycle times (SAC_Status and TSM_Speeds every 1 ms, INV_Status every 5 ms,
VCU every 10 ms) with advancing alive counters and CRCs, exactly as the plant sends them.
Only the TCU side is timed; the plant's own step is not counted. ``TcuCore.step`` is timed
inside the same cycles through a thin wrapper, which splits the cycle into core and CAN work.

The baseline is the budget: the 1 ms base period.

Standalone: ``.venv/bin/python -m benchmarks.tcu_cycle [--quick] [--strategy NAME] [--cycles N]``
(``python benchmarks/tcu_cycle.py`` works too)
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

if not __package__:  # run as a file (python benchmarks/NAME.py): make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.report import BenchResult, distribution, format_result, ratio, single
from can_io.codec import Codec
from plant_sim.nodes import DriveScenario, PlantNodes, ShiftEvent
from plant_sim.params import load_params
from plant_sim.plant import Plant
from tcu.config import STRATEGY_NAMES, TcuConfig
from tcu.node import TcuNode

PERIOD_S = 0.001


def run(
    quick: bool, strategy: str = "fuzzy-dual-pi", cycles: int | None = None
) -> list[BenchResult]:
    started = time.perf_counter()
    if cycles is None:
        cycles = 3_000 if quick else 20_000
    base = TcuConfig()
    config = dataclasses.replace(base, strategy=dataclasses.replace(base.strategy, engage=strategy))
    node = TcuNode(Codec(), config)
    shifts = tuple(ShiftEvent(0.2 + k, 2 if k % 2 == 0 else 1) for k in range(cycles // 1000 + 1))
    plant = Plant(
        load_params(), "spring", initial_gear=1, vehicle_speed_m_s=8.0, motor_torque_nm=60.0
    )
    plant_nodes = PlantNodes(Codec(), plant, DriveScenario(60.0, shifts), record=False)

    core_ns: list[int] = []
    real_step = node.core.step

    def timed_step(inputs: Any, dt_s: float) -> Any:
        t0 = time.perf_counter_ns()
        out = real_step(inputs, dt_s)
        core_ns.append(time.perf_counter_ns() - t0)
        return out

    node.core.step = timed_step  # type: ignore[method-assign]
    clock = time.perf_counter_ns
    total_ns: list[int] = []
    receive_ns: list[int] = []
    per_phase: dict[str, list[int]] = defaultdict(list)
    rx_frames = tx_frames = 0
    to_tcu = plant_nodes.tick(0.0)
    gc.collect()
    for k in range(cycles):
        now_s = k * PERIOD_S
        t0 = clock()
        node.receive(to_tcu, now_s)
        t1 = clock()
        out = node.tick(now_s)
        t2 = clock()
        total_ns.append(t2 - t0)
        receive_ns.append(t1 - t0)
        per_phase[node.phase.name].append(t2 - t0)
        rx_frames += len(to_tcu)
        tx_frames += len(out)
        plant_nodes.receive(out, now_s)
        to_tcu = plant_nodes.tick(now_s + PERIOD_S)
    node.core.step = real_step  # type: ignore[method-assign]

    def us(samples: list[int]) -> list[float]:
        return [s / 1e3 for s in samples]

    core_us = us(core_ns[-cycles:])
    total_us = us(total_ns)
    tick_rest_us = [t - r - c for t, r, c in zip(total_us, us(receive_ns), core_us, strict=True)]
    total = distribution("whole cycle: receive + tick (CAN in -> CAN out)", "ours", total_us)
    figures = [
        total,
        distribution("  receive(): decode + supervise the frames", "ours", us(receive_ns)),
        distribution("  TcuCore.step: sequencer, control, guard", "ours", core_us),
        distribution("  rest of tick: timeouts, input map, TX encode + E2E", "ours", tick_rest_us),
        single("budget: base period", "baseline", PERIOD_S * 1e6, "us"),
    ]
    for phase, samples in per_phase.items():
        figures.append(distribution(f"  phase {phase}", "info", us(samples)))
    outputs = node.last_outputs
    figures += [
        single("shifts completed", "info", float(outputs.shift_count if outputs else 0), "count"),
        single("frames in per cycle", "info", rx_frames / cycles, "frames"),
        single("frames out per cycle", "info", tx_frames / cycles, "frames"),
    ]
    result = BenchResult(
        name="tcu_cycle",
        title=f"one TCU cycle, CAN in -> CAN out ({strategy}), {cycles} cycles of 1 ms",
        baseline="the 1 ms base period (share of it used)",
        method="TcuNode.receive + TcuNode.tick timed with perf_counter_ns in closed loop with "
        "PlantNodes (frames at DBC cycle times, E2E on); plant time not counted; gc on",
        figures=figures,
        ratios=[
            ratio("median share of the 1 ms period", total.median, PERIOD_S * 1e6, "< 1 fits"),
            ratio("p99 share of the 1 ms period", total.p99, PERIOD_S * 1e6, "< 1 fits"),
            ratio("max share of the 1 ms period", total.maximum, PERIOD_S * 1e6, "< 1 fits"),
        ],
        settings={"fault code at end": outputs.fault_code.name if outputs else "-"},
        notes=["the TcuCore.step timing wrapper adds about 0.3 us to each cycle"],
    )
    result.wall_s = time.perf_counter() - started
    return [result]


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--strategy", choices=STRATEGY_NAMES, default="fuzzy-dual-pi")
    parser.add_argument("--cycles", type=int, default=None, help="default 20000 (quick 3000)")
    args = parser.parse_args()
    if args.cycles is not None and args.cycles < 1:
        parser.error("--cycles must be >= 1")
    for result in run(args.quick, args.strategy, args.cycles):
        print(format_result(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
