"""Plant-side fault injection: sensor, actuator, spring and EM faults on simulated time.

A :class:`PlantFaultInjector` sits in :class:`~plant_sim.nodes.PlantNodes`: it alters the
commands the plant applies (actuator and EM faults), the values the plant's nodes report
(sensor faults) and, for a broken torque spring, the plant parameters. The plant's own trace
(the KPIs) keeps the true values. Every fault acts within ``[start_s, end_s)``.

=========================== ===============================================================
kind                        effect (``value``'s meaning)
=========================== ===============================================================
``position_stuck``          SAC reports the sleeve position (and zero velocity) frozen at
                            fault start
``position_offset``         SAC reports position + ``value`` (m)
``position_noise``          SAC reports position + Gaussian noise, std ``value`` (m), seeded
``position_out_of_range``   SAC reports ``value`` (m; beyond the travel, e.g. 0.025)
``speed_sensor_loss``       TSM reports an output-shaft speed of 0 (a lost speed signal)
``actuator_jammed``         the shift actuator delivers no force (the sleeve stays put);
                            it reports the force it delivers (0)
``actuator_weak``           the actuator force is limited to ±``value`` (N)
``spring_broken``           torque-spring stiffness × ``value`` (default 0.001: broken)
``em_torque_frozen``        the EM keeps the torque request of fault start whatever is
                            requested (not following its torque/speed request); the
                            inverter reports the torque it really produces
``em_no_response``          the EM produces no torque whatever is requested (mode OFF)
=========================== ===============================================================
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from can_io.contract import MotorMode
from can_io.faulty_bus import FrameFault, FrameFaultError
from plant_sim.plant import Plant, PlantInputs, PlantOutputs

PLANT_FAULT_KINDS = (
    "position_stuck",
    "position_offset",
    "position_noise",
    "position_out_of_range",
    "speed_sensor_loss",
    "actuator_jammed",
    "actuator_weak",
    "spring_broken",
    "em_torque_frozen",
    "em_no_response",
)
_DEFAULT_VALUE = {
    "position_offset": 0.003,
    "position_noise": 0.002,
    "position_out_of_range": 0.025,
    "actuator_weak": 30.0,
    "spring_broken": 0.001,
}


class PlantFaultError(ValueError):
    """A plant fault definition is wrong; the text names the field (one line)."""


@dataclass(frozen=True)
class PlantFault:
    """One plant fault active within ``[start_s, end_s)`` (simulated s)."""

    kind: str
    start_s: float
    end_s: float = math.inf
    value: float | None = None  # None: the kind's default (see the module table)

    def __post_init__(self) -> None:
        if self.kind not in PLANT_FAULT_KINDS:
            raise PlantFaultError(
                f"fault.kind: {self.kind!r} unknown (allowed: {', '.join(PLANT_FAULT_KINDS)})"
            )
        if not (math.isfinite(self.start_s) and self.start_s >= 0.0):
            raise PlantFaultError(f"fault.start_s: must be >= 0 s, got {self.start_s}")
        if not self.end_s > self.start_s:
            raise PlantFaultError(f"fault.end_s: must be > start_s, got {self.end_s}")
        if self.value is not None and not math.isfinite(self.value):
            raise PlantFaultError(f"fault.value: must be finite, got {self.value}")
        if self.kind in ("actuator_weak", "position_noise") and self.level <= 0.0:
            raise PlantFaultError(f"fault.value: must be > 0 for {self.kind}, got {self.value}")

    @property
    def level(self) -> float:
        return self.value if self.value is not None else _DEFAULT_VALUE.get(self.kind, 0.0)

    def active(self, now_s: float) -> bool:
        return self.start_s <= now_s < self.end_s


class PlantFaultInjector:
    """Applies a list of :class:`PlantFault` to one plant's commands and reports."""

    def __init__(self, faults: Sequence[PlantFault], seed: int = 0) -> None:
        self.faults = tuple(faults)
        self._rng = np.random.default_rng(seed)
        self._frozen_position: dict[int, tuple[float, float]] = {}
        self._frozen_torque: dict[int, float] = {}
        self._spring_packed: dict[int, np.ndarray] = {}
        self._healthy_packed: np.ndarray | None = None
        self.first_active_s: dict[str, float] = {}

    def _active(self, now_s: float) -> list[tuple[int, PlantFault]]:
        active = [(i, f) for i, f in enumerate(self.faults) if f.active(now_s)]
        for _, fault in active:
            self.first_active_s.setdefault(fault.kind, now_s)
        return active

    def adjust_inputs(self, inputs: PlantInputs, now_s: float, plant: Plant) -> PlantInputs:
        """The commands the faulty actuator/EM really apply (called before the plant step)."""
        self._apply_spring(now_s, plant)
        for index, fault in self._active(now_s):
            if fault.kind == "actuator_jammed":
                inputs = dataclasses.replace(inputs, shift_force_request_n=0.0)
            elif fault.kind == "actuator_weak":
                limit = fault.level
                force = max(-limit, min(limit, inputs.shift_force_request_n))
                inputs = dataclasses.replace(inputs, shift_force_request_n=force)
            elif fault.kind == "em_torque_frozen":
                frozen = self._frozen_torque.setdefault(index, plant.outputs().motor_torque_nm)
                inputs = dataclasses.replace(
                    inputs, motor_mode=int(MotorMode.TORQUE), motor_torque_request_nm=frozen
                )
            elif fault.kind == "em_no_response":
                inputs = dataclasses.replace(
                    inputs,
                    motor_mode=int(MotorMode.OFF),
                    motor_torque_request_nm=0.0,
                    motor_speed_request_rad_s=0.0,
                )
        return inputs

    def _apply_spring(self, now_s: float, plant: Plant) -> None:
        # the plant reads its parameters from one packed array; a broken spring swaps it
        springs = [(i, f) for i, f in enumerate(self.faults) if f.kind == "spring_broken"]
        if not springs:
            return
        if self._healthy_packed is None:
            self._healthy_packed = plant._p
        for index, fault in springs:
            if fault.active(now_s):
                self.first_active_s.setdefault(fault.kind, now_s)
                packed = self._spring_packed.get(index)
                if packed is None:
                    from plant_sim import model

                    spring = plant.params.spring
                    broken = dataclasses.replace(
                        plant.params,
                        spring=dataclasses.replace(
                            spring,
                            spring_stiffness_nm_rad=spring.spring_stiffness_nm_rad * fault.level,
                        ),
                    )
                    packed = model.pack_params(broken)
                    self._spring_packed[index] = packed
                plant._p = packed
                return
        plant._p = self._healthy_packed

    def reported(self, outputs: PlantOutputs, now_s: float) -> PlantOutputs:
        """What the SAC and TSM report (sensor faults); the trace keeps the truth."""
        for index, fault in self._active(now_s):
            kind = fault.kind
            if kind == "position_stuck":
                x, v = self._frozen_position.setdefault(
                    index, (outputs.sleeve_position_m, outputs.sleeve_velocity_m_s)
                )
                outputs = dataclasses.replace(
                    outputs, sleeve_position_m=x, sleeve_velocity_m_s=0.0 * v
                )
            elif kind == "position_offset":
                outputs = dataclasses.replace(
                    outputs, sleeve_position_m=outputs.sleeve_position_m + fault.level
                )
            elif kind == "position_noise":
                noise = float(self._rng.normal(0.0, fault.level))
                outputs = dataclasses.replace(
                    outputs, sleeve_position_m=outputs.sleeve_position_m + noise
                )
            elif kind == "position_out_of_range":
                outputs = dataclasses.replace(outputs, sleeve_position_m=fault.level)
            elif kind == "speed_sensor_loss":
                outputs = dataclasses.replace(outputs, output_shaft_speed_rad_s=0.0)
            elif kind in ("actuator_jammed", "actuator_weak"):
                pass  # the plant's actual force already shows the fault
        return outputs


