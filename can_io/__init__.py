"""The CAN layer both sides use: DBC codec, E2E protection, RX supervision, cyclic TX, buses."""

from can_io.bus import (
    DEFAULT_BITRATE_BIT_S,
    BusConfig,
    BusesConfig,
    BusOpenError,
    FrameRouter,
    open_bus,
    open_buses,
    receive_pending,
    shutdown_buses,
)
from can_io.busload import BusloadReport, compute_busload, worst_case_frame_bits
from can_io.codec import (
    DEFAULT_DBC_PATH,
    LOGICAL_BUSES,
    Codec,
    ContractError,
    E2eSpec,
    MessageSpec,
    SignalSpec,
)
from can_io.rx import BusRxCounters, RxCounters, RxSupervisor
from can_io.trafficlog import TrafficLog
from can_io.tx import CyclicTx

__all__ = [
    "DEFAULT_BITRATE_BIT_S",
    "DEFAULT_DBC_PATH",
    "LOGICAL_BUSES",
    "BusConfig",
    "BusOpenError",
    "BusRxCounters",
    "BusesConfig",
    "BusloadReport",
    "Codec",
    "ContractError",
    "CyclicTx",
    "E2eSpec",
    "FrameRouter",
    "MessageSpec",
    "RxCounters",
    "RxSupervisor",
    "SignalSpec",
    "TrafficLog",
    "compute_busload",
    "open_bus",
    "open_buses",
    "receive_pending",
    "shutdown_buses",
    "worst_case_frame_bits",
]
