"""The plant service: :class:`~plant_sim.nodes.PlantNodes` on the configured buses, in real time
or in lockstep with the TCU (see :mod:`can_io.lockstep`).

Configuration is one TOML file:

.. code-block:: toml

    [buses.act]               # python-can keys, as for the TCU
    interface = "socketcan"
    channel = "vcan0"
    [service]
    time_mode = "lockstep"    # or "realtime"
    duration_s = 1.5
    nodes = ["SAC", "INV", "TSM", "VCU"]   # leave one out to let a real ECU play it
    log = "plant.log"         # candump -L log of what the plant sends and receives
    kpi_out = "kpis.json"     # shift KPIs from the plant's own trace, written at the end
    params = "my-plant.toml"  # plant parameters (default: the shipped set)
    [scenario]
    synchronizer = "spring"   # or "cone"
    initial_gear = 1
    vehicle_speed_m_s = 8.0
    driver_torque_nm = 60.0
    shifts = [{ at_s = 0.1, gear = 2 }]
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import can

from can_io.bus import (
    BusesConfig,
)
from can_io.clock import Clock
from can_io.codec import Codec
from can_io.faulty_bus import FrameFault
from can_io.lockstep import LockstepConfig
from can_io.node_io import NodeIo
from can_io.node_runtime import NodeRuntime, NodeTiming
from can_io.service_support import (
    override_buses,
    read_toml,
)
from plant_sim.driver import metric_config
from plant_sim.faults import PlantFaultInjector
from plant_sim.metrics import ShiftMetrics, compute_metrics, first_engaged_s
from plant_sim.nodes import PLAYABLE_NODES, DriveScenario, PlantNodes, ShiftEvent, TorqueStep
from plant_sim.params import ParameterError, PlantParams, load_params
from plant_sim.plant import Plant

TIME_MODES = ("realtime", "lockstep")
TICK_S = 0.001
"""The plant nodes' tick: the fastest DBC cycle (1 ms, TCU_ShiftCmd/SAC_Status)."""
REALTIME_STEP_MAX_S = 0.005
"""In real time, the most the plant advances in one tick (s); beyond it, it falls behind."""


class PlantServiceConfigError(ValueError):
    """A plant service configuration value is wrong; the text names the key (one line)."""


@dataclass(frozen=True)
class Scenario:
    """Initial conditions of the plant and what the driver (VCU) does."""

    synchronizer: str = "spring"
    initial_gear: int = 1
    vehicle_speed_m_s: float = 8.0
    driver_torque_nm: float = 60.0
    shifts: tuple[ShiftEvent, ...] = (ShiftEvent(0.1, 2),)
    torque_steps: tuple[TorqueStep, ...] = ()

    def __post_init__(self) -> None:
        if self.synchronizer not in ("spring", "cone"):
            raise PlantServiceConfigError(
                f"scenario.synchronizer: {self.synchronizer!r} unknown (allowed: spring, cone)"
            )
        if self.initial_gear not in (1, 2):
            raise PlantServiceConfigError(
                f"scenario.initial_gear: must be 1 or 2, got {self.initial_gear!r}"
            )
        if not (math.isfinite(self.vehicle_speed_m_s) and 0.5 <= self.vehicle_speed_m_s <= 60):
            raise PlantServiceConfigError(
                "scenario.vehicle_speed_m_s: must be in [0.5, 60] m/s, "
                f"got {self.vehicle_speed_m_s}"
            )
        if not (math.isfinite(self.driver_torque_nm) and abs(self.driver_torque_nm) <= 300):
            raise PlantServiceConfigError(
                "scenario.driver_torque_nm: must be in [-300, 300] N·m, "
                f"got {self.driver_torque_nm}"
            )
        for event in self.shifts:
            if event.gear not in (1, 2) or not (math.isfinite(event.at_s) and event.at_s >= 0):
                raise PlantServiceConfigError(
                    f"scenario.shifts: each needs at_s >= 0 and gear 1 or 2, got {event}"
                )

        for step in self.torque_steps:
            if not (
                math.isfinite(step.at_s)
                and step.at_s >= 0
                and math.isfinite(step.torque_nm)
                and abs(step.torque_nm) <= 300
            ):
                raise PlantServiceConfigError(
                    "scenario.torque_steps: each needs at_s >= 0 and torque_nm in "
                    f"[-300, 300] N·m, got {step}"
                )

    def drive(self) -> DriveScenario:
        return DriveScenario(self.driver_torque_nm, self.shifts, self.torque_steps)