# ----------------------------------------------------------------- scenario files (TOML)
@dataclass(frozen=True)
class FaultScenario:
    """Faults of one run: frames the plant sends, frames the TCU sends, the plant itself."""

    plant_frame: tuple[FrameFault, ...] = ()
    tcu_frame: tuple[FrameFault, ...] = ()
    plant: tuple[PlantFault, ...] = ()
    seed: int = 0

    def injector(self) -> PlantFaultInjector | None:
        return PlantFaultInjector(self.plant, seed=self.seed) if self.plant else None


_FRAME_KEYS = {f.name for f in dataclasses.fields(FrameFault)} | {"side"}
_PLANT_KEYS = {f.name for f in dataclasses.fields(PlantFault)}


def fault_scenario_from_mapping(document: Mapping[str, Any]) -> FaultScenario:
    """Build from a parsed TOML document (``[[frame]]``, ``[[plant]]``, ``seed``); raises
    :class:`PlantFaultError` naming the entry and key (one line)."""
    unknown = sorted(set(document) - {"frame", "plant", "seed"})
    if unknown:
        raise PlantFaultError(f"{unknown[0]}: unknown key (known: frame, plant, seed)")
    plant_frame: list[FrameFault] = []
    tcu_frame: list[FrameFault] = []
    for index, item in enumerate(document.get("frame", [])):
        where = f"frame[{index}]"
        if not isinstance(item, Mapping):
            raise PlantFaultError(f"{where}: must be a table")
        bad = sorted(set(item) - _FRAME_KEYS)
        if bad:
            raise PlantFaultError(f"{where}.{bad[0]}: unknown key")
        values = dict(item)
        side = values.pop("side", "plant")
        if side not in ("plant", "tcu"):
            raise PlantFaultError(f"{where}.side: {side!r} unknown (allowed: plant, tcu)")
        if "messages" in values:
            values["messages"] = tuple(values["messages"])
        try:
            fault = FrameFault(**values)
        except FrameFaultError as exc:
            raise PlantFaultError(f"{where}: {exc}") from None
        except TypeError as exc:
            raise PlantFaultError(f"{where}: {exc}") from None
        (plant_frame if side == "plant" else tcu_frame).append(fault)
    plant: list[PlantFault] = []
    for index, item in enumerate(document.get("plant", [])):
        where = f"plant[{index}]"
        if not isinstance(item, Mapping):
            raise PlantFaultError(f"{where}: must be a table")
        bad = sorted(set(item) - _PLANT_KEYS)
        if bad:
            raise PlantFaultError(f"{where}.{bad[0]}: unknown key")
        try:
            plant.append(PlantFault(**dict(item)))
        except PlantFaultError as exc:
            raise PlantFaultError(f"{where}: {exc}") from None
        except TypeError as exc:
            raise PlantFaultError(f"{where}: {exc}") from None
    seed = document.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise PlantFaultError(f"seed: must be an integer, got {seed!r}")
    return FaultScenario(tuple(plant_frame), tuple(tcu_frame), tuple(plant), seed)


def load_fault_scenario(path: str | Path) -> FaultScenario:
    """Load a fault scenario TOML file (see docs/faults.md); errors name the entry and key."""
    try:
        with Path(path).open("rb") as handle:
            document = tomllib.load(handle)
    except OSError as exc:
        raise PlantFaultError(f"{path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise PlantFaultError(f"{path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise PlantFaultError(f"{path}: not a TOML file (not UTF-8 text)") from None
    return fault_scenario_from_mapping(document)
