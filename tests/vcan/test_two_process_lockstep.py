"""TCU and plant as two processes on vcan0, in lockstep, checked through a real candump capture.

One run serves every test here (module fixture ``lockstep_run``): ``plant-sim run`` and
``tcu run``, both ``--interface socketcan --channel vcan0 --time-mode lockstep``, with a real
``candump -L vcan0`` capturing in the background, for the default scenario (gear 1 at 8 m/s,
60 N·m, the VCU requests gear 2 at 0.1 s). While the run goes, ``cansend`` puts
``BAD_CRC_FRAMES`` SAC_Status frames with a wrong CRC on the bus; their values (actuator FAULT,
sleeve 25 mm towards gear 2) would change the TCU's behaviour if it took them.

The same scenario runs first in this process on python-can's virtual bus
(``cosim.run.run_cosim``): the reference for phases and KPIs. Lockstep makes the frame
exchange identical (each tick consumes exactly what the peers sent in the previous one), so
the two-process run must give the same phases and KPIs.

The capture is checked through what the real ``cantools decode`` prints: candump timestamps
are guest wall-clock times, not simulated time, so cycle times are checked per simulated tick
(frames split at their sender's SIM_TickDone markers), which is exact in lockstep.
"""

from __future__ import annotations

import itertools
import json
import re
import subprocess
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import pytest
from vcan_runs import (
    DecodedFrame,
    ServiceProcess,
    TickedFrame,
    assign_ticks,
    cantools_decode,
    cli,
    counter_breaks,
    fail_with,
    lockstep_args,
)

from can_io.codec import Codec
from cosim.run import CosimResult, CosimScenario, run_cosim

# The module fixture's run (setup of the first test) needs minutes in the emulated guest, more
# when the plant's compiled kernel is not cached for the guest's CPU yet.
pytestmark = pytest.mark.timeout(900)

DURATION_S = 1.1
"""Simulated time of the run: the shift requested at 0.1 s is back IN_GEAR by about 0.93 s."""
TICK_S = 0.001
TICKS = round(DURATION_S / TICK_S)
KPI_REL_TOLERANCE = 0.05
"""The acceptance bound against the virtual-bus run (the runs are expected to be identical)."""

# The guest's CPU is emulated: one lockstep tick of both processes takes about 0.1 s of wall
# time there (0.5 ms on a host), and each process needs 20-40 s to import and load the
# compiled plant kernel. The lockstep timeouts are raised so a slow start or a slow tick is
# not taken for a lost peer.
LOCKSTEP_CONFIG = """\
[service]
lockstep_startup_timeout_s = 300.0
lockstep_peer_timeout_s = 120.0
"""
RUN_TIMEOUT_S = 420.0
DECODE_TIMEOUT_S = 180.0
REPLAY_TIMEOUT_S = 180.0
REPLAY_RECEIVE_BUFFER_BYTES = 16 * 1024 * 1024

BAD_CRC_FRAMES = 3
"""SAC_Status frames with a wrong CRC injected with cansend while the run goes."""
INJECT_SPACING_S = 0.05
"""Wall time between injections, kept short so all of them land inside the run even where a
lockstep tick takes well under a millisecond. Even back to back, the RX error level (+1 per
bad frame, -1 per good one) rises to BAD_CRC_FRAMES at most, under the invalidity threshold
of 5, so SAC_Status never turns invalid and the exchange stays the reference's."""
BAD_SAC_VALUES = {
    "ActuatorState": 4,  # FAULT: taken, it would latch ACTUATOR_REPORTED_FAULT
    "SleevePosition_m": 0.025,  # 25 mm towards gear 2 while gear 1 is engaged
    "SleeveVelocity_m_s": 2.5,
    "ShiftForceActual_N": 900.0,
}

SHIFT_PHASES = ("TORQUE_REDUCTION", "DISENGAGE", "SPEED_SYNC", "ENGAGE", "TORQUE_RESTORE")
PHASE_LINE = re.compile(r"^\[\s*(?P<t>[0-9.]+) s\] phase (?P<phase>\w+)$")
SUMMARY_RX_FAULTS = re.compile(r"RX faults (?P<n>\d+)")


