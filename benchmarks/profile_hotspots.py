"""Where the time goes: pyinstrument profiles of the TCU cycle and of the plant step.

Not part of the suite and not a project dependency: ``.venv/bin/pip install pyinstrument``
first. Prints the call trees (functions above ``--min-percent`` of the time).

    .venv/bin/python -m benchmarks.profile_hotspots [--cycles 20000] [--min-percent 2]
"""

from __future__ import annotations

import argparse
import sys


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--cycles", type=int, default=20_000)
    parser.add_argument("--min-percent", type=float, default=2.0)
    args = parser.parse_args()
    try:
        from pyinstrument import Profiler  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        print("pyinstrument is not installed: .venv/bin/pip install pyinstrument", file=sys.stderr)
        return 2
    from can_io.codec import Codec
    from plant_sim.driver import RPM
    from plant_sim.nodes import DriveScenario, PlantNodes, ShiftEvent
    from plant_sim.params import load_params
    from plant_sim.plant import MotorMode, Plant, PlantInputs
    from tcu.config import TcuConfig
    from tcu.node import TcuNode

    node = TcuNode(Codec(), TcuConfig())
    shifts = tuple(ShiftEvent(0.2 + k, 2 if k % 2 == 0 else 1) for k in range(args.cycles // 1000))
    plant = Plant(
        load_params(), "spring", initial_gear=1, vehicle_speed_m_s=8.0, motor_torque_nm=60.0
    )
    plant_nodes = PlantNodes(Codec(), plant, DriveScenario(60.0, shifts), record=False)
    frames_in = [plant_nodes.tick(0.0)]
    frames_out = []
    # record the plant's frames first, so the profile below holds the TCU only
    for k in range(args.cycles):
        now_s = k * 1e-3
        node.receive(frames_in[-1], now_s)
        out = node.tick(now_s)
        frames_out.append(out)
        plant_nodes.receive(out, now_s)
        frames_in.append(plant_nodes.tick(now_s + 1e-3))
    replay = TcuNode(Codec(), TcuConfig())
    profiler = Profiler(interval=0.0001)
    profiler.start()
    for k in range(args.cycles):
        now_s = k * 1e-3
        replay.receive(frames_in[k], now_s)
        replay.tick(now_s)
    profiler.stop()
    print(f"=== TCU cycle: TcuNode.receive + tick, {args.cycles} cycles (frames replayed)")
    print(profiler.output_text(unicode=True, color=False, show_all=False, time="percent_of_total"))

    step_plant = Plant(load_params(), "spring", initial_gear=0, speed_difference_rad_s=30 * RPM)
    inputs = PlantInputs(150.0, True, MotorMode.TORQUE, 0.0, 0.0)
    step_plant.step(inputs, 1e-3)
    profiler = Profiler(interval=0.0001)
    profiler.start()
    for _ in range(args.cycles // 4):
        step_plant.step(inputs, 1e-3)
    profiler.stop()
    print(f"=== Plant.step(1 ms), {args.cycles // 4} calls")
    print(profiler.output_text(unicode=True, color=False, show_all=False, time="percent_of_total"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
