"""Run the TCU service and the plant service together in one process on an in-process bus.

Lockstep (default): both services tick alternately through their lockstep ports, so the run
is deterministic and as fast as the machine allows. Real time: each service runs its own
free-running loop in its own thread, on the wall clock, as two ECUs on a HIL rig would.
"""

from __future__ import annotations

import dataclasses
import threading
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from can_io.bus import BusConfig, BusesConfig
from can_io.codec import Codec
from can_io.faulty_bus import FrameFault
from plant_sim.faults import PlantFaultInjector
from plant_sim.nodes import ShiftEvent, TorqueStep
from plant_sim.params import PlantParams, load_params
from plant_sim.service import PlantService, PlantServiceConfig, Scenario, ShiftResult
from tcu.config import TcuConfig
from tcu.service import PhaseChange, ServiceConfig, TcuService
from tcu.types import ShiftPhase


@dataclass(frozen=True)
class CosimScenario:
    """One co-simulation: initial gear, shift requests, strategy and synchronizer."""

    synchronizer: str = "spring"
    strategy: str | None = None  # None: the calibration's strategy.engage
    initial_gear: int = 1
    vehicle_speed_m_s: float = 8.0
    driver_torque_nm: float = 60.0
    shifts: tuple[ShiftEvent, ...] = (ShiftEvent(0.1, 2),)
    torque_steps: tuple[TorqueStep, ...] = ()
    duration_s: float = 1.0
    time_mode: str = "lockstep"

    @staticmethod
    def single_shift(
        *, downshift: bool = False, synchronizer: str = "spring", strategy: str | None = None
    ) -> CosimScenario:
        """A 1→2 upshift (or 2→1 downshift) requested at 0.1 s, 2 s in all: the shift
        with its jerk-limited torque phases, and the shuffle window after it."""
        return CosimScenario(
            synchronizer=synchronizer,
            strategy=strategy,
            initial_gear=2 if downshift else 1,
            vehicle_speed_m_s=12.0 if downshift else 8.0,
            driver_torque_nm=30.0 if downshift else 60.0,
            shifts=(ShiftEvent(0.1, 1 if downshift else 2),),
            duration_s=2.0,
        )


@dataclass
class CosimResult:
    """What a co-simulation produced: TCU phases, plant-side KPIs, and both services."""

    scenario: CosimScenario
    phases: list[PhaseChange]
    shifts: list[ShiftResult]
    tcu: TcuService
    plant: PlantService
    lost_peers: list[str] = field(default_factory=list)

    def phase_durations_s(self) -> dict[str, float]:
        """Total time spent in each shift phase (s), INIT and IN_GEAR left out."""
        end_s = self.scenario.duration_s
        totals: dict[str, float] = {}
        for index, change in enumerate(self.phases):
            until = self.phases[index + 1].time_s if index + 1 < len(self.phases) else end_s
            if change.phase in (ShiftPhase.INIT, ShiftPhase.IN_GEAR):
                continue
            name = change.phase.name
            totals[name] = totals.get(name, 0.0) + (until - change.time_s)
        return totals


def with_strategy(config: TcuConfig, strategy: str | None) -> TcuConfig:
    """The calibration with another engagement strategy (validated by the config)."""
    if strategy is None:
        return config
    return dataclasses.replace(
        config, strategy=dataclasses.replace(config.strategy, engage=strategy)
    )


def run_cosim(
    scenario: CosimScenario,
    calibration: TcuConfig | None = None,
    plant_params: PlantParams | None = None,
    *,
    log_path: Path | None = None,
    plant_log_path: Path | None = None,
    channel: str | None = None,
    plant_frame_faults: Sequence[FrameFault] = (),
    tcu_frame_faults: Sequence[FrameFault] = (),
    plant_faults: PlantFaultInjector | None = None,
    record_path: Path | None = None,
    on_tick: Callable[[TcuService, PlantService], None] | None = None,
) -> CosimResult:
    """Run ``scenario``; both services on one in-process channel of their own (``memory``,
    can_io/memory_bus.py: python-can's ``virtual`` with one shallow copy per frame).

    Fault injection (see docs/faults.md): ``plant_frame_faults`` / ``tcu_frame_faults`` alter
    what the plant / the TCU sends, ``plant_faults`` the plant itself; ``record_path`` is the
    TCU's shift record file; ``on_tick`` is called after every lockstep tick of both.
    """
    codec = Codec()
    buses = BusesConfig.shared(
        BusConfig(interface="memory", channel=channel or f"cosim-{uuid.uuid4().hex[:12]}")
    )
    tcu_config = ServiceConfig(
        buses=buses,
        time_mode=scenario.time_mode,
        duration_s=scenario.duration_s,
        log_path=log_path,
        calibration=with_strategy(calibration or TcuConfig(), scenario.strategy),
    )
    plant_config = PlantServiceConfig(
        buses=buses,
        time_mode=scenario.time_mode,
        duration_s=scenario.duration_s,
        log_path=plant_log_path,
        params=plant_params or load_params(),
        scenario=Scenario(
            synchronizer=scenario.synchronizer,
            initial_gear=scenario.initial_gear,
            vehicle_speed_m_s=scenario.vehicle_speed_m_s,
            driver_torque_nm=scenario.driver_torque_nm,
            shifts=scenario.shifts,
            torque_steps=scenario.torque_steps,
        ),
    )
    plant = PlantService(
        plant_config, codec=codec, frame_faults=plant_frame_faults, plant_faults=plant_faults
    )
    try:
        tcu = TcuService(
            tcu_config, codec=codec, frame_faults=tcu_frame_faults, record_path=record_path
        )
    except Exception:
        plant.close()
        raise
    try:
        if scenario.time_mode == "lockstep":
            ticks = round(scenario.duration_s / tcu.base_period_s)
            tcu.start()
            plant.start()
            for _ in range(ticks):
                tcu.lockstep_tick()
                plant.lockstep_tick()
                if on_tick is not None:
                    on_tick(tcu, plant)
        else:
            _run_free(tcu, plant, scenario.duration_s)
    finally:
        tcu.close()
        plant.close()
    return CosimResult(
        scenario=scenario,
        phases=tcu.phase_changes,
        shifts=plant.shift_results(),
        tcu=tcu,
        plant=plant,
        lost_peers=tcu.lost_peers,
    )


def _run_free(tcu: TcuService, plant: PlantService, duration_s: float) -> None:
    """Both services free-running on the wall clock, each in its own thread."""
    errors: list[BaseException] = []

    def guarded(target: threading.Thread | None, run: object) -> None:
        try:
            run()  # type: ignore[operator]
        except BaseException as exc:  # reported to the caller after both stopped
            errors.append(exc)
            tcu.request_stop()
            plant.request_stop()

    threads = [
        threading.Thread(target=guarded, args=(None, lambda: plant.run(duration_s)), daemon=True),
        threading.Thread(target=guarded, args=(None, lambda: tcu.run(duration_s)), daemon=True),
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=duration_s + 30.0)
    if any(thread.is_alive() for thread in threads):
        tcu.request_stop()
        plant.request_stop()
        for thread in threads:
            thread.join(timeout=5.0)
    if errors:
        raise errors[0]