def bad_crc_payloads(codec: Codec) -> list[bytes]:
    """SAC_Status payloads with far-off values whose CRC byte is wrong (checked here)."""
    payloads = []
    for counter in range(BAD_CRC_FRAMES):
        good = bytearray(codec.encode_payload("SAC_Status", BAD_SAC_VALUES, counter + 5))
        good[0] ^= 0x5A
        assert not codec.check_e2e("SAC_Status", good)
        payloads.append(bytes(good))
    return payloads


@dataclass
class LockstepRun:
    folder: Path
    capture_path: Path
    decoded: list[DecodedFrame]
    ticked: list[TickedFrame]
    tcu: ServiceProcess
    plant: ServiceProcess
    plant_kpis: dict[str, Any]
    reference: CosimResult
    injected: list[bytes]
    wall_s: float


@pytest.fixture(scope="module")
def lockstep_run(
    module_candump_capture: Callable[..., Any],
    vcan_channel: str,
    tmp_path_factory: pytest.TempPathFactory,
    plant_kernel_cached: None,
) -> Iterator[LockstepRun]:
    codec = Codec()
    folder = tmp_path_factory.mktemp("lockstep")
    reference = run_cosim(CosimScenario(duration_s=DURATION_S))

    common = lockstep_args(folder, LOCKSTEP_CONFIG, vcan_channel, DURATION_S)
    kpi_path = folder / "plant_kpis.json"
    started_s = time.monotonic()
    capture = module_candump_capture()
    plant = ServiceProcess(
        "plant", [cli("plant-sim"), "run", *common, "--kpi-out", str(kpi_path)], folder
    )
    tcu = ServiceProcess("tcu", [cli("tcu"), "run", *common], folder)
    injected = bad_crc_payloads(codec)
    try:
        # Inject once the TCU runs its ticks (it is IN_GEAR from the first tick on).
        if not tcu.wait_for_output("phase IN_GEAR", RUN_TIMEOUT_S):
            fail_with("the TCU never reported IN_GEAR", tcu, plant)
        for payload in injected:
            subprocess.run(
                ["cansend", vcan_channel, f"0B0#{payload.hex().upper()}"],
                check=True,
                timeout=60,
            )
            time.sleep(INJECT_SPACING_S)
        tcu_rc = tcu.wait(RUN_TIMEOUT_S)
        plant_rc = plant.wait(RUN_TIMEOUT_S)
    finally:
        tcu.kill()
        plant.kill()
    wall_s = time.monotonic() - started_s
    capture_path = capture.stop()
    if tcu_rc != 0 or plant_rc != 0:
        fail_with(f"exit status tcu {tcu_rc}, plant {plant_rc}", tcu, plant)
    decoded = cantools_decode(capture_path, DECODE_TIMEOUT_S)
    print(f"lockstep two-process run: {wall_s:.1f} s wall for {TICKS} ticks")
    yield LockstepRun(
        folder=folder,
        capture_path=capture_path,
        decoded=decoded,
        ticked=assign_ticks(decoded, codec),
        tcu=tcu,
        plant=plant,
        plant_kpis=json.loads(kpi_path.read_text()),
        reference=reference,
        injected=injected,
        wall_s=wall_s,
    )


def tcu_phase_lines(run: LockstepRun) -> list[tuple[float, str]]:
    lines = []
    for line in run.tcu.stdout().splitlines():
        match = PHASE_LINE.match(line.strip())
        if match:
            lines.append((float(match.group("t")), match.group("phase")))
    return lines


def dedup(items: list[str]) -> list[str]:
    return [item for index, item in enumerate(items) if index == 0 or items[index - 1] != item]


