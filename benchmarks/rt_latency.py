"""Real-time mode: sensor frame received → command frame sent, both services free-running.

The TCU service and the plant service run in real time in one process, each in its own thread
on its own absolute-deadline loop (as :func:`cosim.run.run_cosim` does with
``time_mode="realtime"``), on a python-can virtual bus. Nothing in ``tcu/`` is changed: the
TCU's bus object is wrapped from outside. python-can's virtual bus stamps each frame with
``time.time()`` when it is sent and delivers it at once, so a ``SAC_Status`` frame's timestamp
is the moment it is available to the TCU; the wrapper notes when the TCU drains it (the start
of its next tick) and when the TCU's next ``TCU_ShiftCmd`` leaves. Latency = command sent −
sensor frame available; it splits into the wait for the tick and the work of the tick.

What bounds it: a frame waits up to one base period (1 ms) for the next tick, plus the tick's
own work (the TCU cycle benchmark) and the scheduler's lateness; both loops share one Python
interpreter (the GIL) on this machine, which adds to both.

Run with the default scheduling and with the real-time settings of ``[scheduler]`` (SCHED_FIFO
for the TCU thread, gc frozen, 1 ns timer slack), each in a fresh process.

Standalone: ``.venv/bin/python -m benchmarks.rt_latency [--seconds 5] [--realtime] [--json]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import threading
import time
import uuid
from typing import Any

from benchmarks.report import (
    BenchResult,
    distribution,
    format_result,
    ratio,
    result_from_json,
    result_json,
    single,
)

REALTIME_PRIORITY = 50


def measure(seconds: float, realtime: bool) -> BenchResult:
    started = time.perf_counter()
    from can_io.bus import BusConfig, BusesConfig, distinct_buses
    from can_io.codec import Codec
    from plant_sim.nodes import ShiftEvent
    from plant_sim.params import load_params
    from plant_sim.service import PlantService, PlantServiceConfig, Scenario
    from tcu.config import TcuConfig
    from tcu.service import ServiceConfig, TcuService

    codec = Codec()
    sensor_id = codec.message("SAC_Status").frame_id
    command_id = codec.message("TCU_ShiftCmd").frame_id
    buses = BusesConfig.shared(BusConfig(interface="virtual", channel=f"bench-{uuid.uuid4().hex}"))
    calibration = TcuConfig()
    if realtime:
        calibration = dataclasses.replace(
            calibration,
            scheduler=dataclasses.replace(
                calibration.scheduler,
                realtime_priority=REALTIME_PRIORITY,
                gc_freeze=True,
                timer_slack_ns=1,
            ),
        )
    tcu = TcuService(
        ServiceConfig(
            buses=buses, time_mode="realtime", duration_s=seconds, calibration=calibration
        ),
        codec=codec,
    )
    plant = PlantService(
        PlantServiceConfig(
            buses=buses,
            time_mode="realtime",
            duration_s=seconds,
            params=load_params(),
            scenario=Scenario(shifts=(ShiftEvent(0.5, 2),)),
        ),
        codec=codec,
    )
    pending: list[tuple[float, float]] = []
    latency_us: list[float] = []
    wait_us: list[float] = []
    work_us: list[float] = []
    for bus in distinct_buses(tcu.io.buses):
        original_recv = bus.recv
        original_send = bus.send

        def recv(timeout: float | None = None, _recv: Any = original_recv) -> Any:
            frame = _recv(timeout)
            if frame is not None and frame.arbitration_id == sensor_id:
                pending.append((frame.timestamp, time.time()))
            return frame

        def send(frame: Any, timeout: float | None = None, _send: Any = original_send) -> None:
            _send(frame, timeout)
            if frame.arbitration_id == command_id and pending:
                sent = time.time()
                for available, drained in pending:
                    latency_us.append((sent - available) * 1e6)
                    wait_us.append((drained - available) * 1e6)
                    work_us.append((sent - drained) * 1e6)
                pending.clear()

        bus.recv = recv  # type: ignore[method-assign]
        bus.send = send  # type: ignore[method-assign, assignment]

    errors: list[BaseException] = []

    def guarded(run: Any) -> None:
        try:
            run(seconds)
        except BaseException as exc:  # reported after both stopped
            errors.append(exc)
            tcu.request_stop()
            plant.request_stop()

    threads = [threading.Thread(target=guarded, args=(s.run,), daemon=True) for s in (plant, tcu)]
    try:
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=seconds + 30.0)
    finally:
        tcu.request_stop()
        plant.request_stop()
        tcu.close()
        plant.close()
    if errors:
        raise errors[0]
    stats = tcu.scheduler.stats()
    settings = {
        "TCU thread real-time settings": tcu.realtime_report.summary(),
        "plant thread": "default scheduling, its own sleep+spin loop",
    }
    total = distribution("sensor available -> command sent", "ours", latency_us)
    result = BenchResult(
        name=f"rt_latency_{'realtime' if realtime else 'default'}",
        title=f"real-time mode, SAC_Status -> TCU_ShiftCmd latency, {seconds:g} s, "
        + ("real-time settings requested" if realtime else "default scheduling"),
        baseline="the bound one period + one cycle: a frame waits up to 1 ms for the next tick",
        method="TCU and plant services free-running in two threads, virtual bus; the TCU's bus "
        "object wrapped to time drain and send against the frame's send timestamp",
        figures=[
            total,
            distribution("  wait for the TCU tick (available -> drained)", "ours", wait_us),
            distribution("  tick work (drained -> command sent)", "ours", work_us),
            single("bound: one base period", "baseline", 1000.0, "us"),
            single("TCU scheduler lateness p99", "info", stats.lateness_p99_s * 1e6, "us"),
            single("TCU scheduler lateness max", "info", stats.lateness_max_s * 1e6, "us"),
            single("TCU overruns", "info", float(stats.overruns), "count"),
            single("TCU missed ticks", "info", float(stats.missed_ticks), "count"),
            single("plant overruns", "info", float(getattr(plant, "overruns", 0)), "count"),
        ],
        ratios=[
            ratio(
                "median / 1 ms period",
                total.median,
                1000.0,
                "0..1 + work: the wait is the phase offset of the two 1 kHz loops",
            ),
            ratio("p99 / 1 ms period", total.p99, 1000.0, "<= about 1.2 when ticks are on time"),
        ],
        settings=settings,
        notes=[
            "both loops keep absolute 1 ms grids, so the wait is set by their phase offset "
            "(fixed for a run, anywhere in 0..1 ms), not spread uniformly",
            "both services share one interpreter (GIL) and this 2-core machine's other load",
        ],
    )
    result.wall_s = time.perf_counter() - started
    return result


def run_in_subprocess(seconds: float, realtime: bool) -> BenchResult:
    command = [sys.executable, "-m", "benchmarks.rt_latency", "--seconds", str(seconds), "--json"]
    if realtime:
        command.append("--realtime")
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"rt_latency subprocess failed: {done.stderr.strip()[-400:]}")
    return result_from_json(json.loads(done.stdout.strip().splitlines()[-1]))


def run(quick: bool) -> list[BenchResult]:
    seconds = 0.3 if quick else 5.0
    return [run_in_subprocess(seconds, realtime) for realtime in (False, True)]


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--realtime", action="store_true", help="SCHED_FIFO etc. for the TCU")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.seconds <= 0:
        parser.error("--seconds must be > 0")
    result = measure(args.seconds, args.realtime)
    print(json.dumps(result_json(result)) if args.json else format_result(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
