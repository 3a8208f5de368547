"""The actuator's side of the safety contract against a real crash: the TCU process is killed
(SIGKILL) while it pushes the sleeve in ENGAGE, and the shift actuator must drop its force.

TCU and plant run as two processes on vcan0 in lockstep (as in test_two_process_lockstep.py),
with a real ``candump -L`` capture. The test watches the bus itself: once TCU_Status shows
ENGAGE and a TCU_ShiftCmd with a force follows, it SIGKILLs the TCU. The plant's lockstep
barrier then waits ``lockstep_peer_timeout_s`` of wall time, declares the TCU lost and ticks
on alone, so the actuator's command timeout (10 x 1 ms) runs in the plant's simulated ticks.
Checked through the real ``cantools decode`` of the capture, by the senders' lockstep ticks:
the TCU was commanding a force when it died; SAC_Status shows SAFE_STOP once the command
timeout has run (not before, and at most the lockstep transport later) after the TCU's last
TCU_ShiftCmd, and stays there; the reported force decays to zero behind the actuator's 3 ms lag.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import pytest
from vcan_runs import (
    ServiceProcess,
    TickedFrame,
    assign_ticks,
    cantools_decode,
    cli,
    fail_with,
    lockstep_args,
)

from can_io.codec import Codec
from tcu.types import ActuatorState, ShiftPhase

# the first test to need the plant_kernel_cached fixture pays its compile (minutes under the
# guest's emulated CPU) inside this bound too: 880 s measured on a loaded host
pytestmark = pytest.mark.timeout(1800)

DURATION_S = 0.9
"""Simulated time of both runs: ENGAGE of the shift requested at 0.1 s starts near 0.71 s."""
ACTUATOR_COMMAND_TIMEOUT_TICKS = 10
"""The actuator's TCU_ShiftCmd timeout: 10 x its 1 ms cycle (docs/faults.md)."""
LOCKSTEP_TRANSPORT_TICKS = 2
"""A frame sent in tick k is taken in tick k + 1; one more for the timeout's strict check."""
FORCE_ZERO_TICKS = 30
"""Ticks after SAFE_STOP by which the reported force has decayed below FORCE_ZERO_N (3 ms lag:
300 N x exp(-30/3) = 0.014 N)."""
FORCE_ZERO_N = 1.0
# Guest CPU emulated (about 0.1 s of wall time per lockstep tick there): start-up may take
# minutes; a peer counts as lost after 30 s of silence, far beyond one tick.
LOCKSTEP_CONFIG = """\
[service]
lockstep_startup_timeout_s = 300.0
lockstep_peer_timeout_s = 30.0
"""
# every wait bounded so that together (with the 30 s peer timeout) they stay inside the
# test's bound: a hang fails with its own message
WATCH_TIMEOUT_S = 300.0
RUN_TIMEOUT_S = 300.0
DECODE_TIMEOUT_S = 180.0
PUSH_WINDOW_TICKS = 5
"""The TCU must have commanded a force within this many ticks before it died."""


def wait_for_engagement_push(
    bus: can.BusABC, codec: Codec, timeout_s: float, *processes: ServiceProcess
) -> float | str:
    """Read the bus until TCU_Status has shown ENGAGE and a TCU_ShiftCmd with an enabled,
    nonzero force follows: that force (N). Otherwise, once ``timeout_s`` has passed or one of
    ``processes`` has ended, why not: the last phase seen and the time spent watching."""
    started_s = time.monotonic()
    engaging = False
    last_phase = "none"
    while time.monotonic() < started_s + timeout_s:
        ended = [p.name for p in processes if p.process.poll() is not None]
        if ended:
            return f"{', '.join(ended)} ended; last TCU phase on the bus: {last_phase}"
        frame = bus.recv(0.5)
        if frame is None:
            continue
        decoded = codec.decode(frame)
        if decoded is None:
            continue
        name, values = decoded
        if name == "TCU_Status":
            phase = int(values["ShiftPhase"])
            last_phase = ShiftPhase(phase).name
            engaging = phase == ShiftPhase.ENGAGE
        elif name == "TCU_ShiftCmd" and engaging:
            force_n = float(values["ShiftForceRequest_N"])
            if int(values["ShiftActuatorEnable"]) and force_n != 0.0:
                return force_n
    return f"{timeout_s:g} s watched; last TCU phase on the bus: {last_phase}"