# ----------------------------------------------------------------------------- the capture
def test_capture_decodes_with_cantools_and_replays_with_canplayer(
    lockstep_run: LockstepRun, module_candump_capture: Callable[..., Any]
) -> None:
    """The log is candump's own -L format: cantools decodes every line, python-can reads it,
    and canplayer replays it onto vcan1 frame for frame (a second candump there sees them)."""
    run = lockstep_run
    lines = [line for line in run.capture_path.read_text().splitlines() if line.strip()]
    assert len(run.decoded) == len(lines)
    unknown = [f for f in run.decoded if f.message is None]
    assert unknown == [], f"frames cantools does not know: {unknown[:5]}"
    read_back = list(can.CanutilsLogReader(run.capture_path))
    assert [(m.arbitration_id, bytes(m.data)) for m in read_back] == [
        (f.frame_id, f.data) for f in run.decoded
    ]

    # A receive buffer for the whole replay: a candump slowed by the emulated CPU dropped
    # about a fifth of the frames with the default buffer.
    replay = module_candump_capture("vcan1", receive_buffer_bytes=REPLAY_RECEIVE_BUFFER_BYTES)
    # -t: no timestamps (the original pace was the emulated guest's), -g 1: 1 ms per frame.
    subprocess.run(
        ["canplayer", "-t", "-g", "1", "-I", str(run.capture_path), "vcan1=vcan0"],
        check=True,
        timeout=REPLAY_TIMEOUT_S,
    )
    replayed = list(can.CanutilsLogReader(replay.stop()))
    assert [(m.arbitration_id, bytes(m.data)) for m in replayed] == [
        (f.frame_id, f.data) for f in run.decoded
    ]
    assert all(m.channel == "vcan1" for m in replayed)


def test_every_message_is_sent_at_its_cycle_in_simulated_ticks(lockstep_run: LockstepRun) -> None:
    """Per sender tick (frames split at the sender's SIM_TickDone markers): every cyclic
    message of the DBC is present, exactly once every cycle_time/1 ms ticks, without a gap,
    from its first frame to the end of the run. Tolerance: none, except that the TCU sends no
    command frame in its first tick (INIT until every input was valid once) and one safe-stop
    frame of each command message after its last tick."""
    codec = Codec()
    ticks_by_message: dict[str, list[int]] = defaultdict(list)
    after_end: dict[str, int] = defaultdict(int)
    injected = set(lockstep_run.injected)
    for item in lockstep_run.ticked:
        if item.frame.data in injected:
            continue  # cansend's frames carry SAC_Status's identifier but are not the SAC's
        name = item.frame.message
        assert name is not None
        if item.tick is None:
            after_end[name] += 1
        else:
            ticks_by_message[name].append(item.tick)
    cyclic = {n: s for n, s in codec.messages.items() if s.cycle_time_s is not None}
    assert set(ticks_by_message) >= set(cyclic), set(cyclic) - set(ticks_by_message)
    for name, spec in cyclic.items():
        assert spec.cycle_time_s is not None
        cycle_ticks = round(spec.cycle_time_s / TICK_S)
        ticks = ticks_by_message[name]
        steps = {b - a for a, b in itertools.pairwise(ticks)}
        assert steps == {cycle_ticks}, f"{name}: tick steps {sorted(steps)} != {cycle_ticks}"
        assert ticks[0] < cycle_ticks + 1, f"{name}: first frame only in tick {ticks[0]}"
        assert ticks[-1] > TICKS - 1 - cycle_ticks, f"{name}: last frame in tick {ticks[-1]}"
        expected = TICKS / cycle_ticks
        assert abs(len(ticks) - expected) <= 1, f"{name}: {len(ticks)} frames, {expected:g}"
    # after the run only the TCU's safe-stop command frames, one each
    assert dict(after_end) == {"TCU_ShiftCmd": 1, "TCU_MotorCmd": 1}


def test_counters_advance_by_one_and_crcs_are_valid(lockstep_run: LockstepRun) -> None:
    """Every E2E-protected frame passes the project's CRC check except exactly the injected
    ones, and each message's alive counter (as cantools decoded it) advances by 1 mod 16."""
    codec = Codec()
    injected = set(lockstep_run.injected)
    counters: dict[str, list[int]] = defaultdict(list)
    bad_crc: list[DecodedFrame] = []
    checked = 0
    for frame in lockstep_run.decoded:
        assert frame.message is not None
        spec = codec.message(frame.message)
        if spec.e2e is None:
            continue
        if not codec.check_e2e(frame.message, frame.data):
            bad_crc.append(frame)
            continue
        checked += 1
        counters[frame.message].append(int(frame.signals[spec.e2e.counter_signal]))
        assert frame.data[1] & 0x0F == counters[frame.message][-1]
    assert sorted(f.data for f in bad_crc) == sorted(injected)
    assert checked >= 2 * TICKS  # SAC_Status and TCU_ShiftCmd alone are one each per tick
    protected = {n for n, s in codec.messages.items() if s.e2e is not None}
    assert set(counters) == protected
    for name, sequence in counters.items():
        assert counter_breaks(sequence) == [], f"{name}: {counter_breaks(sequence)[:5]}"


