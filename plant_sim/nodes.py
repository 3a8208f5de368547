"""The plant as CAN nodes: shift actuator (SAC), EM inverter (INV), transmission sensors (TSM)
and the vehicle/driver side (VCU), speaking the DBC.

:class:`PlantNodes` decodes the TCU's commands, steps the :class:`~plant_sim.plant.Plant`, and
returns every sensor and status frame due at its DBC cycle time (counters and CRC filled).
Which nodes it plays is configurable: a node left out is not transmitted, so a real ECU can
take its place on the bus.

Actuator-side safety contract (what a real smart actuator must do too): when TCU_ShiftCmd has
been missing or failed E2E for longer than its RX timeout (:attr:`command_timeout_s`,
``timeout_cycles`` × 1 ms cycle), the actuator drops its force to zero and reports SAFE_STOP.
The inverter likewise falls back to zero torque when TCU_MotorCmd times out.
"""

from __future__ import annotations

import dataclasses
import operator
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import can
import numpy as np

from can_io.codec import Codec
from can_io.contract import (
    ActuatorState,
    InverterState,
    MotorMode,
    number_signals,
    signal_values,
)
from can_io.rx import DEFAULT_TIMEOUT_CYCLES, RxSupervisor
from can_io.tx import CyclicTx
from plant_sim.metrics import ShiftTrace
from plant_sim.plant import Plant, PlantInputs, PlantOutputs

if TYPE_CHECKING:
    from plant_sim.faults import PlantFaultInjector

PLAYABLE_NODES: tuple[str, ...] = ("SAC", "INV", "TSM", "VCU")
# times are sums of ticks: an event at a tick's time counts though the sum falls short of it
TIME_EPS_S = 1e-9
# what the plant's nodes send, and where PlantOutputs gives the numbers (VCU_Request's come from
# the driving scenario)
STATUS_MESSAGES = ("SAC_Status", "INV_Status", "TSM_Speeds", "VCU_Vehicle")
COMMAND_MESSAGES = ("TCU_ShiftCmd", "TCU_MotorCmd")
MONITORED_MESSAGES = ("TCU_Status",)


@dataclass(frozen=True)
class ShiftEvent:
    """The driver (VCU) requests ``gear`` (1 or 2) from ``at_s`` (s) on."""

    at_s: float
    gear: int


@dataclass(frozen=True)
class TorqueStep:
    """From ``at_s`` on, the driver asks for ``torque_nm`` (a tip-in or tip-out)."""

    at_s: float
    torque_nm: float


@dataclass(frozen=True)
class DriveScenario:
    """What the VCU does: a driver torque demand (constant, or stepped at given times) and a
    list of shift requests."""

    driver_torque_nm: float = 60.0
    shifts: tuple[ShiftEvent, ...] = ()
    torque_steps: tuple[TorqueStep, ...] = ()

    def driver_torque_at(self, time_s: float) -> float:
        """The driver's torque demand at ``time_s`` (N·m): the last step's, or the initial."""
        return driver_torque_at(self.driver_torque_nm, self.torque_steps, time_s)

    def request_at(self, time_s: float) -> int:
        """The ShiftRequest in force at ``time_s``: the last event's gear, 0 before any."""
        return request_at(self.shifts, time_s)


def request_at(shifts: tuple[ShiftEvent, ...], time_s: float) -> int:
    """The gear of the last of ``shifts`` at or before ``time_s`` (within a rounding error of
    the tick times), else 0."""
    gear = 0
    for event in shifts:
        if event.at_s <= time_s + TIME_EPS_S:
            gear = event.gear
    return gear


def driver_torque_at(initial_nm: float, steps: tuple[TorqueStep, ...], time_s: float) -> float:
    """The torque of the last of ``steps`` at or before ``time_s``, else ``initial_nm``."""
    torque_nm = initial_nm
    for step in steps:
        if step.at_s <= time_s:
            torque_nm = step.torque_nm
    return torque_nm


_ROW = operator.attrgetter(*(f.name for f in dataclasses.fields(PlantOutputs)))


