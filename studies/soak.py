"""The healthy soak: many shifts in a row on a fault-free plant, each of which must complete.

An *episode* is one run of the bus-free path (:func:`cosim.offline.run_offline`, equal to the
bus run as tested) from a random operating point: synchronizer, initial gear, vehicle speed,
driver torque, where the idle gear's dog teeth stand, and a few shifts up and down, each
requested a random time after the previous one reached IN_GEAR (often in the very next
VCU_Request frame). Everything is drawn from the episode's seed, so a failure is replayed from
its seed alone.

A shift *fails* when the TCU does not bring the requested gear to IN_GEAR within
:data:`SHIFT_LIMIT_S`, when the plant does not engage it, or when the shift latches a fault,
times out an engagement or visits SAFE_NEUTRAL or FAULT_LATCHED on the way.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import can_io.codec
import cosim.offline
import tcu
from can_io.codec import DEFAULT_DBC_PATH
from cosim.offline import run_offline
from cosim.run import CosimScenario
from plant_sim.nodes import ShiftEvent
from plant_sim.params import load_params, params_from_dict, params_to_dict
from studies.runner import run_missing
from studies.sweep_store import ResultStore, code_fingerprint
from tcu.config import config_from_mapping
from tcu.types import FaultCode, Gear, ShiftPhase, TcuOutputs

# the sources whose code decides an episode's result: stored episodes of other code run again
_SOAK_SOURCES = tuple(
    str(path)
    for path in (
        Path(__file__),
        Path(cosim.offline.__file__),
        Path(can_io.codec.__file__),
        DEFAULT_DBC_PATH,
        *sorted(Path(tcu.__file__).parent.rglob("*.py")),
    )
)
FIRST_REQUEST_S = 0.1
SHIFT_LIMIT_S = 3.0  # request -> IN_GEAR beyond this is a failure (the budgets add up to less)
SETTLE_S = 0.5  # simulated after the last shift, for its metrics
VEHICLE_SPEED_RANGE_M_S = (4.0, 14.0)
DRIVER_TORQUE_RANGE_NM = (10.0, 100.0)
DELAY_RANGE_S = (0.0, 0.8)  # after IN_GEAR, before the next request
IMMEDIATE_SHARE = 0.3  # of the requests made in the first VCU_Request frame after IN_GEAR
REQUEST_AGAIN_S = 0.02  # NONE in VCU_Request this long (two frames) before a repeated request
_FAILING_CODES = frozenset(
    code.name
    for code in FaultCode
    if code not in (FaultCode.NONE, FaultCode.GUARD_LIMITED, FaultCode.TOOTH_BUTT)
)


@dataclass(frozen=True)
class Episode:
    """One soak run, drawn from ``seed`` by :func:`draw_episode`."""

    seed: int
    synchronizer: str
    initial_gear: int
    vehicle_speed_m_s: float
    driver_torque_nm: float
    idle_dog_phase_fraction: float
    delays_s: tuple[float, ...]  # before each request: after start / after the last IN_GEAR


def draw_episode(seed: int, shifts: int, synchronizer: str = "both") -> Episode:
    """The episode of ``seed``: ``shifts`` shifts, alternating up and down.

    ``synchronizer``: "spring", "cone", or "both" (even seeds spring, odd seeds cone)."""
    rng = np.random.default_rng(seed)
    if synchronizer == "both":
        synchronizer = "spring" if seed % 2 == 0 else "cone"
    delays = tuple(
        0.0 if rng.random() < IMMEDIATE_SHARE else float(rng.uniform(*DELAY_RANGE_S))
        for _ in range(shifts)
    )
    return Episode(
        seed=seed,
        synchronizer=synchronizer,
        initial_gear=int(rng.integers(1, 3)),
        vehicle_speed_m_s=float(rng.uniform(*VEHICLE_SPEED_RANGE_M_S)),
        driver_torque_nm=float(rng.uniform(*DRIVER_TORQUE_RANGE_NM)),
        idle_dog_phase_fraction=float(rng.random()),
        delays_s=delays,
    )


@dataclass
class _ShiftWatch:
    at_s: float
    gear: int
    left_in_gear: bool = False
    in_gear_s: float | None = None
    reached_gear: int = 0
    tooth_butts: int = 0
    codes: set[str] = field(default_factory=set)
    phases: set[str] = field(default_factory=set)


class SoakPlan:
    """The episode's driver: requests the next gear a delay after each IN_GEAR and watches
    what the TCU answers (a :class:`cosim.offline.RequestPlan`)."""

    def __init__(self, episode: Episode) -> None:
        self.episode = episode
        self.events: list[ShiftEvent] = []
        self.watches: list[_ShiftWatch] = []
        self.gear = episode.initial_gear
        self._end_s: float | None = None
        self._now_s = 0.0
        self._last_code = FaultCode.NONE
        self._request(FIRST_REQUEST_S + episode.delays_s[0])

    def _request(self, at_s: float) -> None:
        """Request the other gear than the one engaged (after a failed shift too)."""
        at_s = round(at_s, 6)
        self.gear = 1 if self.gear == 2 else 2
        self.events.append(ShiftEvent(at_s, self.gear))
        self.watches.append(_ShiftWatch(at_s, self.gear))

    def request_at(self, time_s: float) -> int:
        gear = 0
        for event in self.events:
            if event.at_s <= time_s + 1e-12:
                gear = event.gear
        return gear

    @property
    def done(self) -> bool:
        return self._end_s is not None and self._now_s >= self._end_s

    def observe(self, now_s: float, outputs: TcuOutputs) -> None:
        self._now_s = now_s
        code = outputs.fault_code
        watch = self.watches[-1]
        if self._end_s is not None or now_s < watch.at_s:
            self._last_code = code
            return
        if code is not self._last_code:
            # a code that appears during the shift (a latched one stays visible afterwards)
            if code is FaultCode.TOOTH_BUTT:
                watch.tooth_butts += 1
            elif code.name in _FAILING_CODES:
                watch.codes.add(code.name)
        self._last_code = code
        phase = outputs.phase
        watch.phases.add(phase.name)
        if phase is not ShiftPhase.IN_GEAR:
            watch.left_in_gear = True
        elif watch.left_in_gear:
            watch.in_gear_s = now_s - watch.at_s
            watch.reached_gear = int(outputs.current_gear)
            delay_s = self.episode.delays_s[min(len(self.watches), len(self.episode.delays_s) - 1)]
            if outputs.current_gear in (Gear.GEAR_1, Gear.GEAR_2):
                if int(outputs.current_gear) != self.gear:  # the shift did not happen
                    # VCU_Request must change to request the same gear again: NONE first
                    self.events.append(ShiftEvent(round(now_s, 6), 0))
                    delay_s = max(delay_s, REQUEST_AGAIN_S)
                self.gear = int(outputs.current_gear)
            if len(self.watches) < len(self.episode.delays_s):
                self._request(now_s + delay_s)
            else:
                self._end_s = now_s + SETTLE_S
            return
        if now_s - watch.at_s > SHIFT_LIMIT_S or phase is ShiftPhase.FAULT_LATCHED:
            self._end_s = now_s  # nothing more to learn from this episode


def failure_of(shift: dict[str, Any]) -> str | None:
    """Why a shift record failed, or None."""
    if shift["in_gear_s"] is None:
        return f"not back IN_GEAR within {SHIFT_LIMIT_S:g} s"
    if shift["reached_gear"] != shift["gear"]:
        return f"IN_GEAR in gear {shift['reached_gear']}, not {shift['gear']}"
    if shift["codes"]:
        return "fault " + ", ".join(shift["codes"])
    visited = {"SAFE_NEUTRAL", "FAULT_LATCHED"} & set(shift["phases"])
    if visited:
        return "visited " + ", ".join(sorted(visited))
    if not shift["engaged"]:
        return "the plant did not engage"
    return None


@dataclass(frozen=True)
class SoakItem:
    """One episode to run, with its calibration and plant parameters (picklable)."""

    episode: Episode
    calibration: dict[str, Any]
    params: dict[str, Any]
    strategy: str | None

    def key(self) -> str:
        text = json.dumps(
            {
                "kind": "healthy-soak",
                "code": code_fingerprint(_SOAK_SOURCES),
                "episode": dataclasses.asdict(self.episode),
                "calibration": self.calibration,
                "params": self.params,
                "strategy": self.strategy,
            },
            sort_keys=True,
            separators=(",", ":"),
        )
        return hashlib.sha256(text.encode()).hexdigest()[:24]


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def run_episode(item: SoakItem) -> dict[str, Any]:
    """Run one episode; its shifts as JSON-ready records (see :func:`failure_of`)."""
    episode = item.episode
    plan = SoakPlan(episode)
    budget_s = FIRST_REQUEST_S + len(episode.delays_s) * (SHIFT_LIMIT_S + DELAY_RANGE_S[1])
    scenario = CosimScenario(
        synchronizer=episode.synchronizer,
        strategy=item.strategy,
        initial_gear=episode.initial_gear,
        vehicle_speed_m_s=episode.vehicle_speed_m_s,
        driver_torque_nm=episode.driver_torque_nm,
        shifts=(),
        duration_s=budget_s + SETTLE_S,
    )
    result = run_offline(
        scenario,
        config_from_mapping(item.calibration),
        params_from_dict(item.params),
        plan=plan,
        idle_dog_phase_fraction=episode.idle_dog_phase_fraction,
    )
    metrics = {at_s: m for at_s, _, m in result.shifts}
    shifts = []
    for watch in plan.watches:
        shift_metrics = metrics.get(watch.at_s)
        shifts.append(
            {
                "at_s": watch.at_s,
                "gear": watch.gear,
                "in_gear_s": watch.in_gear_s,
                "reached_gear": watch.reached_gear,
                "tooth_butts": watch.tooth_butts,
                "codes": sorted(watch.codes),
                "phases": sorted(watch.phases),
                "engaged": bool(shift_metrics and shift_metrics.engaged),
                "t_s_s": _finite_or_none(shift_metrics.t_s_s) if shift_metrics else None,
                "jerk_engagement_m_s3": (
                    _finite_or_none(shift_metrics.jerk_engagement_max_m_s3)
                    if shift_metrics
                    else None
                ),
            }
        )
    return {"seed": episode.seed, "synchronizer": episode.synchronizer, "shifts": shifts}


@dataclass(frozen=True)
class SoakSettings:
    """What ``tcu soak`` runs: ``episodes`` episodes of ``shifts_per_episode`` shifts."""

    shifts: int
    shifts_per_episode: int = 4
    synchronizer: str = "both"
    first_seed: int = 0
    strategy: str | None = None

    @property
    def episodes(self) -> int:
        return math.ceil(self.shifts / self.shifts_per_episode)

    def episode(self, index: int) -> Episode:
        seed = self.first_seed + index
        left = self.shifts - index * self.shifts_per_episode
        return draw_episode(seed, min(self.shifts_per_episode, left), self.synchronizer)


def run_soak(
    settings: SoakSettings,
    calibration: dict[str, Any],
    params: dict[str, Any] | None = None,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    store: ResultStore | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """Every episode's record, in seed order; kept in ``store`` as each finishes."""
    params = params if params is not None else params_to_dict(load_params())
    items = [
        SoakItem(settings.episode(i), calibration, params, settings.strategy)
        for i in range(settings.episodes)
    ]
    keys = [item.key() for item in items] if store is not None else []

    def reuse(index: int) -> dict[str, Any] | None:
        if store is None or keys[index] not in store:
            return None
        return dict(store.metrics[keys[index]])

    def on_new(index: int, record: dict[str, Any]) -> None:
        if store is not None:
            store.add(keys[index], f"seed {items[index].episode.seed}", record)
        if progress is not None:
            progress(1)

    return run_missing(run_episode, items, reuse, on_new, workers=workers, scheduler=scheduler)