@dataclass(frozen=True)
class PlantServiceConfig:
    buses: BusesConfig = field(default_factory=BusesConfig)
    time_mode: str = "realtime"
    duration_s: float | None = None
    nodes: tuple[str, ...] = PLAYABLE_NODES
    log_path: Path | None = None
    log_channel: str | None = None
    """The traffic log's channel label (default: from the powertrain bus, see
    :func:`can_io.service_support.log_channel_of`)."""
    kpi_path: Path | None = None
    params: PlantParams = field(default_factory=load_params)
    scenario: Scenario = field(default_factory=Scenario)
    lockstep: LockstepConfig = field(default_factory=lambda: LockstepConfig(("TCU",)))

    def __post_init__(self) -> None:
        if self.time_mode not in TIME_MODES:
            raise PlantServiceConfigError(
                f"service.time_mode: {self.time_mode!r} unknown (allowed: {', '.join(TIME_MODES)})"
            )
        if self.duration_s is not None and not (
            math.isfinite(self.duration_s) and self.duration_s > 0
        ):
            raise PlantServiceConfigError(
                f"service.duration_s: must be > 0 s, got {self.duration_s}"
            )
        unknown = [n for n in self.nodes if n not in PLAYABLE_NODES]
        if unknown or not self.nodes:
            raise PlantServiceConfigError(
                f"service.nodes: {list(self.nodes)} (choose from {', '.join(PLAYABLE_NODES)})"
            )


_SERVICE_KEYS: dict[str, type | tuple[type, ...]] = {
    "time_mode": str,
    "duration_s": (int, float),
    "nodes": list,
    "log": str,
    "log_channel": str,
    "kpi_out": str,
    "params": str,
    "lockstep_startup_timeout_s": (int, float),
    "lockstep_peer_timeout_s": (int, float),
}
_SCENARIO_KEYS: dict[str, type | tuple[type, ...]] = {
    "synchronizer": str,
    "initial_gear": int,
    "vehicle_speed_m_s": (int, float),
    "driver_torque_nm": (int, float),
    "shifts": list,
    "torque_steps": list,
}


def _check_keys(table: Mapping[str, Any], known: Mapping[str, Any], where: str) -> None:
    for key, value in table.items():
        expected = known.get(key)
        if expected is None:
            raise PlantServiceConfigError(
                f"{where}.{key}: unknown key (known: {', '.join(sorted(known))})"
            )
        if isinstance(value, bool) or not isinstance(value, expected):
            raise PlantServiceConfigError(f"{where}.{key}: wrong type {type(value).__name__}")


def scenario_from_mapping(table: Mapping[str, Any]) -> Scenario:
    _check_keys(table, _SCENARIO_KEYS, "scenario")
    shifts: list[ShiftEvent] = []
    for index, item in enumerate(table.get("shifts", [{"at_s": 0.1, "gear": 2}])):
        if not isinstance(item, Mapping) or set(item) != {"at_s", "gear"}:
            raise PlantServiceConfigError(
                f"scenario.shifts[{index}]: needs exactly the keys at_s and gear"
            )
        shifts.append(ShiftEvent(float(item["at_s"]), int(item["gear"])))
    steps: list[TorqueStep] = []
    for index, item in enumerate(table.get("torque_steps", [])):
        if not isinstance(item, Mapping) or set(item) != {"at_s", "torque_nm"}:
            raise PlantServiceConfigError(
                f"scenario.torque_steps[{index}]: needs exactly the keys at_s and torque_nm"
            )
        steps.append(TorqueStep(float(item["at_s"]), float(item["torque_nm"])))
    defaults = Scenario()
    return Scenario(
        synchronizer=str(table.get("synchronizer", defaults.synchronizer)),
        initial_gear=int(table.get("initial_gear", defaults.initial_gear)),
        vehicle_speed_m_s=float(table.get("vehicle_speed_m_s", defaults.vehicle_speed_m_s)),
        driver_torque_nm=float(table.get("driver_torque_nm", defaults.driver_torque_nm)),
        shifts=tuple(sorted(shifts, key=lambda e: e.at_s)),
        torque_steps=tuple(sorted(steps, key=lambda e: e.at_s)),
    )