@dataclass
class TraceRecorder:
    """Plant outputs sampled once per node tick, for the shift metrics.

    Kept as plain tuples: a tuple of numbers leaves the garbage collector's sight, where an
    object per tick would make every full collection of a long real-time run walk all of them
    (a 95 ms stall of the plant after 4 s was one; 600 000 rows cost 180 ms per collection).
    """

    rows: list[tuple[Any, ...]] = field(default_factory=list)

    def append(self, outputs: PlantOutputs) -> None:
        self.rows.append(_ROW(outputs))

    def __len__(self) -> int:
        return len(self.rows)

    def last(self) -> PlantOutputs | None:
        """The latest outputs recorded, or None before the first tick."""
        return PlantOutputs(*self.rows[-1]) if self.rows else None

    def trace(self, start_s: float = -np.inf, end_s: float = np.inf) -> ShiftTrace:
        selected = [PlantOutputs(*row) for row in self.rows if start_s <= row[0] <= end_s]
        return ShiftTrace.from_outputs(selected)


class PlantNodes:
    """The plant behind the SAC, INV, TSM and VCU nodes of the DBC."""

    def __init__(
        self,
        codec: Codec,
        plant: Plant,
        scenario: DriveScenario,
        *,
        nodes: Sequence[str] = PLAYABLE_NODES,
        record: bool = True,
    ) -> None:
        unknown = [n for n in nodes if n not in PLAYABLE_NODES]
        if unknown:
            raise ValueError(
                f"plant nodes: cannot play {', '.join(unknown)} "
                f"(playable: {', '.join(PLAYABLE_NODES)})"
            )
        if not nodes:
            raise ValueError("plant nodes: play at least one node")
        self.codec = codec
        self.plant = plant
        self.scenario = scenario
        self.nodes = tuple(nodes)
        self.rx = RxSupervisor(codec, COMMAND_MESSAGES + MONITORED_MESSAGES)
        self.status_signals = {name: number_signals(codec, name) for name in STATUS_MESSAGES}
        self.command_timeout_s = self.rx_timeout_s("TCU_ShiftCmd")
        tx_names = [name for node in self.nodes for name in codec.messages_sent_by(node)]
        cyclic = [name for name in tx_names if codec.message(name).cycle_time_s is not None]
        self.tx = CyclicTx(codec, [n for n in cyclic if not n.startswith("SIM_")])
        self.recorder = TraceRecorder() if record else None
        self._last_time_s: float | None = None
        self._actuator_commanded = False
        self._inverter_commanded = False
        self.last_outputs = plant.outputs()
        self.last_inputs = PlantInputs()
        self.actuator_state = ActuatorState.INIT
        self.inverter_state = InverterState.INIT
        self.safe_stop_events = 0
        self.faults: PlantFaultInjector | None = None
        """Optional fault injection (:mod:`plant_sim.faults`); None: a healthy plant."""

    def rx_timeout_s(self, message_name: str) -> float:
        """RX timeout the supervision applies to ``message_name`` (s)."""
        cycle_s = self.codec.message(message_name).cycle_time_s
        return float("inf") if cycle_s is None else DEFAULT_TIMEOUT_CYCLES * cycle_s

    # ----------------------------------------------------------------- the cycle
    def receive(self, frames: Iterable[can.Message], now_s: float) -> None:
        for frame in frames:
            self.rx.process(frame, now_s)

    def tick(self, now_s: float, dt_s: float | None = None) -> list[can.Message]:
        """Decode commands, advance the plant to ``now_s`` and return the frames due.

        ``dt_s``: the time to advance; by default ``now_s`` minus the previous ``now_s``
        (lockstep passes the exact tick so float round-off never changes the integration).
        """
        if dt_s is None:
            dt_s = 0.0 if self._last_time_s is None else now_s - self._last_time_s
        self._last_time_s = now_s
        self.rx.update(now_s)
        inputs = self._commands()
        if self.faults is not None:
            inputs = self.faults.adjust_inputs(inputs, now_s, self.plant)
        self.last_inputs = inputs
        if dt_s > 0.0:
            outputs = self.plant.step(inputs, dt_s)
        else:
            self.plant.apply_inputs(inputs)
            outputs = self.plant.outputs()
        self.last_outputs = outputs
        if self.recorder is not None:
            self.recorder.append(outputs)
        reported = outputs if self.faults is None else self.faults.reported(outputs, now_s)
        self._set_values(reported, now_s)
        return self.tx.due(now_s)

    def tcu_status(self) -> dict[str, float | int] | None:
        """Last valid TCU_Status values (phase, gears, fault code), or None."""
        if not self.rx.valid("TCU_Status"):
            return None
        return self.rx.values("TCU_Status")

    # ----------------------------------------------------------------- mapping
    def _commands(self) -> PlantInputs:
        shift_ok = self.rx.valid("TCU_ShiftCmd")
        motor_ok = self.rx.valid("TCU_MotorCmd")
        if shift_ok:
            self._actuator_commanded = True
            shift = self.rx.latest("TCU_ShiftCmd")
            enable = bool(shift["ShiftActuatorEnable"])
            force_n = float(shift["ShiftForceRequest_N"]) if enable else 0.0
            self.actuator_state = ActuatorState.ACTIVE if enable else ActuatorState.READY
        else:
            # the safety contract: no valid command → no force
            enable, force_n = False, 0.0
            if self._actuator_commanded and self.actuator_state != ActuatorState.SAFE_STOP:
                self.safe_stop_events += 1
            # INIT until the position sensor is valid (the simulated one is from the first
            # cycle), then READY; SAFE_STOP once commands that came have stopped
            self.actuator_state = (
                ActuatorState.SAFE_STOP if self._actuator_commanded else ActuatorState.READY
            )
        if motor_ok:
            self._inverter_commanded = True
            motor = self.rx.latest("TCU_MotorCmd")
            mode = int(motor["MotorModeRequest"])
            if mode not in (MotorMode.OFF, MotorMode.TORQUE, MotorMode.SPEED):
                mode = MotorMode.OFF
            torque_nm = float(motor["MotorTorqueRequest_Nm"])
            speed_rad_s = float(motor["MotorSpeedRequest_rad_s"])
            self.inverter_state = {
                MotorMode.OFF: InverterState.READY,
                MotorMode.TORQUE: InverterState.TORQUE,
                MotorMode.SPEED: InverterState.SPEED,
            }[MotorMode(mode)]
        else:
            mode, torque_nm, speed_rad_s = MotorMode.OFF, 0.0, 0.0
            self.inverter_state = (
                InverterState.READY if self._inverter_commanded else InverterState.INIT
            )
        return PlantInputs(
            shift_force_request_n=force_n,
            shift_actuator_enable=enable,
            motor_mode=int(mode),
            motor_torque_request_nm=torque_nm,
            motor_speed_request_rad_s=speed_rad_s,
        )

    def _set_values(self, outputs: PlantOutputs, now_s: float) -> None:
        tx = self.tx
        if "SAC" in self.nodes:
            sac = signal_values(self.status_signals["SAC_Status"], outputs)
            sac["ActuatorState"] = self.actuator_state
            tx.set_values("SAC_Status", sac)
        if "INV" in self.nodes:
            inv = signal_values(self.status_signals["INV_Status"], outputs)
            inv["InverterState"] = self.inverter_state
            tx.set_values("INV_Status", inv)
        if "TSM" in self.nodes:
            tx.set_values("TSM_Speeds", signal_values(self.status_signals["TSM_Speeds"], outputs))
        if "VCU" in self.nodes:
            tx.set_values(
                "VCU_Request",
                {
                    "ShiftRequest": self.scenario.request_at(now_s),
                    "DriverTorqueDemand_Nm": self.scenario.driver_torque_at(now_s),
                },
            )
            tx.set_values("VCU_Vehicle", signal_values(self.status_signals["VCU_Vehicle"], outputs))