def sent(frames: list[TickedFrame], sender: str, message: str) -> list[TickedFrame]:
    return [f for f in frames if f.sender == sender and f.frame.message == message]


def ticked_signals(frames: list[TickedFrame]) -> list[tuple[int, dict[str, float]]]:
    """(tick, signals) of the frames sent inside a tick (not after the sender's last one)."""
    return [(f.tick, f.frame.signals) for f in frames if f.tick is not None]


def test_killing_the_tcu_mid_engagement_makes_the_actuator_drop_its_force(
    candump_capture: Callable[..., Any],
    socketcan_bus: can.BusABC,
    vcan_channel: str,
    tmp_path: Path,
    plant_kernel_cached: None,
) -> None:
    codec = Codec()
    common = lockstep_args(tmp_path, LOCKSTEP_CONFIG, vcan_channel, DURATION_S)
    capture = candump_capture()
    plant = ServiceProcess("plant", [cli("plant-sim"), "run", *common], tmp_path)
    tcu = ServiceProcess("tcu", [cli("tcu"), "run", *common], tmp_path)
    try:
        pushed = wait_for_engagement_push(socketcan_bus, codec, WATCH_TIMEOUT_S, tcu, plant)
        if isinstance(pushed, str):
            fail_with(f"the TCU never pushed in ENGAGE ({pushed})", tcu, plant)
        tcu.kill()  # SIGKILL: no safe-stop frames, no clean close
        plant_rc = plant.wait(RUN_TIMEOUT_S)
    finally:
        tcu.kill()
        plant.kill()
    capture_path = capture.stop()
    assert tcu.process.returncode == -9, tcu.describe()
    if plant_rc != 0:
        fail_with(f"plant exit status {plant_rc}", tcu, plant)
    print(f"killed the TCU after a {pushed:.1f} N engagement push")

    ticked = assign_ticks(cantools_decode(capture_path, DECODE_TIMEOUT_S), codec)
    commands = sent(ticked, "TCU", "TCU_ShiftCmd")
    assert commands, "no TCU_ShiftCmd in the capture"
    last = commands[-1]
    # frames after the TCU's last SIM_TickDone were sent in the tick it died in
    last_tick = max(tick for tick, _ in ticked_signals([f for f in ticked if f.sender == "TCU"]))
    last_command_tick = last.tick if last.tick is not None else last_tick + 1
    recent = [
        signals
        for tick, signals in ticked_signals(commands)
        if tick >= last_command_tick - PUSH_WINDOW_TICKS
    ]
    assert any(
        int(c["ShiftActuatorEnable"]) == 1 and float(c["ShiftForceRequest_N"]) != 0.0
        for c in recent
    ), f"the kill landed after the push: {recent}"

    after = [
        (tick, signals)
        for tick, signals in ticked_signals(sent(ticked, "SAC", "SAC_Status"))
        if tick > last_command_tick
    ]
    assert after, "the plant sent no SAC_Status after the TCU died"
    states = [(t, int(signals["ActuatorState"])) for t, signals in after]
    stop_ticks = [t for t, state in states if state == ActuatorState.SAFE_STOP]
    assert stop_ticks, states[:20]
    stop_tick = stop_ticks[0]
    print(f"SAFE_STOP {stop_tick - last_command_tick} ticks after the TCU's last command")
    assert (
        ACTUATOR_COMMAND_TIMEOUT_TICKS
        <= stop_tick - last_command_tick
        <= ACTUATOR_COMMAND_TIMEOUT_TICKS + LOCKSTEP_TRANSPORT_TICKS
    ), stop_tick - last_command_tick
    # until the timeout the actuator was still active (it did not stop for another reason);
    # from then on SAFE_STOP holds to the end, and the force decays to zero
    assert all(state == ActuatorState.ACTIVE for t, state in states if t < stop_tick), states
    assert all(state == ActuatorState.SAFE_STOP for t, state in states if t >= stop_tick), states
    settled = [
        abs(float(signals["ShiftForceActual_N"]))
        for t, signals in after
        if t >= stop_tick + FORCE_ZERO_TICKS
    ]
    assert settled, "the run ended before the force had time to decay"
    assert max(settled) < FORCE_ZERO_N, settled[:10]
