"""The DBC codec: loads the CAN contract once and encodes/decodes frames by name.

This is the only module that imports cantools. Everything else in the project sees the
contract through :class:`Codec`, :class:`MessageSpec` and :class:`SignalSpec`.

Hot path: each message's payload is packed and unpacked by functions generated from its
layout at construction (:mod:`can_io.packing`), bit for bit what cantools' encode and decode
give with ``scaling=True``, ``decode_choices=False`` and ``strict=False``; a message with a
signal they do not cover (Motorola byte order, float) goes through cantools. Physical ranges
are enforced here by clamping before encoding, so nothing raises in the loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import can
import cantools
import cantools.database

from can_io import e2e
from can_io.packing import EncodedSignal, Encoder, layouts_of, make_encoder, make_unpacker

DEFAULT_DBC_PATH = Path(__file__).resolve().parent / "data" / "spring_amt.dbc"
"""The project's CAN contract."""

LOGICAL_BUSES: tuple[str, ...] = ("act", "pt")
"""Logical buses. ``act``: private shift-actuator bus; ``pt``: powertrain bus."""

ALL_BUSES = "all"
"""``LogicalBus`` value of messages present on every logical bus (the SIM_* lockstep frames)."""

E2E_PROFILE_NONE = "None"
E2E_PROFILE_2 = "Profile2"

SignalValue = float | int
"""A physical signal value (enumerations and counts decode as ``int``)."""


class ContractError(ValueError):
    """The DBC breaks a rule of the contract, or a message/signal/node name is unknown."""


@dataclass(frozen=True)
class SignalSpec:
    """One signal of the contract, in physical units."""

    name: str
    minimum: float
    maximum: float
    unit: str
    is_integer: bool
    """True when the physical value is an integer (factor 1, offset 0): enums, counts."""
    initial: SignalValue
    """Value used before the application sets one: 0 clamped into [minimum, maximum]."""
    choices: Mapping[int, str]
    comment: str


@dataclass(frozen=True)
class E2eSpec:
    """E2E profile 2 protection of one message."""

    data_id_list: tuple[int, ...]
    crc_signal: str
    counter_signal: str


@dataclass(frozen=True)
class MessageSpec:
    """One message of the contract."""

    name: str
    frame_id: int
    length: int
    cycle_time_s: float | None
    """Transmission period from ``GenMsgCycleTime``; ``None`` for event messages."""
    senders: tuple[str, ...]
    receivers: tuple[str, ...]
    logical_bus: str
    """``act``, ``pt`` or ``all``."""
    e2e: E2eSpec | None
    signals: tuple[SignalSpec, ...]
    comment: str

    @cached_property  # asked per frame by the TX path: computed once
    def signal_names(self) -> tuple[str, ...]:
        return tuple(signal.name for signal in self.signals)

    @cached_property
    def application_signal_names(self) -> tuple[str, ...]:
        """Signal names without the E2E CRC and counter (those belong to the codec)."""
        skip = (self.e2e.crc_signal, self.e2e.counter_signal) if self.e2e else ()
        return tuple(name for name in self.signal_names if name not in skip)

    def on_bus(self, logical_bus: str) -> bool:
        return self.logical_bus in (logical_bus, ALL_BUSES)


Decoder = Callable[[bytes | bytearray], dict[str, SignalValue]]


def _attribute(obj: Any, name: str) -> Any:
    """Value of a DBC attribute on a cantools object, or the definition's default."""
    dbc = getattr(obj, "dbc", None)
    if dbc is None:
        return None
    attribute = dbc.attributes.get(name)
    if attribute is None:
        return None
    return attribute.value


def _enum_attribute(db_dbc: Any, message: Any, name: str) -> str | None:
    """ENUM attribute as its label (cantools gives the index for set values)."""
    definition = db_dbc.attribute_definitions.get(name)
    if definition is None:
        return None
    value = _attribute(message, name)
    if value is None:
        value = definition.default_value
    if isinstance(value, int) and definition.choices:
        return str(definition.choices[value])
    return None if value is None else str(value)


