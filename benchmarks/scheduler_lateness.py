"""1 kHz lateness: this project's scheduler vs a naive ``time.sleep(period)`` loop vs an
absolute-deadline sleep-only loop (openpilot's ``Ratekeeper`` approach), in one run.

Lateness definitions:
* scheduler and sleep-only loop: start of iteration k minus its absolute deadline t0 + k·T;
* naive loop: wake-up minus the time it asked to wake (sleep start + T), i.e. the sleep
  overshoot, the most favourable reading for it. Its drift against the absolute grid (what a
  1 ms CAN schedule would see) is reported separately.

The three loops run interleaved in ``--chunks`` slices (default 10 slices of 1 s each) so that
they see the same background load on a shared machine. The suite runs this module twice in
fresh processes, with the default scheduling and with the real-time settings
(SCHED_FIFO, CPU pinning, gc frozen, 1 ns timer slack; each reported as applied or refused),
so that the settings of one run never leak into another benchmark.

Standalone: ``.venv/bin/python -m benchmarks.scheduler_lateness [--seconds 10] [--chunks 10]
[--spin-us 200] [--fifo 50] [--cpu 1] [--gc-freeze] [--timer-slack-ns 1] [--json]``
(``python benchmarks/scheduler_lateness.py`` works too)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

if not __package__:  # run as a file (python benchmarks/NAME.py): make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.report import (
    BenchResult,
    Figure,
    distribution,
    format_result,
    ratio,
    result_from_json,
    result_json,
    single,
)
from can_io.clock import WallClock, apply_realtime, release_gc
from can_io.scheduler import Scheduler

PERIOD_S = 0.001
DEFAULT_SPIN_US = 200.0
REALTIME_PRIORITY = 50
REALTIME_TIMER_SLACK_NS = 1


def ours(seconds: float, spin_s: float) -> tuple[list[int], Scheduler]:
    """The project's scheduler with one trivial 1 kHz task; lateness samples in ns."""
    scheduler = Scheduler(WallClock(spin_s), PERIOD_S, stats_window=int(seconds / PERIOD_S) + 10)
    counter = [0]

    def task(deadline_ns: int) -> None:
        counter[0] += 1

    scheduler.add_task("actuator", PERIOD_S, task)
    scheduler.run(duration_s=seconds)
    samples = [round(s * 1e9) for s in scheduler.lateness_samples_s()]
    return samples, scheduler


def naive(seconds: float) -> tuple[list[int], list[int]]:
    """``time.sleep(period)`` in a loop: (sleep overshoot, drift vs the absolute grid) in ns."""
    period_ns = round(PERIOD_S * 1e9)
    overshoot: list[int] = []
    drift: list[int] = []
    t0 = time.perf_counter_ns()
    for k in range(1, round(seconds / PERIOD_S) + 1):
        asked = time.perf_counter_ns() + period_ns
        time.sleep(PERIOD_S)
        now = time.perf_counter_ns()
        overshoot.append(now - asked)
        drift.append(now - (t0 + k * period_ns))
    return overshoot, drift


def sleep_only(seconds: float) -> list[int]:
    """Absolute deadlines t0 + k·T, ``time.sleep`` only (no spin): lateness in ns."""
    period_ns = round(PERIOD_S * 1e9)
    lateness: list[int] = []
    t0 = time.perf_counter_ns()
    for k in range(1, round(seconds / PERIOD_S) + 1):
        deadline = t0 + k * period_ns
        remaining = deadline - time.perf_counter_ns()
        if remaining > 0:
            time.sleep(remaining / 1e9)
        lateness.append(time.perf_counter_ns() - deadline)
    return lateness


