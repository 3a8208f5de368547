"""The TCU as a CAN node: received frames → supervision → :class:`TcuCore` → frames to send.

Pure with respect to time and I/O: the caller hands in the frames received and the current
time (wall or simulated) and sends what comes back. The service (:mod:`tcu.service`) runs it
from the fixed-rate scheduler in either time mode.

Start-up: until every input message has been valid once, the node sends only its status and
health messages — no shift or motor command frames at all ("no commands until inputs are
valid"). From then on the command messages are sent every cycle; when inputs fail later the
core itself commands the safe values (actuator disabled, motor off) on those frames.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import can

from can_io.codec import Codec
from can_io.contract import number_signals, signal_values
from can_io.rx import RxSupervisor
from can_io.tx import CyclicTx
from tcu.config import TcuConfig
from tcu.core import TcuCore
from tcu.types import (
    ActuatorState,
    InverterState,
    MotorMode,
    ShiftPhase,
    ShiftRequest,
    TcuInputs,
    TcuOutputs,
)

NODE_NAME = "TCU"
COMMAND_MESSAGES = ("TCU_ShiftCmd", "TCU_MotorCmd")
STATUS_MESSAGES = ("TCU_Status", "TCU_Health")
INPUT_MESSAGES = ("SAC_Status", "INV_Status", "TSM_Speeds", "VCU_Request", "VCU_Vehicle")
MANUAL_REQUEST_MESSAGE = "TESTER_ShiftRequest"
CLEAR_FAULTS_MESSAGE = "TESTER_ClearFaults"

# Which DBC node each input message comes from, for the "no valid inputs from ..." report.
_INPUT_SENDER = {
    "SAC_Status": "SAC",
    "INV_Status": "INV",
    "TSM_Speeds": "TSM",
    "VCU_Request": "VCU",
    "VCU_Vehicle": "VCU",
}
_ACTUATOR_STATES = {int(s): s for s in ActuatorState}
_INVERTER_STATES = {int(s): s for s in InverterState}
_SHIFT_REQUESTS = {int(s): s for s in ShiftRequest}


ACTUATOR_QUEUE_HOLD_S = 0.02
"""How long after a burst of SAC_Status frames their values still count as held up (s): a
delayed frame ahead of them releases a burst every cycle of the delayed message (5 ms)."""


def _age_s(last_update_s: float | None, now_s: float) -> float:
    """Age (s) of a message's values; infinite before the first frame."""
    return math.inf if last_update_s is None else max(0.0, now_s - last_update_s)


@dataclass(frozen=True)
class HealthFigures:
    """Scheduler and bus health reported in TCU_Health."""

    overruns: int = 0
    worst_lateness_s: float = 0.0


