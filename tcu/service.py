"""The TCU service: its configuration and :class:`~tcu.node.TcuNode` on the node runtime both
services share (:mod:`can_io.node_runtime`: buses, clock, fixed-rate scheduler, lockstep), in
one of two time modes with the same code.

* ``realtime``: a wall clock drives the scheduler at the base period; each control tick reads
  whatever frames have arrived, runs the node and sends what is due. This is how the TCU runs
  against hardware or a free-running plant on a HIL rig.
* ``lockstep``: a manual clock drives the same scheduler; before each tick the lockstep port
  waits until every peer finished the previous tick and hands over exactly the frames they
  sent in it. Simulated time advances one base period per tick, so a run is reproducible bit
  for bit whatever the machine speed.

Configuration is one TOML file: ``[buses.act]``/``[buses.pt]`` (python-can keys, see
:class:`can_io.bus.BusConfig`), ``[service]`` (time mode, log, duration, lockstep timeouts) and
the calibration sections of :class:`tcu.config.TcuConfig` (``[geometry]``, ``[strategy]``, ...).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import can

from can_io.bus import (
    BusesConfig,
)
from can_io.clock import NS_PER_S, RealtimeReport
from can_io.codec import Codec
from can_io.faulty_bus import FrameFault
from can_io.lockstep import LockstepConfig
from can_io.node_io import NodeIo
from can_io.node_runtime import NodeRuntime, NodeTiming, RealtimeSettings
from can_io.scheduler import Scheduler
from can_io.service_support import override_buses, read_toml
from tcu.config import TcuConfig, TcuConfigError, config_from_mapping
from tcu.node import NODE_NAME, HealthFigures, TcuNode
from tcu.records import ShiftRecorder
from tcu.types import FaultCode, ShiftPhase

TIME_MODES = ("realtime", "lockstep")
LOCKSTEP_PEERS: tuple[str, ...] = ("SAC", "INV", "TSM", "VCU")
"""The nodes a lockstep TCU waits for each tick (the simulated plant plays all four)."""


class ServiceConfigError(ValueError):
    """A service configuration value is wrong; the text names the key (one line)."""


@dataclass(frozen=True)
class ServiceConfig:
    """How the TCU service runs. ``duration_s`` None: until SIGINT/SIGTERM."""

    buses: BusesConfig = field(default_factory=BusesConfig)
    time_mode: str = "realtime"
    duration_s: float | None = None
    log_path: Path | None = None
    log_channel: str | None = None
    """The traffic log's channel label (default: from the powertrain bus, see
    :func:`can_io.service_support.log_channel_of`)."""
    lockstep: LockstepConfig = field(default_factory=lambda: LockstepConfig(LOCKSTEP_PEERS))
    calibration: TcuConfig = field(default_factory=TcuConfig)

    def __post_init__(self) -> None:
        if self.time_mode not in TIME_MODES:
            raise ServiceConfigError(
                f"service.time_mode: {self.time_mode!r} unknown (allowed: {', '.join(TIME_MODES)})"
            )
        if self.duration_s is not None and not (
            math.isfinite(self.duration_s) and self.duration_s > 0
        ):
            raise ServiceConfigError(f"service.duration_s: must be > 0 s, got {self.duration_s}")


_SERVICE_KEYS: dict[str, type | tuple[type, ...]] = {
    "time_mode": str,
    "duration_s": (int, float),
    "log": str,
    "log_channel": str,
    "lockstep_startup_timeout_s": (int, float),
    "lockstep_peer_timeout_s": (int, float),
}


def service_config_from_mapping(document: Mapping[str, Any]) -> ServiceConfig:
    """Build from a parsed TOML document; raises :class:`ServiceConfigError` naming the key."""
    table = dict(document)
    buses_table = table.pop("buses", {})
    service = table.pop("service", {})
    if not isinstance(buses_table, Mapping) or not isinstance(service, Mapping):
        raise ServiceConfigError("[buses] and [service] must be tables")
    try:
        buses = BusesConfig.from_mapping(buses_table)
    except Exception as exc:  # BusOpenError (a RuntimeError): one line naming the key
        raise ServiceConfigError(str(exc)) from None
    for key, value in service.items():
        expected = _SERVICE_KEYS.get(key)
        if expected is None:
            raise ServiceConfigError(
                f"service.{key}: unknown key (known: {', '.join(sorted(_SERVICE_KEYS))})"
            )
        if isinstance(value, bool) or not isinstance(value, expected):
            raise ServiceConfigError(f"service.{key}: wrong type {type(value).__name__}")
    try:
        calibration = config_from_mapping(table)
        lockstep = LockstepConfig(
            LOCKSTEP_PEERS,
            startup_timeout_s=float(
                service.get("lockstep_startup_timeout_s", LockstepConfig.startup_timeout_s)
            ),
            peer_timeout_s=float(service.get("lockstep_peer_timeout_s", 5.0)),
        )
    except TcuConfigError:
        raise
    except ValueError as exc:
        raise ServiceConfigError(str(exc).replace("lockstep.", "service.lockstep_", 1)) from None
    duration = service.get("duration_s")
    log = service.get("log")
    return ServiceConfig(
        buses=buses,
        time_mode=str(service.get("time_mode", "realtime")),
        duration_s=None if duration is None else float(duration),
        log_path=None if log is None else Path(log),
        log_channel=None if service.get("log_channel") is None else str(service["log_channel"]),
        lockstep=lockstep,
        calibration=calibration,
    )


def load_service_config(path: str | Path | None) -> ServiceConfig:
    """Load the service configuration; ``None`` gives the defaults (virtual bus, realtime)."""
    if path is None:
        return ServiceConfig()
    return service_config_from_mapping(read_toml(path, ServiceConfigError))


def with_bus_overrides(
    config: ServiceConfig,
    interface: str | None = None,
    channel: str | None = None,
    bitrate: int | None = None,
) -> ServiceConfig:
    """Apply ``--interface/--channel/--bitrate`` to both logical buses (command-line wins)."""
    return replace(config, buses=override_buses(config.buses, interface, channel, bitrate))


@dataclass
class PhaseChange:
    """The TCU entered ``phase`` at ``time_s`` (service time, s) with ``fault_code``."""

    time_s: float
    phase: ShiftPhase
    fault_code: FaultCode = FaultCode.NONE


class TcuService:
    """Owns the buses, the log, the scheduler and the node. Fails loudly at construction
    (bad bus, unwritable log); never raises from inside the loop."""

    def __init__(
        self,
        config: ServiceConfig,
        *,
        codec: Codec | None = None,
        on_phase: Callable[[PhaseChange], None] | None = None,
        on_report: Callable[[TcuService], None] | None = None,
        report_period_s: float = 1.0,
        frame_faults: Sequence[FrameFault] = (),
        record_path: Path | None = None,
    ) -> None:
        self.config = config
        self.codec = codec or Codec()
        calibration = config.calibration
        sched = calibration.scheduler
        self.base_period_s = sched.base_period_s
        self.node = TcuNode(self.codec, calibration, health=self._health)
        self.lost_peers: list[str] = []
        self.io = NodeIo(
            self.codec,
            [NODE_NAME],
            config.buses,
            now_s=self.now_s,
            lockstep=config.lockstep if config.time_mode == "lockstep" else None,
            log_path=config.log_path,
            log_channel=config.log_channel,
            frame_faults=frame_faults,
            on_peer_lost=self.lost_peers.append,
        )
        timing = NodeTiming(
            self.base_period_s,
            first_dt_s=self.base_period_s,
            overrun_policy=sched.overrun_policy,
            stats_window=sched.stats_window,
            spin_window_s=sched.spin_window_s,
            realtime=RealtimeSettings(
                sched.realtime_priority, sched.cpu_affinity, sched.gc_freeze, sched.timer_slack_ns
            ),
        )
        self.runtime = NodeRuntime(self.io, timing, self._tick)
        try:
            self.records = ShiftRecorder(record_path) if record_path is not None else None
        except OSError as exc:
            self.io.close()
            raise ServiceConfigError(f"service.records: cannot open {record_path}: {exc}") from None
        self.on_phase = on_phase
        self.phase_changes: list[PhaseChange] = []
        self.fault_changes: list[tuple[float, FaultCode]] = []
        """(time, code) each time the fault code shown in TCU_Status changes."""
        self.on_report = on_report
        if on_report is not None:
            self.runtime.add_task("report", report_period_s, lambda _ns: on_report(self))

    @property
    def scheduler(self) -> Scheduler:
        return self.runtime.scheduler

    @property
    def realtime_report(self) -> RealtimeReport | None:
        """What the operating system granted of the real-time settings (real time, once run)."""
        return self.runtime.realtime_report

    def now_s(self) -> float:
        """Service time (s) since the first tick."""
        return self.runtime.now_s()

    def _health(self) -> HealthFigures:
        return HealthFigures(
            overruns=self.scheduler.overruns,
            worst_lateness_s=self.scheduler.lateness_max_ns / NS_PER_S,
        )

    # ----------------------------------------------------------------- the tick
    def _tick(self, frames: list[can.Message], now_s: float, dt_s: float) -> None:
        def step(received: list[can.Message]) -> list[can.Message]:
            self.node.receive(received, now_s)
            return self.node.tick(now_s, dt_s)

        self.io.exchange(frames, now_s, step)
        phase = self.node.phase
        outputs = self.node.last_outputs
        if self.records is not None and outputs is not None:
            self.records.observe(now_s, outputs)
        fault = outputs.fault_code if outputs is not None else FaultCode.NONE
        if not self.phase_changes or self.phase_changes[-1].phase is not phase:
            change = PhaseChange(now_s, phase, fault)
            self.phase_changes.append(change)
            if self.on_phase is not None:
                self.on_phase(change)
        if fault is not (self.fault_changes[-1][1] if self.fault_changes else FaultCode.NONE):
            self.fault_changes.append((now_s, fault))

    # ----------------------------------------------------------------- running
    def start(self) -> None:
        """Announce this node to its lockstep peers (no-op in real time)."""
        self.runtime.start()

    def lockstep_tick(self) -> None:
        """One lockstep tick: wait for the peers' previous tick, run, tell the peers."""
        self.runtime.lockstep_tick()

    def run(self, duration_s: float | None = None) -> None:
        """Run until ``duration_s`` (or the configured duration) or SIGINT/SIGTERM."""
        self.runtime.run(duration_s if duration_s is not None else self.config.duration_s)

    def request_stop(self) -> None:
        """Ask the loop to end after the current tick (signal-safe)."""
        self.runtime.request_stop()

    def close(self) -> None:
        """Send the safe command frames once, flush the log, release the buses."""
        now_s = self.now_s()
        self.io.send(self.node.safe_stop_frames(now_s), now_s)
        if self.records is not None:
            self.records.close()
        self.io.close()
