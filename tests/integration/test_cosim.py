"""TCU and plant as CAN services on the virtual bus: shifts, determinism, failure at the edges."""

from __future__ import annotations

import math
import uuid
from pathlib import Path

import pytest

from can_io.bus import BusConfig, BusesConfig, open_buses, receive_pending, shutdown_buses
from can_io.codec import Codec
from cosim.offline import run_offline
from cosim.run import CosimScenario, run_cosim
from plant_sim.service import PlantService, PlantServiceConfig, Scenario
from tcu.config import STRATEGY_NAMES
from tcu.service import ServiceConfig, TcuService
from tcu.types import FaultCode, MotorMode, ShiftPhase

# The bus-free run with the bus's timing and encoding (cosim/offline.py) is the reference: in a
# fault-free run E2E and supervision change nothing, so every KPI is the same number. A
# difference is a bug in one of the two paths (a message late, a signal mapped or scaled wrong).
MATCH_TOLERANCE = 1e-9


def _strip_timestamps(path: Path) -> list[str]:
    # candump -L lines: "(timestamp) channel id#data"
    return [line.split(") ", 1)[1] for line in path.read_text().splitlines() if line]


@pytest.mark.parametrize("synchronizer", ["spring", "cone"])
@pytest.mark.parametrize("strategy", STRATEGY_NAMES)
def test_upshift_completes_over_the_bus_and_matches_the_offline_run(
    synchronizer: str, strategy: str
) -> None:
    scenario = CosimScenario.single_shift(synchronizer=synchronizer, strategy=strategy)
    bus = run_cosim(scenario)
    phases = [p.phase for p in bus.phases]
    assert phases[:7] == [
        ShiftPhase.INIT,
        ShiftPhase.IN_GEAR,
        ShiftPhase.TORQUE_REDUCTION,
        ShiftPhase.DISENGAGE,
        ShiftPhase.SPEED_SYNC,
        ShiftPhase.ENGAGE,
        ShiftPhase.TORQUE_RESTORE,
    ]
    assert phases[-1] is ShiftPhase.IN_GEAR
    assert bus.tcu.node.last_outputs is not None
    assert bus.tcu.node.last_outputs.fault_code is FaultCode.NONE
    assert bus.plant.nodes.last_outputs.engaged_gear == 2
    (shift,) = bus.shifts
    assert shift.metrics.engaged

    offline = run_offline(scenario)
    ((_, _, reference),) = offline.shifts
    for name in ("t_s_s", "t_p_s", "jerk_engagement_max_m_s3", "work_j", "impact_speed_m_s"):
        ours, ref = getattr(shift.metrics, name), getattr(reference, name)
        assert math.isfinite(ours) and math.isfinite(ref)
        assert abs(ours - ref) <= MATCH_TOLERANCE * abs(ref), (name, ours, ref)


def test_downshift_completes() -> None:
    result = run_cosim(CosimScenario.single_shift(downshift=True))
    assert result.plant.nodes.last_outputs.engaged_gear == 1
    assert result.phases[-1].phase is ShiftPhase.IN_GEAR
    assert result.shifts[0].metrics.engaged


def test_lockstep_runs_are_identical(tmp_path: Path) -> None:
    scenario = CosimScenario.single_shift()
    first = run_cosim(scenario, log_path=tmp_path / "a.log")
    second = run_cosim(scenario, log_path=tmp_path / "b.log")
    lines_a = _strip_timestamps(tmp_path / "a.log")
    lines_b = _strip_timestamps(tmp_path / "b.log")
    assert len(lines_a) > 1000
    assert lines_a == lines_b
    # repr: NaN (an event that did not happen) must compare equal to itself
    assert repr([s.metrics.as_dict() for s in first.shifts]) == repr(
        [s.metrics.as_dict() for s in second.shifts]
    )
    assert [(p.time_s, p.phase) for p in first.phases] == [
        (p.time_s, p.phase) for p in second.phases
    ]


def _shared(channel: str) -> BusesConfig:
    return BusesConfig.shared(BusConfig(interface="virtual", channel=channel))


def test_tcu_without_plant_reports_missing_inputs_and_sends_no_commands() -> None:
    channel = f"noplant-{uuid.uuid4().hex[:8]}"
    listener = open_buses(_shared(channel))
    tcu = TcuService(ServiceConfig(buses=_shared(channel), time_mode="realtime"))
    codec = Codec()
    try:
        tcu.run(duration_s=0.3)
    finally:
        tcu.close()
    try:
        seen = {
            codec.decode(f)[0] for f in receive_pending(listener["pt"], 10_000) if codec.decode(f)
        }
    finally:
        shutdown_buses(listener)
    assert tcu.node.phase is ShiftPhase.INIT
    assert tcu.node.missing_inputs() == [
        "SAC (SAC_Status)",
        "INV (INV_Status)",
        "TSM (TSM_Speeds)",
        "VCU (VCU_Request)",
        "VCU (VCU_Vehicle)",
    ]
    assert "TCU_Status" in seen
    assert "TCU_ShiftCmd" not in seen
    assert "TCU_MotorCmd" not in seen


def test_plant_dying_mid_shift_drives_the_tcu_to_its_safe_reaction() -> None:
    """Lockstep: the plant stops ticking during the engagement; after the lockstep peer
    timeout the TCU goes on alone and its RX timeouts must bring it to the safe state."""
    channel = f"kill-{uuid.uuid4().hex[:8]}"
    buses = _shared(channel)
    plant = PlantService(PlantServiceConfig(buses=buses, time_mode="lockstep", scenario=Scenario()))
    tcu_config = ServiceConfig(buses=buses, time_mode="lockstep")
    from dataclasses import replace

    tcu_config = replace(tcu_config, lockstep=replace(tcu_config.lockstep, peer_timeout_s=0.3))
    tcu = TcuService(tcu_config)
    try:
        tcu.start()
        plant.start()
        killed_at_s = None
        for _ in range(1500):
            tcu.lockstep_tick()
            if killed_at_s is None:
                plant.lockstep_tick()
                if tcu.node.phase is ShiftPhase.ENGAGE:
                    killed_at_s = tcu.now_s()
        assert killed_at_s is not None, "the shift never reached ENGAGE"
        assert tcu.lost_peers == ["SAC", "INV", "TSM", "VCU"]
        outputs = tcu.node.last_outputs
        assert outputs is not None
        assert not outputs.shift_actuator_enable
        assert outputs.shift_force_request_n == 0.0
        assert outputs.motor_mode is MotorMode.OFF or outputs.motor_torque_request_nm == 0.0
        # the first reaction: an RX-invalid fault, within the RX timeout (10 x 1 ms) plus a
        # few ticks of the lockstep transport delay and the sequencer
        reaction = next(c for c in tcu.phase_changes if c.time_s > killed_at_s)
        assert reaction.fault_code in (
            FaultCode.ACTUATOR_RX_INVALID,
            FaultCode.INVERTER_RX_INVALID,
            FaultCode.SPEED_RX_INVALID,
            FaultCode.VEHICLE_RX_INVALID,
        )
        assert reaction.phase in (ShiftPhase.SAFE_NEUTRAL, ShiftPhase.FAULT_LATCHED)
        assert reaction.time_s - killed_at_s <= 0.015
    finally:
        tcu.close()
        plant.close()
