"""1 kHz lateness: this project's scheduler vs a naive ``time.sleep(period)`` loop vs an
absolute-deadline sleep-only loop, in one run on this machine. Prints figures, asserts nothing.

Lateness definitions:
* scheduler and sleep-only loop: start of iteration k minus its absolute deadline t0 + k·T;
* naive loop: wake-up minus the time it asked to wake (sleep start + T), i.e. the sleep
  overshoot, the most favourable reading for it. Its drift against the absolute grid (what a
  1 ms CAN schedule would see) is printed separately.

The three loops run interleaved in ``--chunks`` slices (default 10 slices of 1 s each) so that
they see the same background load on a shared machine.

Usage: .venv/bin/python benchmarks/scheduler_lateness.py [--seconds 10] [--chunks 10]
       [--spin-us 200] [--fifo 50] [--cpu 1] [--gc-freeze] [--timer-slack-ns 1]
"""

from __future__ import annotations

import argparse
import statistics
import time

from tcu.clock import WallClock, apply_realtime, release_gc
from tcu.scheduler import Scheduler

PERIOD_S = 0.001


def summary_us(samples_ns: list[int]) -> tuple[float, float, float]:
    ordered = sorted(samples_ns)
    p99 = ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]
    return statistics.median(ordered) / 1e3, p99 / 1e3, ordered[-1] / 1e3


def ours(seconds: float, spin_s: float) -> tuple[list[int], Scheduler]:
    scheduler = Scheduler(WallClock(spin_s), PERIOD_S, stats_window=int(seconds / PERIOD_S) + 10)
    counter = [0]

    def task(deadline_ns: int) -> None:
        counter[0] += 1

    scheduler.add_task("actuator", PERIOD_S, task)
    scheduler.run(duration_s=seconds)
    samples = [round(s * 1e9) for s in scheduler.lateness_samples_s()]
    return samples, scheduler


def naive(seconds: float) -> tuple[list[int], list[int]]:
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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="per loop (default 10)")
    parser.add_argument("--chunks", type=int, default=10, help="interleaved slices")
    parser.add_argument("--spin-us", type=float, default=200.0, help="spin window (µs)")
    parser.add_argument("--fifo", type=int, default=0, help="SCHED_FIFO priority (0 = off)")
    parser.add_argument("--cpu", type=int, default=-1, help="pin to this CPU (-1 = off)")
    parser.add_argument("--timer-slack-ns", type=int, default=0, help="0 = default slack")
    parser.add_argument("--gc-freeze", action="store_true", help="gc.freeze() + gc.disable()")
    args = parser.parse_args()

    report = apply_realtime(args.fifo, args.cpu, args.gc_freeze, args.timer_slack_ns)
    print(
        f"1 kHz for {args.seconds:g} s per loop in {args.chunks} interleaved slices; "
        f"real-time settings: {report.summary()}"
    )
    slice_s = args.seconds / args.chunks
    ours_ns: list[int] = []
    naive_ns: list[int] = []
    naive_drift_ns: list[int] = []
    sleep_ns: list[int] = []
    ticks = overruns = missed = 0
    for _ in range(args.chunks):
        samples, scheduler = ours(slice_s, args.spin_us * 1e-6)
        ours_ns += samples
        stats = scheduler.stats()
        ticks += stats.ticks
        overruns += stats.overruns
        missed += stats.missed_ticks
        overshoot, drift = naive(slice_s)
        naive_ns += overshoot
        naive_drift_ns += drift
        sleep_ns += sleep_only(slice_s)
    if args.gc_freeze:
        release_gc()

    rows = [
        (f"scheduler (sleep + {args.spin_us:g} µs spin)", ours_ns),
        ("naive time.sleep(period), overshoot", naive_ns),
        ("naive time.sleep(period), drift vs grid", naive_drift_ns),
        ("absolute-deadline sleep only", sleep_ns),
    ]
    print(f"{'loop':44s} {'median µs':>10s} {'p99 µs':>10s} {'max µs':>10s}")
    for label, samples in rows:
        median, p99, worst = summary_us(samples)
        print(f"{label:44s} {median:10.1f} {p99:10.1f} {worst:10.1f}")
    ours_p99 = summary_us(ours_ns)[1]
    naive_p99 = summary_us(naive_ns)[1]
    print(f"scheduler: ticks {ticks}, overruns {overruns}, missed {missed}")
    ratio = ours_p99 / naive_p99 if naive_p99 > 0 else float("nan")
    print(f"p99 ratio scheduler / naive overshoot = {ratio:.3f} (target ≤ 0.3; p99 ≤ 100 µs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
