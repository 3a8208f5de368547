"""Bus factory: configuration, sharing, python-can's virtual interface, clear errors."""

from __future__ import annotations

import errno
import socket

import can
import pytest

from can_io import (
    BusConfig,
    BusesConfig,
    BusOpenError,
    Codec,
    CyclicTx,
    FrameRouter,
    RxSupervisor,
    open_buses,
    receive_pending,
    shutdown_buses,
)
from can_io.bus import _open_error_text


def test_default_is_one_shared_virtual_channel_at_1_mbit() -> None:
    config = BusesConfig()
    assert config.act == config.pt
    assert config.act.interface == "virtual"
    assert config.act.bitrate == 1_000_000
    buses = open_buses(config)
    try:
        assert buses["act"] is buses["pt"]
    finally:
        shutdown_buses(buses)


def test_separate_channels_give_separate_buses_and_routing(codec: Codec) -> None:
    config = BusesConfig(act=BusConfig(channel="t_act"), pt=BusConfig(channel="t_pt"))
    tcu = open_buses(config)
    plant = open_buses(config)
    try:
        assert tcu["act"] is not tcu["pt"]
        router = FrameRouter(codec, tcu)
        tx = CyclicTx(codec, ["TCU_ShiftCmd", "TCU_MotorCmd"])
        assert router.send(tx.due(0.0)) == 0
        act_ids = [f.arbitration_id for f in receive_pending(plant["act"])]
        pt_ids = [f.arbitration_id for f in receive_pending(plant["pt"])]
        assert act_ids == [0x0A0]
        assert pt_ids == [0x0C0]
        # SIM frames go to every channel
        router.send([codec.encode("SIM_Tick", {"TickIndex": 1, "SimTime_s": 0.001})])
        assert [f.arbitration_id for f in receive_pending(plant["act"])] == [0x7E0]
        assert [f.arbitration_id for f in receive_pending(plant["pt"])] == [0x7E0]
    finally:
        shutdown_buses(tcu)
        shutdown_buses(plant)


def test_two_sides_talk_over_the_virtual_bus(codec: Codec) -> None:
    config = BusesConfig.shared(BusConfig(channel="t_shared"))
    tcu_buses, plant_buses = open_buses(config), open_buses(config)
    try:
        tx = CyclicTx(codec, ["TCU_ShiftCmd"])
        rx = RxSupervisor(codec, ["TCU_ShiftCmd"])
        router = FrameRouter(codec, tcu_buses)
        for tick in range(5):
            now_s = tick * 0.001
            tx.set_values("TCU_ShiftCmd", {"ShiftForceRequest_N": 150.0, "ShiftActuatorEnable": 1})
            router.send(tx.due(now_s))
            for frame in receive_pending(plant_buses["act"]):
                rx.process(frame, now_s)
        assert rx.valid("TCU_ShiftCmd")
        assert rx.counters("TCU_ShiftCmd").accepted == 5
        assert rx.values("TCU_ShiftCmd")["ShiftForceRequest_N"] == pytest.approx(150.0)
    finally:
        shutdown_buses(tcu_buses)
        shutdown_buses(plant_buses)


def test_config_from_mapping_uses_python_can_keys_and_rejects_unknown_keys() -> None:
    config = BusesConfig.from_mapping(
        {
            "act": {"interface": "socketcan", "channel": "can1", "bitrate": 1_000_000},
            "pt": {"interface": "socketcan", "channel": "can0", "bitrate": 500_000,
                   "fd": True, "data_bitrate": 2_000_000},
        }
    )  # fmt: skip
    assert config.pt.bus_kwargs() == {
        "interface": "socketcan", "channel": "can0", "bitrate": 500_000,
        "receive_own_messages": False, "fd": True, "data_bitrate": 2_000_000,
    }  # fmt: skip
    with pytest.raises(BusOpenError, match=r"buses\.pt: unknown key\(s\) bitrat"):
        BusesConfig.from_mapping({"pt": {"bitrat": 500_000}})
    with pytest.raises(BusOpenError, match="unknown logical bus"):
        BusesConfig.from_mapping({"chassis": {}})
    with pytest.raises(BusOpenError, match="unknown interface 'nosuch'"):
        BusConfig(interface="nosuch")
    with pytest.raises(BusOpenError, match="bitrate"):
        BusConfig(bitrate=0)
    with pytest.raises(BusOpenError, match="data_bitrate needs fd"):
        BusConfig(data_bitrate=2_000_000)
    with pytest.raises(BusOpenError, match="differ"):
        BusesConfig(act=BusConfig(bitrate=500_000), pt=BusConfig())


def test_socketcan_errors_are_one_line_and_name_the_cause() -> None:
    config = BusConfig(interface="socketcan", channel="vcan0")
    no_can = OSError(errno.EAFNOSUPPORT, "Address family not supported by protocol")
    assert "kernel has no CAN support" in _open_error_text(config, no_can)
    no_dev = OSError(errno.ENODEV, "No such device")
    assert "no such CAN device" in _open_error_text(config, no_dev)
    missing = can.CanInterfaceNotImplementedError("msgpack not installed")
    assert "driver not installed" in _open_error_text(config, missing)


def _kernel_has_can() -> bool:
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (OSError, AttributeError):
        return False
    return True


def test_opening_socketcan_on_this_host_gives_a_clear_error() -> None:
    config = BusesConfig.shared(BusConfig(interface="socketcan", channel="nosuchcan9"))
    with pytest.raises(BusOpenError) as info:
        open_buses(config)
    text = str(info.value)
    assert "\n" not in text
    if _kernel_has_can():
        assert "no such CAN device" in text
    else:
        assert "kernel has no CAN support" in text
