"""TCU and plant as two free-running processes on vcan0 (real time), through a real candump.

One run serves every test here (module fixture ``realtime_run``): ``plant-sim run`` in real
time until interrupted, and, once the plant's frames are on the bus, ``tcu run --time-mode
realtime --duration 4``; a real ``candump -L vcan0`` captures everything and the real
``cantools decode`` reads the capture. While the TCU runs, ``cansend`` puts
``BAD_CRC_FRAMES`` SAC_Status frames with a wrong CRC (and an actuator FAULT state) on the bus.

The plant runs with a 100 us model step instead of the shipped 10 us (``COARSE_STEP_S``): the
plant service integrates the whole elapsed wall time in each tick, so where one tick of the
plant takes longer than the simulated time it covers, every tick is longer than the one
before. In the emulated guest at 10 us the plant sent 4 ticks in 17 s and nothing while the
TCU ran; at 100 us (the upshift still engages, checked on the virtual bus) it still ticks only
every 0.3 s or so there (measured 2026-12-14: SAC_Status median period 316 ms while the TCU
ran; TCU_Status 9.8 ms, TCU_Health 99.9 ms, TCU_ShiftCmd 4.6 ms with 800 of 1344 TCU ticks
overrun). On the host a plant tick at 10 us costs about 0.2 ms of CPU in-process, so there
the spiral does not start; in the guest the TCU sees bursts of plant frames and its RX
supervision times out between them (counted as RX faults).

In the CI guest the CPU is emulated (CPython 15-20x slower than on a host, the plant's
floating point far slower still): neither 1 kHz loop keeps its period there, so frames come
late and in bursts. Only what holds on any machine is asserted: every cyclic message present
while the TCU runs, alive counters continuous per message (the sender owns the counter: +1
per frame it actually sends, however late, including the TCU's safe-stop frames at the end),
every CRC valid except the injected ones, the TCU leaves INIT once the plant runs, and no
message faster than its DBC cycle (median period >= 80 % of it). Measured medians are printed;
the shift may or may not complete in the guest.
"""

from __future__ import annotations

import itertools
import re
import subprocess
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from vcan_runs import (
    DecodedFrame,
    ServiceProcess,
    cantools_decode,
    cli,
    counter_breaks,
    fail_with,
    median,
)

from can_io.codec import Codec
from plant_sim.params import DEFAULT_PARAMS_PATH

# The module fixture's run (setup of the first test) needs minutes in the emulated guest, more
# when the plant's compiled kernel is not cached for the guest's CPU yet.
pytestmark = pytest.mark.timeout(900)

TCU_DURATION_S = 4.0
COARSE_STEP_S = 1e-4
BAD_CRC_FRAMES = 3
INJECT_DELAY_S = 0.5
"""Wall time after the TCU's start banner (its loop starts right after) before injecting."""
INJECT_SPACING_S = 0.3
PLANT_READY_TIMEOUT_S = 300.0
RUN_TIMEOUT_S = 300.0
DECODE_TIMEOUT_S = 180.0
PERIOD_FLOOR_FRACTION = 0.8
"""A message's median period must be at least this fraction of its DBC cycle: a sender never
sends faster than its cycle (CyclicTx sends at most one frame per slot). 20 % covers kernel
timestamp jitter of the 1 ms messages (software timestamps, about +-0.2 ms)."""
PHASE_LINE = re.compile(r"^\[\s*(?P<t>[0-9.]+) s\] phase (?P<phase>\w+)$")


@dataclass
class RealtimeRun:
    capture_path: Path
    decoded: list[DecodedFrame]
    tcu: ServiceProcess
    plant: ServiceProcess
    tcu_window: list[DecodedFrame]
    """Frames from the TCU's first to its last frame on the bus."""
    injected: list[bytes]


def coarse_params(folder: Path) -> Path:
    """The shipped plant parameters with the model step COARSE_STEP_S."""
    text = DEFAULT_PARAMS_PATH.read_text()
    coarse = re.sub(r"(?m)^step_s = .*$", f"step_s = {COARSE_STEP_S!r}", text)
    assert coarse != text, "no step_s in the shipped parameters"
    path = folder / "coarse_params.toml"
    path.write_text(coarse)
    return path


def bad_crc_payloads(codec: Codec) -> list[bytes]:
    payloads = []
    for counter in range(BAD_CRC_FRAMES):
        frame = bytearray(
            codec.encode_payload(
                "SAC_Status", {"ActuatorState": 4, "SleevePosition_m": 0.025}, counter + 9
            )
        )
        frame[0] ^= 0xA5
        assert not codec.check_e2e("SAC_Status", frame)
        payloads.append(bytes(frame))
    return payloads