def test_shift_phases_in_order_on_the_bus_and_on_stdout(lockstep_run: LockstepRun) -> None:
    """TCU_Status on the bus walks IN_GEAR -> the five shift phases -> IN_GEAR in gear 2 with
    one completed shift; the phases the TCU prints are the same, at the same simulated times
    as in the virtual-bus run."""
    run = lockstep_run
    status = [f for f in run.decoded if f.message == "TCU_Status"]
    phase_names = {v: k for k, v in PHASE_VALUES.items()}
    on_bus = dedup([phase_names[int(f.signals["ShiftPhase"])] for f in status])
    if on_bus[0] == "INIT":  # the status frame of tick 0, before any input arrived
        on_bus = on_bus[1:]
    assert on_bus == ["IN_GEAR", *SHIFT_PHASES, "IN_GEAR"], on_bus
    last = status[-1].signals
    assert (last["CurrentGear"], last["TargetGear"], last["ShiftCount"]) == (2, 2, 1)
    assert all(f.signals["FaultCode"] in (0, 13) for f in status), "a fault other than GUARD"

    printed = tcu_phase_lines(run)
    expected = [(round(c.time_s, 3), c.phase.name) for c in run.reference.phases]
    assert printed == expected
    assert dedup([p for _, p in printed]) == ["INIT", "IN_GEAR", *SHIFT_PHASES, "IN_GEAR"]


PHASE_VALUES = {
    "INIT": 0,
    "IN_GEAR": 1,
    "TORQUE_REDUCTION": 2,
    "DISENGAGE": 3,
    "SPEED_SYNC": 4,
    "ENGAGE": 5,
    "TORQUE_RESTORE": 6,
    "SAFE_NEUTRAL": 7,
    "FAULT_LATCHED": 8,
}


def test_kpis_match_the_virtual_bus_run(lockstep_run: LockstepRun) -> None:
    """The plant's KPIs (--kpi-out) are within 5 % of the in-process virtual-bus run of the
    same scenario; booleans equal. (Lockstep should make them identical; a difference within
    5 % still passes, and the figures are printed for the record.)"""
    shifts = lockstep_run.plant_kpis["shifts"]
    assert len(shifts) == 1
    measured = shifts[0]
    reference = lockstep_run.reference.shifts[0].metrics.as_dict()
    print("KPI two-process vs virtual bus:")
    for key, value in reference.items():
        print(f"  {key}: {measured[key]!r} vs {value!r}")
    assert measured["engaged"] is True
    for key, value in reference.items():
        if isinstance(value, bool):
            assert measured[key] == value, key
        else:
            assert measured[key] == pytest.approx(value, rel=KPI_REL_TOLERANCE, abs=1e-9), key


def test_bad_crc_frames_are_rejected_and_counted(lockstep_run: LockstepRun) -> None:
    """The TCU counts exactly the injected bad-CRC frames as RX faults (a clean lockstep run
    has none: no timeouts in simulated time), and takes none of their values: no actuator
    fault, no implausible position, the same phases as the virtual-bus run."""
    run = lockstep_run
    on_bus = [f for f in run.decoded if f.data in set(run.injected)]
    assert len(on_bus) == BAD_CRC_FRAMES, "the injected frames are not all in the capture"
    match = SUMMARY_RX_FAULTS.search(run.tcu.stdout())
    assert match is not None, run.tcu.stdout()
    assert int(match.group("n")) == BAD_CRC_FRAMES
    health = [f for f in run.decoded if f.message == "TCU_Health"]
    assert health[-1].signals["RxFaultCount"] == BAD_CRC_FRAMES
    status = [f for f in run.decoded if f.message == "TCU_Status"]
    assert {f.signals["FaultCode"] for f in status} <= {0, 13}
    assert [(round(c.time_s, 3), c.phase.name) for c in run.reference.phases] == (
        tcu_phase_lines(run)
    )
