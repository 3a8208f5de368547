"""The lockstep barrier: what a tick consumes does not depend on who ran first."""

from __future__ import annotations

import itertools
import threading
import uuid

import can
import pytest

from can_io.bus import BusConfig, BusesConfig, open_buses, shutdown_buses
from can_io.codec import Codec
from can_io.lockstep import LockstepConfig, LockstepError, LockstepPort


@pytest.fixture(scope="module")
def codec() -> Codec:
    return Codec()


def _buses() -> tuple[dict[str, can.BusABC], dict[str, can.BusABC]]:
    config = BusesConfig.shared(BusConfig(interface="virtual", channel=uuid.uuid4().hex))
    return open_buses(config), open_buses(config)


def _run(
    codec: Codec, order: str, ticks: int
) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """TCU and plant exchange one counting frame per tick; returns what each consumed.

    ``order`` says which side runs its tick first in each step ("tp", "pt" or "mixed").
    """
    tcu_buses, plant_buses = _buses()
    try:
        tcu = LockstepPort(codec, ["TCU"], tcu_buses, LockstepConfig(peers=("SAC",)))
        plant = LockstepPort(codec, ["SAC"], plant_buses, LockstepConfig(peers=("TCU",)))
        tcu.announce()
        plant.announce()
        seen_by_tcu: list[tuple[int, int]] = []
        seen_by_plant: list[tuple[int, int]] = []

        def tcu_tick(k: int) -> None:
            for frame in tcu.begin_tick(k):
                _, values = codec.decode(frame) or ("", {})
                seen_by_tcu.append((k, round(values["SleevePosition_m"] * 1e6)))
            tcu_buses["act"].send(codec.encode("TCU_ShiftCmd", {"ShiftForceRequest_N": k}))
            tcu.end_tick(k)

        def plant_tick(k: int) -> None:
            for frame in plant.begin_tick(k):
                _, values = codec.decode(frame) or ("", {})
                seen_by_plant.append((k, round(values["ShiftForceRequest_N"])))
            plant_buses["act"].send(codec.encode("SAC_Status", {"SleevePosition_m": k * 1e-6}))
            plant.end_tick(k)

        sides = itertools.cycle([(tcu_tick, plant_tick), (plant_tick, tcu_tick)])
        for k in range(ticks):
            first, second = (
                (tcu_tick, plant_tick)
                if order == "tp"
                else (plant_tick, tcu_tick)
                if order == "pt"
                else next(sides)
            )
            first(k)
            second(k)
        return seen_by_tcu, seen_by_plant
    finally:
        for buses in (tcu_buses, plant_buses):
            shutdown_buses(buses)


def test_each_tick_consumes_exactly_the_peers_previous_tick(codec: Codec) -> None:
    seen_by_tcu, seen_by_plant = _run(codec, "tp", ticks=50)
    assert seen_by_tcu == [(k, k - 1) for k in range(1, 50)]
    assert seen_by_plant == [(k, k - 1) for k in range(1, 50)]


def test_execution_order_does_not_change_what_is_consumed(codec: Codec) -> None:
    reference = _run(codec, "tp", ticks=40)
    assert _run(codec, "pt", ticks=40) == reference
    assert _run(codec, "mixed", ticks=40) == reference


def test_two_threads_free_running_consume_the_same(codec: Codec) -> None:
    tcu_buses, plant_buses = _buses()
    results: dict[str, list[tuple[int, int]]] = {"TCU": [], "SAC": []}
    ticks = 200

    def side(me: str, peer: str, buses: dict[str, can.BusABC], tx: str, rx_signal: str) -> None:
        port = LockstepPort(codec, [me], buses, LockstepConfig(peers=(peer,), peer_timeout_s=10))
        for k in range(ticks):
            for frame in port.begin_tick(k):
                decoded = codec.decode(frame)
                assert decoded is not None
                results[me].append((k, round(decoded[1][rx_signal] * (1e6 if me == "TCU" else 1))))
            value = {
                "TCU_ShiftCmd": {"ShiftForceRequest_N": k},
                "SAC_Status": {"SleevePosition_m": k * 1e-6},
            }
            buses["act"].send(codec.encode(tx, value[tx]))
            port.end_tick(k)

    threads = [
        threading.Thread(
            target=side, args=("TCU", "SAC", tcu_buses, "TCU_ShiftCmd", "SleevePosition_m")
        ),
        threading.Thread(
            target=side, args=("SAC", "TCU", plant_buses, "SAC_Status", "ShiftForceRequest_N")
        ),
    ]
    try:
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=60)
        assert not any(thread.is_alive() for thread in threads)
        expected = [(k, k - 1) for k in range(1, ticks)]
        assert results["TCU"] == expected
        assert results["SAC"] == expected
    finally:
        for buses in (tcu_buses, plant_buses):
            shutdown_buses(buses)


def test_missing_peer_at_start_is_a_clear_error(codec: Codec) -> None:
    tcu_buses, _ = _buses()
    try:
        port = LockstepPort(
            codec, ["TCU"], tcu_buses, LockstepConfig(peers=("SAC",), startup_timeout_s=0.2)
        )
        with pytest.raises(LockstepError, match="no frame from SAC"):
            port.begin_tick(0)
    finally:
        shutdown_buses(tcu_buses)


def test_a_peer_that_goes_silent_is_declared_lost_and_no_longer_awaited(codec: Codec) -> None:
    tcu_buses, plant_buses = _buses()
    lost: list[str] = []
    try:
        tcu = LockstepPort(
            codec,
            ["TCU"],
            tcu_buses,
            LockstepConfig(peers=("SAC",), peer_timeout_s=0.2),
            on_peer_lost=lost.append,
        )
        plant = LockstepPort(codec, ["SAC"], plant_buses, LockstepConfig(peers=("TCU",)))
        tcu.announce()
        plant.announce()
        for k in range(3):
            tcu.begin_tick(k)
            tcu.end_tick(k)
            plant.begin_tick(k)
            plant.end_tick(k)
        # the plant stops; the TCU goes on alone after the peer timeout
        for k in range(3, 6):
            tcu.begin_tick(k)
            tcu.end_tick(k)
        assert lost == ["SAC"]
        assert tcu.lost_peers == ("SAC",)
    finally:
        for buses in (tcu_buses, plant_buses):
            shutdown_buses(buses)


def test_unknown_node_names_fail_at_construction(codec: Codec) -> None:
    tcu_buses, _ = _buses()
    try:
        with pytest.raises(LockstepError, match="PLANTX"):
            LockstepPort(codec, ["TCU"], tcu_buses, LockstepConfig(peers=("PLANTX",)))
    finally:
        shutdown_buses(tcu_buses)
