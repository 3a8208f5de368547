"""The calibration's building blocks: a section is a frozen dataclass whose numeric fields
declare their allowed range and unit, and which validates itself on construction."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Any, ClassVar

RPM_TO_RAD_S = 2.0 * math.pi / 60.0


class TcuConfigError(ValueError):
    """A configuration value or key is invalid; the message is one line naming the key."""


def _num(default: float, lo: float, hi: float, unit: str) -> Any:
    return field(default=default, metadata={"range": (lo, hi), "unit": unit})


def _numbers(default: tuple[float, ...], lo: float, hi: float, unit: str) -> Any:
    """A list of numbers (a TOML array; kept as a tuple), each within [lo, hi]."""
    return field(default=default, metadata={"items": (lo, hi), "unit": unit})


def _choice(default: str, choices: tuple[str, ...]) -> Any:
    return field(default=default, metadata={"choices": choices})


def _fmt(value: float) -> str:
    return f"{value:g}"


class _Section:
    """Mixin: validates fields against their metadata after construction."""

    SECTION: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            key = f"{self.SECTION}.{f.name}"
            value = getattr(self, f.name)
            if "range" in f.metadata:
                lo, hi = f.metadata["range"]
                unit = f.metadata["unit"]
                expected_int = isinstance(f.default, int) and not isinstance(f.default, bool)
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise TcuConfigError(
                        f"{key}: expected a number in [{_fmt(lo)}, {_fmt(hi)}] {unit}, "
                        f"got {value!r}"
                    )
                if expected_int and not isinstance(value, int):
                    raise TcuConfigError(
                        f"{key}: expected an integer in [{_fmt(lo)}, {_fmt(hi)}], got {value!r}"
                    )
                if not (math.isfinite(value) and lo <= value <= hi):
                    raise TcuConfigError(
                        f"{key} = {value!r} is out of range; allowed [{_fmt(lo)}, {_fmt(hi)}] "
                        f"{unit}".rstrip()
                    )
            elif "items" in f.metadata:
                lo, hi = f.metadata["items"]
                unit = f.metadata["unit"]
                if not isinstance(value, list | tuple) or not all(
                    isinstance(v, int | float) and not isinstance(v, bool) for v in value
                ):
                    raise TcuConfigError(
                        f"{key}: expected a list of numbers in [{_fmt(lo)}, {_fmt(hi)}] {unit}, "
                        f"got {value!r}"
                    )
                for i, v in enumerate(value):
                    if not (math.isfinite(v) and lo <= v <= hi):
                        raise TcuConfigError(
                            f"{key}[{i}] = {v!r} is out of range; allowed [{_fmt(lo)}, "
                            f"{_fmt(hi)}] {unit}"
                        )
                # frozen: store an immutable copy, as floats
                object.__setattr__(self, f.name, tuple(float(v) for v in value))
            elif "choices" in f.metadata:
                choices = f.metadata["choices"]
                if value not in choices:
                    raise TcuConfigError(
                        f"{key} = {value!r} is not allowed; allowed: {', '.join(choices)}"
                    )
            elif isinstance(f.default, bool) and not isinstance(value, bool):
                raise TcuConfigError(f"{key}: expected true or false, got {value!r}")
        self._check()

    def _check(self) -> None:
        """Cross-field checks of one section (override)."""