def measure(
    seconds: float,
    chunks: int,
    *,
    spin_us: float = DEFAULT_SPIN_US,
    fifo: int = 0,
    cpu: int = -1,
    gc_freeze: bool = False,
    timer_slack_ns: int = 0,
    label: str = "default scheduling",
) -> BenchResult:
    """Run the three loops interleaved for ``seconds`` each, in this process."""
    started = time.perf_counter()
    report = apply_realtime(fifo, cpu, gc_freeze, timer_slack_ns)
    slice_s = seconds / chunks
    ours_ns: list[int] = []
    naive_ns: list[int] = []
    naive_drift_ns: list[int] = []
    sleep_ns: list[int] = []
    ticks = overruns = missed = 0
    for _ in range(chunks):
        samples, scheduler = ours(slice_s, spin_us * 1e-6)
        ours_ns += samples
        stats = scheduler.stats()
        ticks += stats.ticks
        overruns += stats.overruns
        missed += stats.missed_ticks
        overshoot, drift = naive(slice_s)
        naive_ns += overshoot
        naive_drift_ns += drift
        sleep_ns += sleep_only(slice_s)
    if gc_freeze:
        release_gc()

    def us(samples: list[int]) -> list[float]:
        return [s / 1e3 for s in samples]

    figures: list[Figure] = [
        distribution(f"scheduler (sleep + {spin_us:g} us spin)", "ours", us(ours_ns)),
        distribution("naive time.sleep(period): overshoot", "baseline", us(naive_ns)),
        distribution(
            "naive time.sleep(period): drift vs grid",
            "baseline",
            us(naive_drift_ns),
            note="grows without bound: the loop slips a little every period",
        ),
        distribution("absolute-deadline sleep only (Ratekeeper)", "baseline", us(sleep_ns)),
        single("scheduler overruns", "info", float(overruns), "count"),
        single("scheduler missed ticks", "info", float(missed), "count"),
    ]
    o, n, s = figures[0], figures[1], figures[3]
    result = BenchResult(
        name=f"scheduler_lateness_{'realtime' if fifo or cpu >= 0 else 'default'}",
        title=f"scheduler lateness at 1 kHz, {seconds:g} s per loop, {label}",
        baseline="naive time.sleep(period) loop and absolute-deadline sleep-only loop, "
        "interleaved with ours in the same process",
        method=f"three loops interleaved in {chunks} slices of {slice_s:g} s; lateness = "
        "start of iteration minus its absolute deadline (naive: sleep overshoot)",
        figures=figures,
        ratios=[
            ratio("p99 scheduler / naive overshoot", o.p99, n.p99, "< 1: ours is tighter"),
            ratio("p99 scheduler / sleep-only", o.p99, s.p99, "< 1: ours is tighter"),
            ratio("max scheduler / sleep-only", o.maximum, s.maximum, "< 1: ours is tighter"),
        ],
        settings={"real-time settings": report.summary(), "ticks": str(ticks)},
    )
    result.wall_s = time.perf_counter() - started
    return result


def run_in_subprocess(seconds: float, chunks: int, realtime: bool) -> BenchResult:
    """:func:`measure` in a fresh interpreter, so its scheduling settings stay there."""
    command = [
        sys.executable,
        "-m",
        "benchmarks.scheduler_lateness",
        "--seconds",
        str(seconds),
        "--chunks",
        str(chunks),
        "--json",
    ]
    if realtime:
        cpu = (os.cpu_count() or 1) - 1
        command += [
            "--fifo",
            str(REALTIME_PRIORITY),
            "--cpu",
            str(cpu),
            "--gc-freeze",
            "--timer-slack-ns",
            str(REALTIME_TIMER_SLACK_NS),
            "--label",
            "real-time settings requested",
        ]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"scheduler_lateness subprocess failed: {done.stderr.strip()[-400:]}")
    return result_from_json(json.loads(done.stdout))


def run(quick: bool) -> list[BenchResult]:
    """Both configurations: default scheduling, then the real-time settings."""
    seconds, chunks = (0.3, 3) if quick else (10.0, 10)
    return [run_in_subprocess(seconds, chunks, realtime) for realtime in (False, True)]


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="per loop (default 10)")
    parser.add_argument("--chunks", type=int, default=10, help="interleaved slices")
    parser.add_argument("--spin-us", type=float, default=DEFAULT_SPIN_US, help="spin window")
    parser.add_argument("--fifo", type=int, default=0, help="SCHED_FIFO priority (0 = off)")
    parser.add_argument("--cpu", type=int, default=-1, help="pin to this CPU (-1 = off)")
    parser.add_argument("--timer-slack-ns", type=int, default=0, help="0 = default slack")
    parser.add_argument("--gc-freeze", action="store_true", help="gc.freeze() + gc.disable()")
    parser.add_argument("--label", default="default scheduling", help="title suffix")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args()
    if args.seconds <= 0 or args.chunks < 1:
        parser.error("--seconds must be > 0 and --chunks >= 1")
    result = measure(
        args.seconds,
        args.chunks,
        spin_us=args.spin_us,
        fifo=args.fifo,
        cpu=args.cpu,
        gc_freeze=args.gc_freeze,
        timer_slack_ns=args.timer_slack_ns,
        label=args.label,
    )
    print(json.dumps(result_json(result)) if args.json else format_result(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
