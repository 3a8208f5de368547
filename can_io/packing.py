"""Payload packing and unpacking generated from a message's signal layout, once, at load time.

A message's signals (start bit, length, signedness and the linear scaling of the DBC) become one
Python function that unpacks a payload with a single ``int.from_bytes`` and shifts and masks,
and one that packs raw values the same way. Both compute exactly what cantools computes for the
same message (``scaling=True``, ``decode_choices=False``): the same float expressions
(``raw * scale + offset``, ``round((value - offset) / scale)``) in the same order, so the
results are bit for bit equal (``tests/can_io/test_packing.py`` checks every signal of the
contract against cantools). Only Intel (little-endian) integer signals are generated; the codec
keeps cantools for a message with any other kind of signal.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

Unpacker = Callable[[bytes | bytearray], dict[str, Any]]


@dataclass(frozen=True)
class SignalLayout:
    """Where a signal sits in the payload and how its raw value scales.

    ``scale`` and ``offset`` are the DBC's numbers as cantools holds them (an ``int`` stays an
    ``int``: ``raw * 1 + 0`` of an integer is that integer); ``identity`` marks a signal
    without scaling (factor 1, offset 0), whose raw value is its value.
    """

    name: str
    start_bit: int
    length: int
    signed: bool
    scale: float
    offset: float
    identity: bool

    @property
    def mask(self) -> int:
        return (1 << self.length) - 1


def _literal(value: float) -> str:
    """``value`` as source text that evaluates to the very same object value."""
    return repr(value)


def _raw_expression(signal: SignalLayout) -> str:
    """The raw value of ``signal`` read from the payload integer ``v``."""
    shifted = f"(v >> {signal.start_bit})" if signal.start_bit else "v"
    raw = f"({shifted} & {signal.mask:#x})"
    if signal.signed:
        sign = 1 << (signal.length - 1)
        raw = f"(({raw} ^ {sign:#x}) - {sign:#x})"  # two's complement
    return raw


def _value_expression(signal: SignalLayout) -> str:
    raw = _raw_expression(signal)
    if signal.identity:
        return raw
    return f"{raw} * {_literal(signal.scale)} + {_literal(signal.offset)}"


def layouts_of(message: Any) -> list[SignalLayout] | None:
    """The signals of a cantools message as :class:`SignalLayout`, or ``None`` when one of them
    is of a kind the generated code does not cover (read from the message's attributes: this
    module does not import cantools, the codec hands the message in)."""
    layouts = []
    for signal in message.signals:
        conversion = signal.conversion
        if type(conversion).__name__ == "NamedSignalConversion":
            conversion = conversion._conversion  # what decode_choices=False and numbers use
        kind = type(conversion).__name__
        if (
            signal.byte_order != "little_endian"
            or signal.is_float
            or kind
            not in (
                "IdentityConversion",
                "LinearConversion",
            )
        ):
            return None
        layouts.append(
            SignalLayout(
                name=str(signal.name),
                start_bit=int(signal.start),
                length=int(signal.length),
                signed=bool(signal.is_signed),
                scale=conversion.scale,
                offset=conversion.offset,
                identity=kind == "IdentityConversion",
            )
        )
    return layouts


def check_layout(message_name: str, length: int, signals: Sequence[SignalLayout]) -> None:
    """Raise ``ValueError`` naming the first signal that does not fit the payload or overlaps
    another (the generated code would silently mix them)."""
    used = 0
    for signal in signals:
        if (
            signal.length < 1
            or signal.start_bit < 0
            or signal.start_bit + signal.length > 8 * length
        ):
            raise ValueError(
                f"message {message_name}: signal {signal.name} does not fit {length} bytes"
            )
        bits = signal.mask << signal.start_bit
        if used & bits:
            raise ValueError(f"message {message_name}: signal {signal.name} overlaps another")
        used |= bits


def make_unpacker(message_name: str, length: int, signals: Sequence[SignalLayout]) -> Unpacker:
    """A function ``payload -> {signal: value}`` (signals in the given order)."""
    check_layout(message_name, length, signals)
    items = ", ".join(f"{signal.name!r}: {_value_expression(signal)}" for signal in signals)
    source = f"def unpack(data):\n    v = _from_bytes(data, 'little')\n    return {{{items}}}\n"
    namespace: dict[str, Any] = {"_from_bytes": int.from_bytes}
    exec(compile(source, f"<unpack {message_name}>", "exec"), namespace)
    unpack: Unpacker = namespace["unpack"]
    return unpack


@dataclass(frozen=True)
class EncodedSignal:
    """A signal as the encoder writes it: its layout, the physical range values are clamped
    into, the value it has when none is given, and whether it is the E2E CRC or counter."""

    layout: SignalLayout
    minimum: float
    maximum: float
    initial: float
    role: str = "value"  # "value", "crc" (written 0, then protected) or "counter"


def _raw_of(layout: SignalLayout, value_source: str) -> str:
    """The raw value of a physical value ``value_source`` (cantools' numeric_scaled_to_raw)."""
    if layout.identity:
        return f"round({value_source})"
    return f"round(({value_source} - {_literal(layout.offset)}) / {_literal(layout.scale)})"


def raw_value(layout: SignalLayout, value: float) -> int:
    """The raw value of physical ``value``: the expression :func:`_raw_of` writes, evaluated."""
    if layout.identity:
        return round(value)
    return round((value - layout.offset) / layout.scale)


def _encode_lines(index: int, signal: EncodedSignal) -> list[str]:
    """Source lines that set ``r{index}``, the raw value of one signal, from ``values``."""
    layout = signal.layout
    if signal.role == "crc":
        return [f"    r{index} = 0"]
    if signal.role == "counter":
        return [f"    r{index} = counter"]
    raw = _raw_of(layout, "x")
    return [
        f"    x = get({layout.name!r}, MISSING)",
        "    if x is MISSING:",
        f"        r{index} = D{index}",
        "    else:",
        "        given += 1",
        "        if type(x) is not float and type(x) is not int:  # ints compare and round alike",
        "            try:",
        "                x = float(x)",
        "            except (TypeError, ValueError):",
        "                x = NAN",
        "        if x != x:  # NaN keeps the initial value",
        "            clamped += 1",
        f"            r{index} = D{index}",
        "        else:",
        f"            if x < {_literal(signal.minimum)}:",
        f"                x = {_literal(signal.minimum)}",
        "                clamped += 1",
        f"            elif x > {_literal(signal.maximum)}:",
        f"                x = {_literal(signal.maximum)}",
        "                clamped += 1",
        f"            r{index} = {raw}",
    ]


Encoder = Callable[[Mapping[str, Any], int], "tuple[bytearray, int] | None"]


def make_encoder(message_name: str, length: int, signals: Sequence[EncodedSignal]) -> Encoder:
    """A function ``(values, counter) -> (payload, values clamped)`` for one message.

    ``values`` holds physical values of some signals (the others take their initial value);
    each is clamped into its range (NaN or not a number: the initial value), counted in the
    second item, and rounded to its raw value as cantools does; the CRC signal is written 0
    (profile 2 fills it after) and the counter signal ``counter``. ``None`` when ``values``
    names a signal the message does not have (the caller says which).
    """
    layouts = [signal.layout for signal in signals]
    check_layout(message_name, length, layouts)
    lines = [
        "def encode(values, counter):",
        "    get = values.get",
        "    given = 0",
        "    clamped = 0",
    ]
    defaults: dict[str, int] = {}
    for index, signal in enumerate(signals):
        lines += _encode_lines(index, signal)
        if signal.role == "value":
            defaults[f"D{index}"] = raw_value(signal.layout, signal.initial)
    lines.append("    if given != len(values):")
    lines.append("        return None")
    terms = []
    for index, signal in enumerate(signals):
        placed = f"(r{index} & {signal.layout.mask:#x})"
        terms.append(
            f"({placed} << {signal.layout.start_bit})" if signal.layout.start_bit else placed
        )
    lines.append(f"    v = {' | '.join(terms) or '0'}")
    lines.append(f"    return _bytearray(v.to_bytes({length}, 'little')), clamped")
    namespace: dict[str, Any] = {
        "_bytearray": bytearray,
        "MISSING": object(),
        "NAN": math.nan,
        **defaults,
    }
    exec(compile("\n".join(lines) + "\n", f"<encode {message_name}>", "exec"), namespace)
    encoder: Encoder = namespace["encode"]
    return encoder