def plant_service_config_from_mapping(document: Mapping[str, Any]) -> PlantServiceConfig:
    table = dict(document)
    unknown = sorted(set(table) - {"buses", "service", "scenario"})
    if unknown:
        raise PlantServiceConfigError(
            f"{unknown[0]}: unknown section (known: buses, service, scenario)"
        )
    service = table.get("service", {})
    _check_keys(service, _SERVICE_KEYS, "service")
    try:
        buses = BusesConfig.from_mapping(table.get("buses", {}))
    except Exception as exc:  # BusOpenError: one line naming the key
        raise PlantServiceConfigError(str(exc)) from None
    try:
        params = load_params(service.get("params"))
    except ParameterError as exc:
        raise PlantServiceConfigError(f"service.params: {exc}") from None
    try:
        lockstep = LockstepConfig(
            ("TCU",),
            startup_timeout_s=float(
                service.get("lockstep_startup_timeout_s", LockstepConfig.startup_timeout_s)
            ),
            peer_timeout_s=float(service.get("lockstep_peer_timeout_s", 5.0)),
        )
    except ValueError as exc:
        raise PlantServiceConfigError(
            str(exc).replace("lockstep.", "service.lockstep_", 1)
        ) from None
    duration = service.get("duration_s")
    return PlantServiceConfig(
        buses=buses,
        time_mode=str(service.get("time_mode", "realtime")),
        duration_s=None if duration is None else float(duration),
        nodes=tuple(str(n) for n in service.get("nodes", PLAYABLE_NODES)),
        log_path=Path(service["log"]) if "log" in service else None,
        log_channel=None if service.get("log_channel") is None else str(service["log_channel"]),
        kpi_path=Path(service["kpi_out"]) if "kpi_out" in service else None,
        params=params,
        scenario=scenario_from_mapping(table.get("scenario", {})),
        lockstep=lockstep,
    )


def load_plant_service_config(path: str | Path | None) -> PlantServiceConfig:
    if path is None:
        return PlantServiceConfig()
    return plant_service_config_from_mapping(read_toml(path, PlantServiceConfigError))


def with_bus_overrides(
    config: PlantServiceConfig,
    interface: str | None = None,
    channel: str | None = None,
    bitrate: int | None = None,
) -> PlantServiceConfig:
    """Apply ``--interface/--channel/--bitrate`` to both logical buses (command-line wins)."""
    return replace(config, buses=override_buses(config.buses, interface, channel, bitrate))


@dataclass(frozen=True)
class ShiftResult:
    """One shift the driver requested, as the plant saw it."""

    requested_at_s: float
    target_gear: int
    metrics: ShiftMetrics


