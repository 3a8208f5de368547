"""Sweep throughput: engagement shifts per second with 1 and 2 worker processes.

The points are Section 4 engagements (spring synchronizer, 30 rpm, shift force swept over
100-300 N) run through :func:`studies.experiments.map_points`, the same path as
``plant-sim`` sweeps. With 2 workers it is measured twice: with a fresh
``ProcessPoolExecutor`` (start-up, imports and numba cache load in each worker included, what a
one-off sweep pays) and with a warm pool (steady-state throughput). The same points also go
through a local ``dask.distributed`` cluster of 2 worker processes, started once, reached by
its scheduler address as a remote cluster would be (``--scheduler ADDRESS``); its results
must equal the local ones. The baseline is the serial run in this process (1 worker).

Standalone: ``.venv/bin/python -m benchmarks.sweep_speed [--quick]``
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor

from benchmarks.report import (
    BenchResult,
    paired_ratio,
    repeated,
    run_standalone,
    single,
)


def _burn(iterations: int) -> int:
    """Pure-Python CPU work for the machine's parallelism control."""
    total = 0
    for i in range(iterations):
        total += i * i
    return total


def parallel_control(iterations: int, tasks: int = 8) -> float:
    """Speed-up of 2 processes over 1 on plain CPU-bound Python: what this machine allows."""
    t0 = time.perf_counter()
    for _ in range(tasks):
        _burn(iterations)
    serial_s = time.perf_counter() - t0
    with ProcessPoolExecutor(max_workers=2) as pool:
        list(pool.map(_burn, [10, 10]))
        t0 = time.perf_counter()
        list(pool.map(_burn, [iterations] * tasks))
        parallel_s = time.perf_counter() - t0
    return serial_s / parallel_s


def run(quick: bool) -> list[BenchResult]:
    started = time.perf_counter()
    from plant_sim.params import load_params, params_to_dict
    from studies.experiments import PointSpec, map_points, run_point

    points = 4 if quick else 80
    params = params_to_dict(load_params())
    specs = [
        PointSpec(params, shift_force_n=100.0 + 200.0 * i / max(1, points - 1), label=f"p{i}")
        for i in range(points)
    ]
    run_point(specs[0])  # warm this process (numba cache load)

    repeats = 1 if quick else 3
    serial_rates: list[float] = []
    cold_rates: list[float] = []
    warm_rates: list[float] = []
    dask_rates: list[float] = []
    control_ratios: list[float] = []
    same = True
    from distributed import LocalCluster

    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    address = cluster.scheduler_address
    map_points(specs[:2], scheduler=address)  # load the kernel in both dask workers
    with cluster, ProcessPoolExecutor(max_workers=2) as pool:
        list(pool.map(run_point, specs[:2]))  # load the kernel in both workers
        for _ in range(repeats):  # interleaved, so that all three see the same load
            t0 = time.perf_counter()
            serial = map_points(specs, workers=1)
            serial_rates.append(points / (time.perf_counter() - t0))
            t0 = time.perf_counter()
            cold = map_points(specs, workers=2)
            cold_rates.append(points / (time.perf_counter() - t0))
            t0 = time.perf_counter()
            warm = map_points(specs, workers=2, executor=pool)
            warm_rates.append(points / (time.perf_counter() - t0))
            t0 = time.perf_counter()
            on_dask = map_points(specs, scheduler=address)
            dask_rates.append(points / (time.perf_counter() - t0))
            same = same and all(
                a.metrics == b.metrics == c.metrics == d.metrics
                for a, b, c, d in zip(serial, cold, warm, on_dask, strict=True)
            )
            control_ratios.append(parallel_control(100_000 if quick else 1_000_000))
    engaged = sum(bool(r.metrics["engaged"]) for r in serial)
    one = repeated("1 worker (serial, this process)", "baseline", serial_rates, "shifts/s")
    two_cold = repeated(
        "2 workers, fresh process pool",
        "ours",
        cold_rates,
        "shifts/s",
        note="pool start-up and worker imports included",
    )
    two_warm = repeated("2 workers, warm process pool", "ours", warm_rates, "shifts/s")
    two_dask = repeated(
        "2 workers, local dask.distributed cluster",
        "ours",
        dask_rates,
        "shifts/s",
        note="cluster started once; client connect and task traffic included",
    )
    result = BenchResult(
        name="sweep",
        title=f"sweep: {points} engagement points, shifts per second",
        baseline="1 worker (serial)",
        method=f"map_points over PointSpec engagements; wall time of the whole map; {repeats} "
        "interleaved repeats (median, min/max)",
        figures=[
            one,
            two_cold,
            two_warm,
            two_dask,
            single("points engaged", "info", float(engaged), f"of {points}"),
            repeated(
                "control: plain CPU-bound Python, 2 processes / 1",
                "reference",
                control_ratios,
                "x",
                note="the parallelism this machine gives right now",
            ),
        ],
        ratios=[
            paired_ratio(
                "speed-up, 2 warm workers / 1",
                warm_rates,
                serial_rates,
                f"ideal {min(2, os.cpu_count() or 1)} on this machine",
            ),
            paired_ratio(
                "speed-up, 2 dask workers / 1",
                dask_rates,
                serial_rates,
                "the cluster path on this machine",
            ),
            paired_ratio(
                "speed-up, 2 fresh workers / 1",
                cold_rates,
                serial_rates,
                "< 1 means the sweep is too short to pay for the pool",
            ),
        ],
        settings={"results identical across runs (serial, pools, dask)": str(same)},
    )
    result.wall_s = time.perf_counter() - started
    return [result]


def main() -> int:
    return run_standalone(run, __doc__)


if __name__ == "__main__":
    raise SystemExit(main())