class _TxPlan:
    """Precomputed encoding data of one message."""

    __slots__ = (
        "clamps",
        "conversions",
        "defaults",
        "e2e",
        "encoder",
        "message",
        "protect",
        "spec",
    )

    def __init__(self, spec: MessageSpec, message: Any) -> None:
        self.spec = spec
        self.message = message
        self.e2e = spec.e2e
        self.defaults: dict[str, SignalValue] = {s.name: s.initial for s in spec.signals}
        self.clamps: dict[str, tuple[float, float, bool]] = {
            s.name: (s.minimum, s.maximum, s.is_integer) for s in spec.signals
        }
        self.conversions: dict[str, Any] = {s.name: s.conversion for s in message.signals}
        self.protect = e2e.make_protector(spec.length, spec.e2e.data_id_list) if spec.e2e else None
        layouts = layouts_of(message)
        self.encoder: Encoder | None = None
        if layouts is not None:
            roles = {}
            if spec.e2e is not None:
                roles = {spec.e2e.crc_signal: "crc", spec.e2e.counter_signal: "counter"}
            self.encoder = make_encoder(
                spec.name,
                spec.length,
                [
                    EncodedSignal(
                        layout, s.minimum, s.maximum, s.initial, roles.get(s.name, "value")
                    )
                    for layout, s in zip(layouts, spec.signals, strict=True)
                ],
            )


