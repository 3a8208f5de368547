"""Lockstep co-simulation speed: simulated seconds per wall second for one full shift, the TCU
service and the plant service together in one process on the in-process bus (interface "memory")
(:func:`cosim.run.run_cosim` with ``CosimScenario.single_shift()`` cut to 1 s: a 1 → 2 upshift
requested at 0.1 s, 1 s simulated, as in the earlier results).

Baselines: real time (1 simulated s per wall s, what a HIL rig gives) and the bus-free
reference run (:func:`cosim.offline.run_offline`: the same TCU core and plant coupled directly
through their I/O types), which shows what the CAN path (codec, E2E, supervision, in-process bus,
lockstep markers) costs. Import and first-call (numba cache load) time are measured in a fresh
process and reported separately; the timed runs are warm.

Standalone: ``.venv/bin/python -m benchmarks.cosim_speed [--quick]``
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import time

from benchmarks.report import (
    BenchResult,
    Figure,
    paired_ratio,
    ratio,
    repeated,
    run_standalone,
    single,
)

SIMULATED_S = 1.0  # the shift itself; the results since the start are for this length

_FIRST_CALL = (
    "import time; t0=time.perf_counter();"
    "from cosim.run import run_cosim, CosimScenario;"
    "import dataclasses;"
    "t1=time.perf_counter();"
    "run_cosim(dataclasses.replace(CosimScenario.single_shift(), duration_s=1.0));"
    "t2=time.perf_counter();"
    "print(t1-t0, t2-t1)"
)


def run(quick: bool) -> list[BenchResult]:
    started = time.perf_counter()
    from cosim.offline import run_offline
    from cosim.run import CosimScenario, run_cosim

    figures: list[Figure] = []
    if not quick:
        done = subprocess.run(
            [sys.executable, "-c", _FIRST_CALL], capture_output=True, text=True, check=True
        )
        import_s, first_s = (float(v) for v in done.stdout.split()[-2:])
        figures.append(single("fresh process: import cosim.run", "info", import_s, "s"))
        figures.append(single("fresh process: first run (numba cache load)", "info", first_s, "s"))
    scenario = dataclasses.replace(CosimScenario.single_shift(), duration_s=SIMULATED_S)
    result = run_cosim(scenario)  # warm-up
    repeats = 1 if quick else 5
    run_offline(scenario)  # warm-up
    bus_walls = []
    offline_walls = []
    for _ in range(repeats):  # interleaved, so that both see the same load
        t0 = time.perf_counter()
        result = run_cosim(scenario)
        bus_walls.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        run_offline(scenario)
        offline_walls.append(time.perf_counter() - t0)
    sim_s = scenario.duration_s
    bus = repeated(
        "lockstep over the in-process bus (run_cosim)",
        "ours",
        [sim_s / w for w in bus_walls],
        "sim s / wall s",
    )
    offline = repeated(
        "bus-free reference (run_offline)",
        "baseline",
        [sim_s / w for w in offline_walls],
        "sim s / wall s",
    )
    engaged = sum(1 for shift in result.shifts if shift.metrics.engaged)
    last = result.phases[-1] if result.phases else None
    figures += [
        bus,
        repeated(
            "  wall time per 1 ms tick (both services)",
            "ours",
            [w / sim_s for w in bus_walls],
            "ms",
        ),
        offline,
        single("real time", "baseline", 1.0, "sim s / wall s"),
        single("shifts engaged", "info", float(engaged), f"of {len(result.shifts)}"),
    ]
    bench = BenchResult(
        name="cosim_lockstep",
        title=f"lockstep co-simulation, TCU + plant on an in-process bus, {sim_s:g} s shift",
        baseline="real time (1.0) and the bus-free reference coupling (run_offline)",
        method=f"wall time of run_cosim(single_shift cut to {SIMULATED_S:g} s), "
        f"{repeats} warm runs interleaved with the bus-free run",
        figures=figures,
        ratios=[
            ratio("faster than real time", bus.value, 1.0, "> 1: faster than a HIL rig"),
            paired_ratio(
                "bus run / bus-free run (speed)",
                offline_walls,
                bus_walls,
                "< 1: the share of speed the CAN path leaves",
            ),
        ],
        settings={
            "TCU end phase": f"{last.phase.name} ({last.fault_code.name})" if last else "-",
        },
    )
    bench.wall_s = time.perf_counter() - started
    return [bench]


def main() -> int:
    return run_standalone(run, __doc__)


if __name__ == "__main__":
    raise SystemExit(main())