class PlantService:
    """The plant nodes on their buses. Fails loudly at construction; never raises in the loop."""

    def __init__(
        self,
        config: PlantServiceConfig,
        *,
        codec: Codec | None = None,
        frame_faults: Sequence[FrameFault] = (),
        plant_faults: PlantFaultInjector | None = None,
        clock: Clock | None = None,
    ) -> None:
        self.config = config
        self.codec = codec or Codec()
        scenario = config.scenario
        self.plant = Plant(
            config.params,
            synchronizer=scenario.synchronizer,
            initial_gear=scenario.initial_gear,
            vehicle_speed_m_s=scenario.vehicle_speed_m_s,
            motor_torque_nm=scenario.driver_torque_nm,
        )
        self.nodes = PlantNodes(self.codec, self.plant, scenario.drive(), nodes=config.nodes)
        self.nodes.faults = plant_faults
        self.io = NodeIo(
            self.codec,
            config.nodes,
            config.buses,
            now_s=self.now_s,
            lockstep=config.lockstep if config.time_mode == "lockstep" else None,
            log_path=config.log_path,
            log_channel=config.log_channel,
            frame_faults=frame_faults,
        )
        # a late real-time tick is not repeated (the scheduler's overrun policy "skip"): the
        # plant integrates the time since the previous tick, so it stays in real time
        self.runtime = NodeRuntime(
            self.io, NodeTiming(TICK_S, first_dt_s=0.0), self._tick, clock=clock
        )
        self.lag_s = 0.0
        """Wall time the real-time plant could not simulate (see :meth:`_tick`)."""

    def now_s(self) -> float:
        """Service time (s) since the first tick."""
        return self.runtime.now_s()

    def _tick(self, frames: list[can.Message], now_s: float, dt_s: float) -> None:
        """One tick at ``now_s``: the plant advances by ``dt_s``, but in real time by at most
        :data:`REALTIME_STEP_MAX_S`: a plant that cannot keep up (a slow machine, a stalled
        process) falls behind by the rest, counted in :attr:`lag_s`, instead of integrating
        ever longer steps with stale commands."""
        if dt_s > REALTIME_STEP_MAX_S and not self.io.lockstep:
            self.lag_s += dt_s - REALTIME_STEP_MAX_S
            dt_s = REALTIME_STEP_MAX_S

        def step(received: list[can.Message]) -> list[can.Message]:
            self.nodes.receive(received, now_s)
            return self.nodes.tick(now_s, dt_s)

        self.io.exchange(frames, now_s, step)

    def start(self) -> None:
        """Announce these nodes to their lockstep peers (no-op in real time)."""
        self.runtime.start()

    def lockstep_tick(self) -> None:
        """One lockstep tick (see :mod:`can_io.lockstep`)."""
        self.runtime.lockstep_tick()

    def run(self, duration_s: float | None = None) -> None:
        """Run until the duration or SIGINT/SIGTERM."""
        self.runtime.run(duration_s if duration_s is not None else self.config.duration_s)

    @property
    def overruns(self) -> int:
        """Real-time ticks that ended after the next one was due."""
        return self.runtime.scheduler.overruns

    def request_stop(self) -> None:
        """Ask the loop to end after the current tick (signal-safe)."""
        self.runtime.request_stop()

    def shift_results(self) -> list[ShiftResult]:
        """KPIs of every shift the driver requested, each from its request to the next one."""
        recorder = self.nodes.recorder
        if recorder is None or not len(recorder):
            return []
        events = list(self.config.scenario.shifts)
        results: list[ShiftResult] = []
        end_of_run = recorder.rows[-1][0]  # the last row's time
        config = metric_config(self.config.params)
        for index, event in enumerate(events):
            if event.at_s > end_of_run:
                break
            end_s = events[index + 1].at_s if index + 1 < len(events) else end_of_run
            trace = recorder.trace(event.at_s, end_s)
            if len(trace.time_s) < 10:
                continue
            metrics = compute_metrics(trace, event.gear, config)
            if not metrics.engaged and index + 1 < len(events):
                # the TCU defers a request made during a shift: this one may engage after the
                # next request, before the one after it
                later_s = events[index + 2].at_s if index + 2 < len(events) else end_of_run
                engaged_s = first_engaged_s(recorder.trace(event.at_s, later_s), event.gear, config)
                if engaged_s is not None:
                    end_s = min(later_s, engaged_s + config.engagement_post_s)
                    metrics = compute_metrics(recorder.trace(event.at_s, end_s), event.gear, config)
            results.append(ShiftResult(event.at_s, event.gear, metrics))
        return results

    def write_kpis(self) -> None:
        if self.config.kpi_path is None:
            return
        rows = [
            {
                "requested_at_s": r.requested_at_s,
                "target_gear": r.target_gear,
                **r.metrics.as_dict(),
            }
            for r in self.shift_results()
        ]
        self.config.kpi_path.parent.mkdir(parents=True, exist_ok=True)
        self.config.kpi_path.write_text(json.dumps({"shifts": rows}, indent=2) + "\n")

    def close(self) -> None:
        self.io.close()
