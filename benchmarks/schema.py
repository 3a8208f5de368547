"""The JSON schema of ``python -m benchmarks --json FILE`` and a small validator for it.

:data:`SCHEMA` is standard JSON Schema (draft 2020-12 keywords only: ``type``, ``required``,
``properties``, ``additionalProperties``, ``items``, ``enum``, ``minimum``), so any JSON Schema
tool accepts it; :func:`validate` checks exactly that subset without a dependency.
"""

from __future__ import annotations

from typing import Any

from benchmarks.report import ROLES, SCHEMA_VERSION

_NUMBER_OR_NULL = {"type": ["number", "null"]}

FIGURE_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": ["label", "role", "unit", "value", "median", "p99", "max", "min", "n", "note"],
    "additionalProperties": False,
    "properties": {
        "label": {"type": "string"},
        "role": {"enum": list(ROLES)},
        "unit": {"type": "string"},
        "value": _NUMBER_OR_NULL,
        "median": _NUMBER_OR_NULL,
        "p99": _NUMBER_OR_NULL,
        "max": _NUMBER_OR_NULL,
        "min": _NUMBER_OR_NULL,
        "n": {"type": ["integer", "null"], "minimum": 0},
        "note": {"type": "string"},
    },
}

RATIO_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": ["label", "value", "meaning"],
    "additionalProperties": False,
    "properties": {
        "label": {"type": "string"},
        "value": _NUMBER_OR_NULL,
        "meaning": {"type": "string"},
    },
}

BENCHMARK_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": [
        "name",
        "title",
        "baseline",
        "method",
        "settings",
        "figures",
        "ratios",
        "notes",
        "wall_s",
    ],
    "additionalProperties": False,
    "properties": {
        "name": {"type": "string"},
        "title": {"type": "string"},
        "baseline": {"type": "string"},
        "method": {"type": "string"},
        "settings": {"type": "object", "additionalProperties": {"type": "string"}},
        "figures": {"type": "array", "items": FIGURE_SCHEMA},
        "ratios": {"type": "array", "items": RATIO_SCHEMA},
        "notes": {"type": "array", "items": {"type": "string"}},
        "wall_s": {"type": "number", "minimum": 0},
    },
}

MACHINE_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": [
        "cores",
        "load_average",
        "usable_cores",
        "cpu_model",
        "python",
        "implementation",
        "platform",
        "versions",
    ],
    "additionalProperties": False,
    "properties": {
        "cores": {"type": "integer", "minimum": 1},
        "usable_cores": {"type": "integer", "minimum": 1},
        "load_average": {"type": "array", "items": {"type": "number", "minimum": 0}},
        "cpu_model": {"type": "string"},
        "python": {"type": "string"},
        "implementation": {"type": "string"},
        "platform": {"type": "string"},
        "versions": {"type": "object", "additionalProperties": {"type": "string"}},
    },
}

SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "spring-amt-tcu benchmark run",
    "type": "object",
    "required": [
        "schema_version",
        "generated_utc",
        "command",
        "quick",
        "wall_s",
        "machine",
        "benchmarks",
    ],
    "additionalProperties": False,
    "properties": {
        "schema_version": {"enum": [SCHEMA_VERSION]},
        "generated_utc": {"type": "string"},
        "command": {"type": "string"},
        "quick": {"type": "boolean"},
        "wall_s": {"type": "number", "minimum": 0},
        "machine": MACHINE_SCHEMA,
        "benchmarks": {"type": "array", "items": BENCHMARK_SCHEMA},
    },
}

_TYPES: dict[str, tuple[type, ...]] = {
    "object": (dict,),
    "array": (list,),
    "string": (str,),
    "number": (int, float),
    "integer": (int,),
    "boolean": (bool,),
    "null": (type(None),),
}


def _is_type(value: Any, name: str) -> bool:
    if isinstance(value, bool) and name in ("number", "integer"):
        return False  # JSON booleans are not numbers
    return isinstance(value, _TYPES[name])


def _check(value: Any, schema: dict[str, Any], where: str, errors: list[str]) -> None:
    if "enum" in schema and value not in schema["enum"]:
        errors.append(f"{where}: {value!r} not one of {schema['enum']}")
        return
    expected = schema.get("type")
    if expected is not None:
        names = expected if isinstance(expected, list) else [expected]
        if not any(_is_type(value, name) for name in names):
            errors.append(f"{where}: expected {'/'.join(names)}, got {type(value).__name__}")
            return
    if "minimum" in schema and _is_type(value, "number") and value < schema["minimum"]:
        errors.append(f"{where}: {value} below minimum {schema['minimum']}")
    if isinstance(value, dict):
        for key in schema.get("required", []):
            if key not in value:
                errors.append(f"{where}: missing key {key!r}")
        properties = schema.get("properties", {})
        extra = schema.get("additionalProperties", True)
        for key, item in value.items():
            if key in properties:
                _check(item, properties[key], f"{where}.{key}", errors)
            elif extra is False:
                errors.append(f"{where}: unexpected key {key!r}")
            elif isinstance(extra, dict):
                _check(item, extra, f"{where}.{key}", errors)
    if isinstance(value, list) and "items" in schema:
        for index, item in enumerate(value):
            _check(item, schema["items"], f"{where}[{index}]", errors)


def validate(document: Any, schema: dict[str, Any] | None = None) -> list[str]:
    """Every way ``document`` breaks ``schema`` (default :data:`SCHEMA`); empty when valid."""
    errors: list[str] = []
    _check(document, SCHEMA if schema is None else schema, "$", errors)
    return errors