def _percentiles(values: Sequence[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p95": None, "max": None}
    array = np.asarray(values, dtype=float)
    return {
        "p50": float(np.percentile(array, 50)),
        "p95": float(np.percentile(array, 95)),
        "max": float(array.max()),
    }


def summarise(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Success rate, failures, counts and distributions over all episodes' shifts."""
    shifts = [(r, s) for r in records for s in r["shifts"]]
    failures = []
    for record, shift in shifts:
        reason = failure_of(shift)
        if reason is not None:
            failures.append(
                {
                    "seed": record["seed"],
                    "synchronizer": record["synchronizer"],
                    "at_s": shift["at_s"],
                    "gear": shift["gear"],
                    "reason": reason,
                }
            )
    codes = [c for _, s in shifts for c in s["codes"]]
    by_sync: dict[str, Any] = {}
    for name in sorted({r["synchronizer"] for r in records}):
        chosen = [s for r, s in shifts if r["synchronizer"] == name]
        by_sync[name] = {
            "shifts": len(chosen),
            "t_s_s": _percentiles([s["t_s_s"] for s in chosen if s["t_s_s"] is not None]),
            "jerk_engagement_m_s3": _percentiles(
                [s["jerk_engagement_m_s3"] for s in chosen if s["jerk_engagement_m_s3"]]
            ),
            "request_to_in_gear_s": _percentiles(
                [s["in_gear_s"] for s in chosen if s["in_gear_s"] is not None]
            ),
        }
    return {
        "shifts": len(shifts),
        "completed": len(shifts) - len(failures),
        "success_rate": (len(shifts) - len(failures)) / len(shifts) if shifts else None,
        "engaged": sum(1 for _, s in shifts if s["engaged"]),
        "engage_timeouts": codes.count("ENGAGE_TIMEOUT"),
        "latched_faults": len(codes),
        "safe_neutral": sum(1 for _, s in shifts if "SAFE_NEUTRAL" in s["phases"]),
        "fault_latched": sum(1 for _, s in shifts if "FAULT_LATCHED" in s["phases"]),
        "tooth_butts": sum(s["tooth_butts"] for _, s in shifts),
        "shifts_with_a_tooth_butt": sum(1 for _, s in shifts if s["tooth_butts"]),
        "by_synchronizer": by_sync,
        "failures": failures,
    }
