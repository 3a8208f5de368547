"""Run the benchmark suite, print one table, optionally write one JSON document.

    .venv/bin/python -m benchmarks                 # full run (about 2-3 min on 2 cores)
    .venv/bin/python -m benchmarks --json out.json # and the JSON document
    .venv/bin/python -m benchmarks --quick         # smoke run for CI: a few seconds
    .venv/bin/python -m benchmarks --only codec plant

Exit status: 0 when every benchmark ran (whatever the figures), 1 when one failed to run,
2 for a usage error. Timings never decide the exit status.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path

from benchmarks import (
    codec_speed,
    cosim_speed,
    plant_speed,
    rt_latency,
    scheduler_lateness,
    sweep_speed,
    tcu_cycle,
)
from benchmarks.report import BenchResult, document, format_result
from benchmarks.schema import validate

SUITE: dict[str, Callable[[bool], list[BenchResult]]] = {
    "lateness": scheduler_lateness.run,
    "tcu_cycle": tcu_cycle.run,
    "codec": codec_speed.run,
    "plant": plant_speed.run,
    "cosim": cosim_speed.run,
    "rt_latency": rt_latency.run,
    "sweep": sweep_speed.run,
}
"""Benchmark groups in the order they run (the lateness loops first, on a quiet process)."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks", description="Run the benchmark suite and print a table."
    )
    parser.add_argument("--quick", action="store_true", help="smoke run: a few seconds in all")
    parser.add_argument("--json", metavar="FILE", type=Path, help="write the JSON document here")
    parser.add_argument(
        "--only", nargs="+", metavar="NAME", choices=sorted(SUITE), help="run only these groups"
    )
    args = parser.parse_args(argv)
    if args.json is not None and not args.json.parent.exists():
        parser.error(f"--json: folder {args.json.parent} does not exist")
    names = args.only or list(SUITE)
    started_utc = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    started = time.perf_counter()
    mode = "quick (smoke)" if args.quick else "full"
    print(f"benchmarks, {mode} run, {started_utc}: {', '.join(names)}\n", flush=True)
    results: list[BenchResult] = []
    failed: list[str] = []
    for name in names:
        try:
            group = SUITE[name](args.quick)
        except Exception as exc:  # report the failure, run the rest
            failed.append(name)
            print(f"== {name}: FAILED to run: {type(exc).__name__}: {exc}", file=sys.stderr)
            traceback.print_exc(file=sys.stderr)
            continue
        for result in group:
            print(format_result(result) + "\n", flush=True)
        results.extend(group)
    wall_s = time.perf_counter() - started
    command = "python -m benchmarks" + (" " + " ".join(argv if argv is not None else sys.argv[1:]))
    doc = document(
        results, quick=args.quick, command=command.strip(), started_utc=started_utc, wall_s=wall_s
    )
    errors = validate(doc)
    if errors:  # a bug in the suite, not a slow machine
        print("JSON document does not match the schema:\n  " + "\n  ".join(errors), file=sys.stderr)
        return 1
    machine = doc["machine"]
    print(
        f"machine: {machine['cores']} cores ({machine['cpu_model']}), "
        f"load {machine['load_average']}, Python {machine['python']}, "
        + ", ".join(f"{k} {v}" for k, v in machine["versions"].items())
    )
    print(f"total wall time {wall_s:.1f} s")
    if args.json is not None:
        args.json.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")
    if failed:
        print(f"failed to run: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0