@pytest.fixture(scope="module")
def realtime_run(
    module_candump_capture: Callable[..., Any],
    vcan_channel: str,
    tmp_path_factory: pytest.TempPathFactory,
    plant_kernel_cached: None,
) -> Iterator[RealtimeRun]:
    codec = Codec()
    folder = tmp_path_factory.mktemp("realtime")
    bus = ["--interface", "socketcan", "--channel", vcan_channel, "--time-mode", "realtime"]
    config_path = folder / "plant.toml"
    config_path.write_text(f'[service]\nparams = "{coarse_params(folder)}"\n')
    injected = bad_crc_payloads(codec)
    capture = module_candump_capture()
    plant = ServiceProcess(
        "plant", [cli("plant-sim"), "run", "--config", str(config_path), *bus], folder
    )
    tcu: ServiceProcess | None = None
    try:
        deadline = time.monotonic() + PLANT_READY_TIMEOUT_S
        while "0B0#" not in capture.path.read_text(errors="replace"):
            if plant.process.poll() is not None or time.monotonic() > deadline:
                fail_with("the plant never sent SAC_Status", plant)
            time.sleep(0.1)
        tcu = ServiceProcess(
            "tcu", [cli("tcu"), "run", *bus, "--duration", str(TCU_DURATION_S)], folder
        )
        if not tcu.wait_for_output("TCU on ", RUN_TIMEOUT_S):
            fail_with("the TCU did not start", tcu, plant)
        time.sleep(INJECT_DELAY_S)
        for payload in injected:
            subprocess.run(
                ["cansend", vcan_channel, f"0B0#{payload.hex().upper()}"], check=True, timeout=60
            )
            time.sleep(INJECT_SPACING_S)
        tcu_rc = tcu.wait(RUN_TIMEOUT_S)
        plant_rc = plant.interrupt(RUN_TIMEOUT_S)
    finally:
        plant.kill()
        if tcu is not None:
            tcu.kill()
    capture_path = capture.stop()
    if tcu_rc != 0 or plant_rc != 0:
        fail_with(f"exit status tcu {tcu_rc}, plant {plant_rc}", tcu, plant)
    decoded = cantools_decode(capture_path, DECODE_TIMEOUT_S)
    tcu_ids = {codec.message(n).frame_id for n in codec.messages_sent_by("TCU")}
    tcu_indexes = [i for i, f in enumerate(decoded) if f.frame_id in tcu_ids]
    assert tcu_indexes, "no TCU frame in the capture"
    window = decoded[tcu_indexes[0] : tcu_indexes[-1] + 1]
    yield RealtimeRun(capture_path, decoded, tcu, plant, window, injected)


def test_every_cyclic_message_present_while_the_tcu_runs(realtime_run: RealtimeRun) -> None:
    codec = Codec()
    cyclic = {n for n, s in codec.messages.items() if s.cycle_time_s is not None}
    seen = {f.message for f in realtime_run.tcu_window}
    assert cyclic <= seen, cyclic - seen
    unknown = [f for f in realtime_run.decoded if f.message is None]
    assert unknown == []


def test_counters_continuous_and_crcs_valid(realtime_run: RealtimeRun) -> None:
    codec = Codec()
    counters: dict[str, list[int]] = defaultdict(list)
    for frame in realtime_run.decoded:
        assert frame.message is not None
        spec = codec.message(frame.message)
        if spec.e2e is None or frame.data in realtime_run.injected:
            continue
        assert codec.check_e2e(frame.message, frame.data), f"bad CRC: {frame}"
        counters[frame.message].append(int(frame.signals[spec.e2e.counter_signal]))
    protected = {n for n, s in codec.messages.items() if s.e2e is not None}
    assert set(counters) == protected
    for name, sequence in counters.items():
        assert counter_breaks(sequence) == [], f"{name}: {counter_breaks(sequence)[:5]}"


def test_tcu_leaves_init_once_the_plant_runs(realtime_run: RealtimeRun) -> None:
    status = [f for f in realtime_run.decoded if f.message == "TCU_Status"]
    phases = [int(f.signals["ShiftPhase"]) for f in status]
    assert any(p != 0 for p in phases), "TCU_Status never left INIT"
    printed = [
        m.group("phase")
        for line in realtime_run.tcu.stdout().splitlines()
        if (m := PHASE_LINE.match(line.strip()))
    ]
    # The first tick may already see valid inputs (plant frames queued since the TCU opened
    # its socket) and print IN_GEAR straight away; either way it must not stay in INIT.
    assert printed[:1] in (["INIT"], ["IN_GEAR"]), realtime_run.tcu.stdout()
    assert any(p != "INIT" for p in printed), realtime_run.tcu.stdout()
    print("TCU phases (real time):", printed)
    print("TCU summary:", realtime_run.tcu.stdout().strip().splitlines()[-1])


def test_periods_are_never_shorter_than_the_dbc_cycle(realtime_run: RealtimeRun) -> None:
    codec = Codec()
    times: dict[str, list[float]] = defaultdict(list)
    for frame in realtime_run.tcu_window:
        assert frame.message is not None
        times[frame.message].append(frame.timestamp_s)
    print("median period while the TCU ran (real time, this machine):")
    for name, spec in codec.messages.items():
        if spec.cycle_time_s is None or len(times[name]) < 3:
            continue
        stamps = times[name]
        periods = [b - a for a, b in itertools.pairwise(stamps)]
        period_s = median(periods)
        print(
            f"  {name}: {period_s * 1e3:.2f} ms (DBC {spec.cycle_time_s * 1e3:g} ms), "
            f"{len(stamps)} frames"
        )
        assert period_s >= PERIOD_FLOOR_FRACTION * spec.cycle_time_s, name


def test_bad_crc_frames_are_counted(realtime_run: RealtimeRun) -> None:
    """The injected frames reached the bus while the TCU ran, and its RX fault count is at least
    their number. (In real time in the guest the count also holds timeouts, so only a lower bound
    is honest here. That the values of a bad frame are never taken is pinned by the lockstep
    test: here the fault code they would cause, ACTUATOR_REPORTED_FAULT, also follows from the
    actuator's own SAFE_STOP whenever the slow guest delays the TCU's commands beyond 10 ms.)"""
    run = realtime_run
    window = [f for f in run.tcu_window if f.data in run.injected]
    assert len(window) == BAD_CRC_FRAMES, "injected frames missing while the TCU ran"
    match = re.search(r"RX faults (\d+)", run.tcu.stdout())
    assert match is not None, run.tcu.stdout()
    assert int(match.group(1)) >= BAD_CRC_FRAMES