class TcuNode:
    """One TCU: RX supervision, the core, cyclic TX. Construct once; :meth:`tick` each cycle."""

    def __init__(
        self,
        codec: Codec,
        config: TcuConfig,
        *,
        health: Callable[[], HealthFigures] | None = None,
    ) -> None:
        self.codec = codec
        self.config = config
        self.core = TcuCore(config)
        self.rx = RxSupervisor(codec, INPUT_MESSAGES)
        # the plain numbers into TcuInputs and out of TcuOutputs (the states, flags and ages
        # around them are mapped below)
        self.input_signals = {name: number_signals(codec, name) for name in INPUT_MESSAGES}
        self.command_signals = {name: number_signals(codec, name) for name in COMMAND_MESSAGES}
        self.status_tx = CyclicTx(codec, STATUS_MESSAGES)
        self.command_tx: CyclicTx | None = None
        self._manual_id = codec.message(MANUAL_REQUEST_MESSAGE).frame_id
        self._clear_id = codec.message(CLEAR_FAULTS_MESSAGE).frame_id
        self.clears_done = 0
        self.clears_refused = 0
        self._health = health or HealthFigures
        self._last_time_s: float | None = None
        self.manual_requests = 0
        self.frames_sent = 0
        self.last_outputs: TcuOutputs | None = None
        self.last_inputs: TcuInputs | None = None
        self.commands_started_s: float | None = None
        self._health_cycle_s = codec.message("TCU_Health").cycle_time_s or 0.1
        self._next_health_s = -float("inf")
        # SAC_Status arriving in bursts was held up on the way (see _watch_actuator_queue)
        self._sac_cycle_s = codec.message("SAC_Status").cycle_time_s or 0.001
        self._sac_updates = 0
        self._sac_queue_s = 0.0
        self._sac_queued_until_s = -math.inf

    # ----------------------------------------------------------------- the cycle
    def receive(self, frames: Iterable[can.Message], now_s: float) -> None:
        """Supervise received frames; a TESTER_ShiftRequest becomes a manual shift request,
        a TESTER_ClearFaults a clear of the latched fault code where no shift is running."""
        for frame in frames:
            tester = not (frame.is_extended_id or frame.is_error_frame or frame.is_remote_frame)
            if tester and frame.arbitration_id == self._manual_id:
                decoded = self.codec.decode(frame)
                if decoded is not None:
                    self.manual_requests += 1
                    self.core.request_shift(int(decoded[1]["RequestedGear"]))
                continue
            if tester and frame.arbitration_id == self._clear_id:
                decoded = self.codec.decode(frame)
                if decoded is not None and int(decoded[1]["ClearLatchedFaults"]) == 1:
                    if self.core.clear_faults_when_idle():
                        self.clears_done += 1
                    else:
                        self.clears_refused += 1
                continue
            self.rx.process(frame, now_s)

    def tick(self, now_s: float, dt_s: float | None = None) -> list[can.Message]:
        """Run one control cycle at ``now_s`` (s); returns the frames due for sending.

        ``dt_s``: time since the previous cycle; by default ``now_s`` minus the previous
        ``now_s``. Callers with an exact tick (the scheduler's integer-ns deadlines) pass it,
        so that float round-off in ``now_s`` never shifts a ramp's end by a tick.
        """
        if dt_s is None:
            dt_s = (
                self.config.scheduler.base_period_s
                if self._last_time_s is None
                else now_s - self._last_time_s
            )
        self._last_time_s = now_s
        self.rx.update(now_s)
        self._watch_actuator_queue(now_s, dt_s)
        inputs = self._inputs(now_s)
        outputs = self.core.step(inputs, dt_s)
        self.last_inputs = inputs
        self.last_outputs = outputs
        if self.command_tx is None and not self.missing_inputs():
            self.command_tx = CyclicTx(self.codec, COMMAND_MESSAGES, start_s=now_s)
            self.commands_started_s = now_s
        frames: list[can.Message] = []
        if self.command_tx is not None:
            self._set_command_values(outputs)
            frames.extend(self.command_tx.due(now_s))
        self._set_status_values(outputs, now_s)
        frames.extend(self.status_tx.due(now_s))
        self.frames_sent += len(frames)
        return frames

    def safe_stop_frames(self, now_s: float) -> list[can.Message]:
        """One frame of each command message with the safe values (actuator off, motor off).

        Sent once on a clean stop so that the actuator and inverter do not have to wait for
        their command timeouts.
        """
        if self.command_tx is None:
            return []
        # In the alive-counter sequence of the cyclic frames: with a counter of its own the
        # receivers' counter check would drop the frame (unless the sequence was at 15).
        return [
            self.command_tx.frame_now(
                "TCU_ShiftCmd", {"ShiftActuatorEnable": 0, "ShiftForceRequest_N": 0.0}, now_s
            ),
            self.command_tx.frame_now(
                "TCU_MotorCmd",
                {
                    "MotorModeRequest": int(MotorMode.OFF),
                    "MotorTorqueRequest_Nm": 0.0,
                    "MotorSpeedRequest_rad_s": 0.0,
                },
                now_s,
            ),
        ]

    # ----------------------------------------------------------------- reporting
    def missing_inputs(self) -> list[str]:
        """Input messages not valid now, as ``"SAC (SAC_Status)"`` strings."""
        return [
            f"{_INPUT_SENDER[name]} ({name})" for name in INPUT_MESSAGES if not self.rx.valid(name)
        ]

    def rx_fault_count(self) -> int:
        """What ``TCU_Health.RxFaultCount`` reports: the receive supervision's faults (not the
        start-up timeouts of inputs that had not arrived yet) and the frames ignored as having
        no place in the contract (unknown or extended identifiers, remote and error frames)."""
        return self.rx.total_faults() + self.rx.bus_counters.ignored

    def rx_startup_timeouts(self) -> int:
        """Inputs that had not arrived yet when their timeout ran out (a start before peers)."""
        messages = sum(self.rx.counters(name).startup_timeouts for name in self.rx.message_names)
        return messages + self.rx.bus_counters.bus_startup_timeouts

    @property
    def phase(self) -> ShiftPhase:
        return self.core.phase

    def _watch_actuator_queue(self, now_s: float, dt_s: float) -> None:
        """Notice SAC_Status frames that arrive in a burst: held up behind other frames (a
        delayed frame ahead of them in a FIFO), so their values are older than their arrival.

        More frames in one cycle than its length explains (plus one of jitter) means the
        oldest waited at least (n - 1) cycles; for ACTUATOR_QUEUE_HOLD_S after such a burst
        the values count as at least that old (``TcuInputs.actuator_age_s``), which keeps
        the position loop open and the freshness-based checks paused.
        """
        updates = self.rx.update_count("SAC_Status")
        frames = updates - self._sac_updates
        self._sac_updates = updates
        explained = math.floor(dt_s / self._sac_cycle_s + 1e-9) + 2
        if frames > explained:
            self._sac_queue_s = (frames - 1) * self._sac_cycle_s
            self._sac_queued_until_s = now_s + ACTUATOR_QUEUE_HOLD_S

    def _actuator_age_s(self, now_s: float) -> float:
        age_s = _age_s(self.rx.last_update_s("SAC_Status"), now_s)
        if now_s < self._sac_queued_until_s:
            return max(age_s, self._sac_queue_s)
        return age_s

    # ----------------------------------------------------------------- mapping
    def _inputs(self, now_s: float) -> TcuInputs:
        rx = self.rx
        sac = rx.latest("SAC_Status")
        inv = rx.latest("INV_Status")
        request = rx.latest("VCU_Request")
        actuator_state = _ACTUATOR_STATES.get(int(sac["ActuatorState"]))
        inverter_state = _INVERTER_STATES.get(int(inv["InverterState"]))
        shift_request = _SHIFT_REQUESTS.get(int(request["ShiftRequest"]))
        numbers: dict[str, float] = {}
        for message, fields in self.input_signals.items():
            values = rx.latest(message)
            for signal, field in fields.items():
                numbers[field] = float(values[signal])
        return TcuInputs(
            time_s=now_s,
            **numbers,
            actuator_state=ActuatorState.FAULT if actuator_state is None else actuator_state,
            actuator_valid=rx.valid("SAC_Status") and actuator_state is not None,
            inverter_state=InverterState.FAULT if inverter_state is None else inverter_state,
            inverter_valid=rx.valid("INV_Status") and inverter_state is not None,
            speed_valid=rx.valid("TSM_Speeds"),
            shift_request=ShiftRequest.NONE if shift_request is None else shift_request,
            vehicle_valid=rx.valid("VCU_Request")
            and rx.valid("VCU_Vehicle")
            and shift_request is not None,
            actuator_age_s=self._actuator_age_s(now_s),
            inverter_age_s=_age_s(rx.last_update_s("INV_Status"), now_s),
        )

    def _set_command_values(self, outputs: TcuOutputs) -> None:
        assert self.command_tx is not None
        shift = signal_values(self.command_signals["TCU_ShiftCmd"], outputs)
        shift["ShiftActuatorEnable"] = int(outputs.shift_actuator_enable)
        self.command_tx.set_values("TCU_ShiftCmd", shift)
        motor = signal_values(self.command_signals["TCU_MotorCmd"], outputs)
        motor["MotorModeRequest"] = int(outputs.motor_mode)
        self.command_tx.set_values("TCU_MotorCmd", motor)

    def _set_status_values(self, outputs: TcuOutputs, now_s: float) -> None:
        self.status_tx.set_values(
            "TCU_Status",
            {
                "ShiftPhase": int(outputs.phase),
                "CurrentGear": int(outputs.current_gear),
                "TargetGear": int(outputs.target_gear),
                "FaultCode": int(outputs.fault_code),
                "ShiftCount": outputs.shift_count & 0xFFFF,
            },
        )
        if now_s + 1e-9 < self._next_health_s:
            return  # TCU_Health goes out every 100 ms: no need to count faults every tick
        self._next_health_s = now_s + self._health_cycle_s
        health = self._health()
        self.status_tx.set_values(
            "TCU_Health",
            {
                "SchedOverruns": min(health.overruns, 0xFFFF),
                "SchedWorstLateness_s": health.worst_lateness_s,
                "RxFaultCount": min(self.rx_fault_count(), 0xFFFF),
                "TxCount": self.frames_sent & 0xFFFF,
            },
        )