class Codec:
    """The CAN contract loaded from a DBC, with encode/decode by message and signal name.

    Construction loads and validates the DBC (cantools strict mode plus the project's rules:
    unique names, E2E layout, cycle times) and raises :class:`ContractError` with the
    offending name. After construction nothing raises for bad *values*: out-of-range and NaN
    inputs are clamped (and counted in :attr:`clamped_values`); only unknown *names* raise.
    """

    def __init__(self, dbc_path: str | Path = DEFAULT_DBC_PATH) -> None:
        path = Path(dbc_path)
        if not path.is_file():
            raise ContractError(f"DBC file not found: {path}")
        try:
            db = cantools.database.load_file(str(path), strict=True)
        except Exception as exc:  # cantools raises several types; report them as one
            raise ContractError(f"cannot load DBC {path}: {exc}") from exc
        if not isinstance(db, cantools.database.can.Database):
            raise ContractError(f"{path} is not a CAN database")
        self.path = path
        self._db = db
        self.node_names: tuple[str, ...] = tuple(node.name for node in db.nodes)
        self._specs: dict[str, MessageSpec] = {}
        self._by_id: dict[int, MessageSpec] = {}
        self._plans: dict[str, _TxPlan] = {}
        self._decoders: dict[str, Decoder] = {}
        self._tx_counters: dict[str, int] = {}
        self.clamped_values = 0
        """Signal values clamped into range (or NaN replaced) while encoding, since start."""
        for message in db.messages:
            spec = self._build_spec(db, message)
            if message.is_extended_frame or message.is_fd or message.is_multiplexed():
                raise ContractError(
                    f"message {spec.name}: only classic 11-bit non-multiplexed frames are used"
                )
            self._specs[spec.name] = spec
            self._by_id[spec.frame_id] = spec
            self._plans[spec.name] = _TxPlan(spec, message)
            self._decoders[spec.name] = self._make_decoder(message)
            self._tx_counters[spec.name] = 0

    # ----------------------------------------------------------------- construction
    def _build_spec(self, db: Any, message: Any) -> MessageSpec:
        name = str(message.name)
        signals = []
        for signal in message.signals:
            minimum = float(signal.minimum) if signal.minimum is not None else -math.inf
            maximum = float(signal.maximum) if signal.maximum is not None else math.inf
            is_integer = (
                not signal.is_float
                and float(signal.scale) == 1.0
                and float(signal.offset) == 0.0
                and isinstance(signal.scale, int)
            )
            initial: SignalValue = min(max(0.0, minimum), maximum)
            if is_integer:
                initial = int(initial)
            choices = {int(k): str(v) for k, v in (signal.choices or {}).items()}
            signals.append(
                SignalSpec(
                    name=str(signal.name),
                    minimum=minimum,
                    maximum=maximum,
                    unit=str(signal.unit or ""),
                    is_integer=is_integer,
                    initial=initial,
                    choices=choices,
                    comment=str(signal.comment or ""),
                )
            )
        cycle_ms = message.cycle_time
        cycle_time_s = float(cycle_ms) / 1000.0 if cycle_ms else None
        send_type = _enum_attribute(db.dbc, message, "GenMsgSendType")
        if send_type == "Cyclic" and cycle_time_s is None:
            raise ContractError(f"message {name}: cyclic but GenMsgCycleTime is 0 or missing")
        logical_bus = _enum_attribute(db.dbc, message, "LogicalBus") or "pt"
        if logical_bus not in (*LOGICAL_BUSES, ALL_BUSES):
            raise ContractError(f"message {name}: LogicalBus {logical_bus!r} is not act/pt/all")
        profile = _enum_attribute(db.dbc, message, "E2EProfile") or E2E_PROFILE_NONE
        e2e_spec = None
        if profile == E2E_PROFILE_2:
            e2e_spec = self._build_e2e(message, name)
        elif profile != E2E_PROFILE_NONE:
            raise ContractError(f"message {name}: unsupported E2EProfile {profile!r}")
        return MessageSpec(
            name=name,
            frame_id=int(message.frame_id),
            length=int(message.length),
            cycle_time_s=cycle_time_s,
            senders=tuple(str(s) for s in message.senders),
            receivers=tuple(sorted(str(r) for r in message.receivers)),
            logical_bus=logical_bus,
            e2e=e2e_spec,
            signals=tuple(signals),
            comment=str(message.comment or ""),
        )

    @staticmethod
    def _build_e2e(message: Any, name: str) -> E2eSpec:
        crc_name = f"{name}_CRC"
        counter_name = f"{name}_Counter"
        by_name = {s.name: s for s in message.signals}
        crc = by_name.get(crc_name)
        counter = by_name.get(counter_name)
        if crc is None or (crc.start, crc.length, crc.byte_order) != (0, 8, "little_endian"):
            raise ContractError(f"message {name}: E2E needs signal {crc_name} at bit 0, 8 bits")
        if counter is None or (counter.start, counter.length, counter.byte_order) != (
            8,
            4,
            "little_endian",
        ):
            raise ContractError(f"message {name}: E2E needs signal {counter_name} at bit 8, 4 bits")
        if message.length < e2e.MIN_PROFILE2_LENGTH:
            raise ContractError(f"message {name}: E2E profile 2 needs at least 2 bytes")
        text = _attribute(message, "E2EDataIdList")
        try:
            data_ids = e2e.parse_data_id_list(str(text or ""))
        except ValueError as exc:
            raise ContractError(f"message {name}: {exc}") from None
        return E2eSpec(data_id_list=data_ids, crc_signal=crc_name, counter_signal=counter_name)

    @staticmethod
    def _make_decoder(message: Any) -> Decoder:
        layouts = layouts_of(message)
        if layouts is not None:
            return make_unpacker(str(message.name), int(message.length), layouts)
        decode = message.decode

        def decoder(data: bytes | bytearray) -> dict[str, SignalValue]:
            return decode(bytes(data), decode_choices=False, scaling=True)  # type: ignore[no-any-return]

        return decoder

    # ----------------------------------------------------------------- lookups
    @property
    def messages(self) -> Mapping[str, MessageSpec]:
        """All messages by name."""
        return dict(self._specs)

    def message(self, message_name: str) -> MessageSpec:
        """The message called ``message_name``; :class:`ContractError` names unknown ones."""
        spec = self._specs.get(message_name)
        if spec is None:
            raise ContractError(
                f"unknown CAN message {message_name!r} (known: {', '.join(sorted(self._specs))})"
            )
        return spec

    def messages_named(self, message_names: Iterable[str]) -> tuple[MessageSpec, ...]:
        """Look up several names at once; raises on the first unknown or duplicated name."""
        specs = []
        seen: set[str] = set()
        for name in message_names:
            if name in seen:
                raise ContractError(f"CAN message {name!r} listed twice")
            seen.add(name)
            specs.append(self.message(name))
        return tuple(specs)

    def by_frame_id(self, frame_id: int) -> MessageSpec | None:
        """The message with 11-bit identifier ``frame_id``, or ``None``."""
        return self._by_id.get(frame_id)

    def _check_node(self, node_name: str) -> None:
        if node_name not in self.node_names:
            raise ContractError(
                f"unknown CAN node {node_name!r} (known: {', '.join(self.node_names)})"
            )

    def messages_sent_by(self, node_name: str) -> tuple[str, ...]:
        """Names of messages ``node_name`` transmits (DBC senders incl. BO_TX_BU_)."""
        self._check_node(node_name)
        return tuple(s.name for s in self._specs.values() if node_name in s.senders)

    def messages_received_by(self, node_name: str) -> tuple[str, ...]:
        """Names of messages ``node_name`` receives (DBC signal receivers)."""
        self._check_node(node_name)
        return tuple(s.name for s in self._specs.values() if node_name in s.receivers)

    def decoder(self, message_name: str) -> Decoder:
        """A decode function for one message's payload (physical, numeric values)."""
        self.message(message_name)
        return self._decoders[message_name]

    # ----------------------------------------------------------------- encode / decode
    def _plan(self, message_name: str) -> _TxPlan:
        plan = self._plans.get(message_name)
        if plan is None:
            self.message(message_name)  # raises ContractError listing the known names
        return self._plans[message_name]

    def _clamped_values(self, plan: _TxPlan, values: Mapping[str, Any]) -> dict[str, Any]:
        merged: dict[str, Any] = dict(plan.defaults)
        clamps = plan.clamps
        for name, value in values.items():
            limits = clamps.get(name)
            if limits is None:
                raise ContractError(
                    f"message {plan.spec.name} has no signal {name!r} "
                    f"(signals: {', '.join(plan.spec.signal_names)})"
                )
            minimum, maximum, is_integer = limits
            try:
                number = float(value)
            except (TypeError, ValueError):
                number = math.nan
            if number != number:  # NaN: keep the safe initial value
                self.clamped_values += 1
                continue
            if number < minimum:
                number = minimum
                self.clamped_values += 1
            elif number > maximum:
                number = maximum
                self.clamped_values += 1
            merged[name] = round(number) if is_integer else number
        return merged

    def encode_payload(
        self, message_name: str, values: Mapping[str, Any], counter: int | None = None
    ) -> bytearray:
        """Encode ``values`` (physical units) into the payload, with E2E when the DBC says so.

        Signals not given take their initial value. ``counter`` (0..15) is the E2E alive
        counter; ``None`` uses and advances this codec's own per-message counter.
        """
        return self._payload(self._plan(message_name), values, counter)

    def _payload(self, plan: _TxPlan, values: Mapping[str, Any], counter: int | None) -> bytearray:
        protection = plan.e2e
        if protection is not None:
            if counter is None:
                counter = self._tx_counters[plan.spec.name]
                self._tx_counters[plan.spec.name] = (counter + 1) & 0x0F
            counter &= 0x0F
        encoder = plan.encoder
        encoded = encoder(values, counter or 0) if encoder is not None else None
        if encoded is None:  # a signal of another kind than the encoder's, or an unknown name
            merged = self._clamped_values(plan, values)
            if protection is not None:
                merged[protection.crc_signal] = 0
                merged[protection.counter_signal] = counter
            payload = bytearray(
                plan.message.encode(merged, scaling=True, padding=False, strict=False)
            )
        else:
            payload, clamped = encoded
            self.clamped_values += clamped
        if plan.protect is not None and counter is not None:
            plan.protect(payload, counter)
        return payload

    def encode(
        self,
        message_name: str,
        values: Mapping[str, Any],
        *,
        counter: int | None = None,
        timestamp_s: float = 0.0,
    ) -> can.Message:
        """Encode one frame (see :meth:`encode_payload`) as a python-can message."""
        plan = self._plan(message_name)
        spec = plan.spec
        payload = self._payload(plan, values, counter)
        return can.Message(
            timestamp=timestamp_s,
            arbitration_id=spec.frame_id,
            is_extended_id=False,
            dlc=spec.length,
            data=payload,
        )

    def as_carried(self, message_name: str, values: Mapping[str, Any]) -> dict[str, SignalValue]:
        """``values`` as a receiver decodes them after :meth:`encode_payload`: clamped to
        each signal's range (NaN: the initial value) and rounded to its resolution.

        The same clamp and the same cantools scaling conversions as encode and decode, without
        packing bytes, CRC or counter: for simulations that couple both sides directly and
        must see exactly what the bus would carry (``tests/can_io/test_dbc.py`` checks it
        against the full round trip).
        """
        plan = self._plan(message_name)
        merged = self._clamped_values(plan, values)
        conversions = plan.conversions
        out: dict[str, SignalValue] = {}
        for name in values:
            conversion = conversions[name]
            raw = conversion.numeric_scaled_to_raw(merged[name])
            out[name] = conversion.raw_to_scaled(raw, decode_choices=False)
        return out

    def decode_payload(self, message_name: str, data: bytes | bytearray) -> dict[str, SignalValue]:
        """Decode one payload of ``message_name`` to physical values (no E2E check)."""
        return self.decoder(message_name)(data)

    def decode(self, frame: can.Message) -> tuple[str, dict[str, SignalValue]] | None:
        """Decode a frame by its identifier; ``None`` when the frame is not in the contract
        or its length is wrong. No E2E check: use :class:`can_io.rx.RxSupervisor` for that."""
        if frame.is_error_frame or frame.is_remote_frame or frame.is_extended_id:
            return None
        spec = self._by_id.get(frame.arbitration_id)
        if spec is None or len(frame.data) != spec.length:
            return None
        return spec.name, self._decoders[spec.name](frame.data)

    def check_e2e(self, message_name: str, data: bytes | bytearray) -> bool:
        """True when ``data`` carries a valid profile 2 CRC (always True without E2E)."""
        protection = self.message(message_name).e2e
        return protection is None or e2e.check(data, protection.data_id_list)
