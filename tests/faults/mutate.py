"""Mutation check of the fault tests: break the output guard, the RX timeout checks and the
sequencer's phase timeouts one at a time and see whether tests/faults catches each (by default
the catalogue and the guard-backstop tests, which inject faults into the TCU's own software).

Each mutant is applied to a private copy of the source tree (the working tree is never
touched); the fault tests run against the copy (``PYTHONPATH`` first) and stop at the first
failure. A mutant is *killed* when the tests fail. First the unmutated copy runs (the
baseline): if the tests fail there, nothing is counted and the exit status is 1. Prints one
line per mutant and the kill rate; ``--out`` writes a JSON summary.

Run: ``.venv/bin/python tests/faults/mutate.py [--only NAME ...] [--out mutants.json]``
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Mutant:
    name: str
    path: str
    old: str
    new: str


MUTANTS = (
    # ---- tooth-butt handling (tcu/sequencer/tooth_butt.py)
    Mutant(
        "tooth_butt_never_detected",
        "tcu/sequencer/tooth_butt.py",
        "if self.butt_s < tb.stall_time_s - TIME_EPS_S:",
        "if True:",
    ),
    Mutant(
        "tooth_butt_never_pulsed_through_synchronism",
        "tcu/sequencer/tooth_butt.py",
        "return self.through or alternate",
        "return alternate",
    ),
    Mutant(
        "tooth_butt_weak_push_never_boosted",
        "tcu/sequencer/tooth_butt.py",
        "self.push_boost = self.push_boost or self.stall_s >= tb.stall_time_s - TIME_EPS_S",
        "self.push_boost = False",
    ),
    Mutant(
        "tooth_butt_pulse_never_given",
        "tcu/core.py",
        "0.0 if reached else math.copysign(self.butt_torque_nm, target_rad_s)",
        "0.0",
    ),
    # ---- comfort: the torque phases, the unloaded disengagement, active damping
    Mutant(
        "disengage_at_commanded_zero_torque",
        "tcu/sequencer/sequencer.py",
        "if torque_command_nm == 0.0 and reported_ok and unloaded and held:",
        "if torque_command_nm == 0.0 and reported_ok:",
    ),
    Mutant(
        "damping_never_applied",
        "tcu/control/driveline.py",
        "torque_nm = -s.damping_gain_nm_s_rad * twist_rate_rad_s",
        "torque_nm = 0.0",
    ),
    Mutant(
        "damping_with_the_twist",
        "tcu/control/driveline.py",
        "torque_nm = -s.damping_gain_nm_s_rad * twist_rate_rad_s",
        "torque_nm = s.damping_gain_nm_s_rad * twist_rate_rad_s",
    ),
    Mutant(
        "lash_damping_never_applied",
        "tcu/core.py",
        "extra_nm += lash_damping_torque_nm(self.config, self.observer.lash_rate_rad_s)",
        "extra_nm += 0.0",
    ),
    Mutant(
        "lash_damping_with_the_relative_speed",
        "tcu/control/driveline.py",
        "torque_nm = -s.lash_damping_gain_nm_s_rad * lash_rate_rad_s",
        "torque_nm = s.lash_damping_gain_nm_s_rad * lash_rate_rad_s",
    ),
    Mutant(
        "assist_from_first_contact_into_either_gear",
        "tcu/core.py",
        "reached = along_m >= self.assist_from_m.get(seq.target_gear, math.inf)",
        "reached = along_m >= self.first_contact_m",
    ),
    Mutant(
        "torque_phases_at_the_plain_ramp_rate",
        "tcu/core.py",
        "torque_rate_limit_nm_s(self.config, ratio, jerk) if ratio else self.ramp_rate_nm_s",
        "self.ramp_rate_nm_s",
    ),
    # ---- requests during a shift (tcu/sequencer/table.py)
    Mutant(
        "request_during_a_shift_refused",
        "tcu/sequencer/table.py",
        "{E.SHIFT_REQUESTED: DEFER, E.SHIFT_REQUEST_INVALID: REJECT}",
        "{E.SHIFT_REQUESTED: REJECT, E.SHIFT_REQUEST_INVALID: REJECT}",
    ),
    # ---- leaving the old gear, a lost speed difference (tcu/sequencer/sequencer.py, guard)
    Mutant(
        "neutral_reached_while_crossing",
        "tcu/sequencer/sequencer.py",
        "and abs(inputs.sleeve_velocity_m_s) <= cfg.sequencer.neutral_settle_velocity_m_s",
        "and True",
    ),
    Mutant(
        "sync_lost_never_detected",
        "tcu/sequencer/sequencer.py",
        "return self.sync_lost_s >= self.config.sequencer.sync_lost_s - TIME_EPS_S",
        "return False",
    ),
    Mutant(
        "guard_braking_limit_ignored",
        "tcu/safety/guard.py",
        "return self.sleeve_mass_kg * away_m_s / (dt_s + self.actuator_lag_s)",
        "return math.inf",
    ),
    Mutant(
        "guard_braking_withheld",
        "tcu/safety/guard.py",
        "return self.sleeve_mass_kg * away_m_s / (dt_s + self.actuator_lag_s)",
        "return 0.0",
    ),
    Mutant(
        "speed_sync_integral_never_held",
        "tcu/control/speed_sync.py",
        "integrate = not short_nm > self.shortfall_nm",
        "integrate = True",
    ),
    Mutant(
        "frozen_breakaway_never_seen",
        "tcu/sequencer/actuator_checks.py",
        "            self.sleeve_broke_away = True",
        "            pass",
    ),
    Mutant(
        "frozen_dead_stop_never_seen",
        "tcu/sequencer/actuator_checks.py",
        "return travelled_m > cfg.frozen_position_dead_stop_travel * abs(v0_m_s) * span_s",
        "return False",
    ),
    Mutant(
        "frozen_free_force_counted_as_at_the_end_stop",
        "tcu/sequencer/actuator_checks.py",
        "cfg.frozen_position_free_force_min_n if free else cfg.frozen_position_force_min_n",
        "cfg.frozen_position_force_min_n",
    ),
    Mutant(
        "force_echo_never_late",
        "tcu/sequencer/force_echo.py",
        "self.late = self.waiting_frames > self.max_frames",
        "self.late = False",
    ),
    Mutant(
        "assist_crossing_ignored",
        "tcu/control/speed_sync.py",
        "crossing = (dw_rad_s + rate_rad_s2 * horizon_s) * dw_rad_s <= 0.0",
        "crossing = False",
    ),
    Mutant(
        "force_echo_only_from_rest",
        "tcu/sequencer/force_echo.py",
        "reported_n * sense < self.threshold_n",
        "abs(reported_n) < self.threshold_n",
    ),
    Mutant(
        "guard_bounce_ignored",
        "tcu/safety/guard.py",
        "return reach_m >= self.first_contact_m",
        "return False",
    ),
    Mutant(
        "guard_motor_speed_age_ignored",
        "tcu/safety/guard.py",
        "speeds_valid = speeds_valid and motor_speed_age_s <= self.motor_speed_age_max_s",
        "speeds_valid = bool(speeds_valid)",
    ),
    # ---- output guard (tcu/safety/guard.py)
    Mutant(
        "guard_engage_zone_always_allowed",
        "tcu/safety/guard.py",
        "if along_m <= -self.neutral_window_m or along_m >= self.engaged_threshold_m:",
        "if True:",
    ),
    Mutant(
        "guard_dw_check_inverted",
        "tcu/safety/guard.py",
        "return abs(dw) <= limit and abs(predicted) <= limit  # False for NaN",
        "return abs(dw) >= limit",
    ),
    Mutant(
        "guard_speeds_not_extrapolated",
        "tcu/safety/guard.py",
        "return self._speed_rate[name] * min(age_s + dt_s, self._prediction_max_s[name])",
        "return 0.0",
    ),
    Mutant(
        "guard_invalid_speeds_allow_engagement",
        "tcu/safety/guard.py",
        "        if not speeds_valid:\n            return False",
        "        if not speeds_valid:\n            return True",
    ),
    Mutant(
        "guard_force_kept_when_disabled_or_position_invalid",
        "tcu/safety/guard.py",
        "if force_n != 0.0 and (not enable or not position_valid):",
        "if force_n != 0.0 and False:",
    ),
    Mutant(
        "guard_zero_torque_phases_not_forced_off",
        "tcu/safety/guard.py",
        "if torque_limit == 0.0 and mode is not MotorMode.OFF:",
        "if torque_limit < 0.0 and mode is not MotorMode.OFF:",
    ),
    Mutant(
        "guard_torque_limit_not_applied",
        "tcu/safety/guard.py",
        "        if torque_nm > torque_limit:",
        "        if torque_nm > 10.0 * torque_limit + 1e9:",
    ),
    Mutant(
        "guard_force_limit_comparison_flipped",
        "tcu/safety/guard.py",
        "        if force_n > self.force_max_n:",
        "        if force_n < self.force_max_n:",
    ),
    # ---- RX timeout supervision (can_io/rx.py)
    Mutant(
        "rx_timeout_never_fires",
        "can_io/rx.py",
        "if not state.timed_out and now_s - reference_s > state.timeout_s:",
        "if not state.timed_out and now_s - reference_s > 1000.0 * state.timeout_s:",
    ),
    Mutant(
        "rx_timeout_comparison_flipped",
        "can_io/rx.py",
        "if not state.timed_out and now_s - reference_s > state.timeout_s:",
        "if not state.timed_out and now_s - reference_s < -state.timeout_s:",
    ),
    Mutant(
        "rx_error_hysteresis_ignored",
        "can_io/rx.py",
        "return state.has_value and not state.timed_out and state.error_level < "
        "self._error_threshold",
        "return state.has_value and not state.timed_out",
    ),
    # ---- sequencer phase timeouts (tcu/sequencer/sequencer.py)
    Mutant(
        "phase_timeout_never_fires",
        "tcu/sequencer/sequencer.py",
        "self.phase_time_s >= budget - TIME_EPS_S:",
        "self.phase_time_s >= 1000.0 * budget:",
    ),
    Mutant(
        "plausibility_debounce_never_elapses",
        "tcu/sequencer/plausibility.py",
        "if self.implausible_s >= self.sequencer.plausibility_debounce_s - TIME_EPS_S:",
        "if self.implausible_s >= 1000.0:",
    ),
    Mutant(
        "frozen_position_check_never_fires",
        "tcu/sequencer/actuator_checks.py",
        "return self.frozen_frames >= 2 and self.frozen_impulse_n_s >= needed_n_s",
        "return self.frozen_frames >= 2 and self.frozen_impulse_n_s >= 1e9",
    ),
    Mutant(
        "reported_force_check_never_fires",
        "tcu/sequencer/actuator_checks.py",
        "return self.force_excess_s >= cfg.force_excess_time_s - TIME_EPS_S",
        "return self.force_excess_s >= 1000.0",
    ),
    Mutant(
        "no_resume_hold_after_actuator_rx_break",
        "tcu/sequencer/sequencer.py",
        "return self.actuator_valid_s < self.config.sequencer.actuator_resume_hold_s - TIME_EPS_S",
        "return False",
    ),
    # ---- the motor's help in ENGAGE (tcu/core.py, tcu/safety/guard.py)
    Mutant(
        "engage_assist_widens_the_speed_difference",
        "tcu/control/speed_sync.py",
        "assist_nm = -self.kp * math.copysign(beyond_rad_s, dw_rad_s)",
        "assist_nm = self.kp * math.copysign(beyond_rad_s, dw_rad_s)",
    ),
    Mutant(
        "engage_assist_never_given",
        "tcu/core.py",
        "assisting = phase is P.ENGAGE and reached",
        "assisting = False",
    ),
    Mutant(
        "guard_lets_the_assist_widen_the_speed_difference",
        "tcu/safety/guard.py",
        "return math.isfinite(dw) and torque_nm * dw <= 0.0",
        "return math.isfinite(dw)",
    ),
    # ---- the actuator side of the contract (plant_sim/nodes.py)
    Mutant(
        "actuator_keeps_force_without_commands",
        "plant_sim/nodes.py",
        "            enable, force_n = False, 0.0\n",
        "            enable, force_n = self.last_inputs.shift_actuator_enable, "
        "self.last_inputs.shift_force_request_n\n",
    ),
)


def _copy_tree(destination: Path) -> None:
    listed = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.splitlines()
    for name in listed:
        source = REPO / name
        if source.is_file():
            target = destination / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)


def run_mutant(mutant: Mutant | None, tests: list[str]) -> dict[str, object]:
    """Run ``tests`` on a copy of the tree with ``mutant`` applied (None: the copy unmutated,
    the baseline, which must pass for the kill counts to mean anything)."""
    name = "baseline (no mutant)" if mutant is None else mutant.name
    with tempfile.TemporaryDirectory(prefix="mutant-") as tmp:
        root = Path(tmp)
        _copy_tree(root)
        if mutant is not None:
            target = root / mutant.path
            text = target.read_text()
            if text.count(mutant.old) != 1:
                return {"name": name, "status": "not-applied (source changed)"}
            target.write_text(text.replace(mutant.old, mutant.new))
        env = dict(os.environ, PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(root / ".numba"))
        check = subprocess.run(
            [sys.executable, "-c", "import tcu, can_io; print(tcu.__file__, can_io.__file__)"],
            cwd=root,
            env=env,
            capture_output=True,
            text=True,
        )
        if str(root) not in check.stdout:
            return {"name": name, "status": f"copy not imported: {check.stdout.strip()}"}
        started = time.perf_counter()
        result = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests],
            cwd=root,
            env=env,
            capture_output=True,
            text=True,
        )
        lines = [line for line in result.stdout.splitlines() if line.startswith("FAILED")]
        return {
            "name": name,
            "status": "killed" if result.returncode != 0 else "survived",
            "killed_by": lines[0][7:120] if lines else "",
            "wall_s": round(time.perf_counter() - started, 1),
        }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--tests",
        nargs="*",
        default=[
            "tests/tcu/test_tcu_core.py",
            "tests/tcu/test_actuator_readings_in_the_core.py",
            "tests/tcu/test_core_bad_inputs.py",
            "tests/tcu/test_actuator_checks.py",
            "tests/tcu/test_tcu_guard.py",
            "tests/tcu/test_force_echo.py",
            "tests/tcu/test_tooth_butt.py",
            "tests/tcu/test_disengage_and_resync.py",
            "tests/tcu/test_tcu_strategies.py",
            "tests/tcu/test_driveline.py",
            "tests/integration/test_shift_quality.py",
            "tests/faults/test_fault_catalogue.py",
            "tests/faults/test_guard_backstop.py",
        ],
        help="test paths run against each mutant",
    )
    parser.add_argument(
        "--no-baseline", action="store_true", help="skip the run of the unmutated copy"
    )
    args = parser.parse_args(argv)
    chosen = [m for m in MUTANTS if args.only is None or m.name in args.only]
    if not args.no_baseline:
        baseline = run_mutant(None, args.tests)
        passed = baseline["status"] == "survived"  # no mutant: "survived" = the tests pass
        if baseline["status"] in ("survived", "killed"):
            baseline["status"] = "tests pass" if passed else "tests fail"
        print(json.dumps(baseline), flush=True)
        if not passed:
            print("baseline: the tests fail without any mutant; kill counts would be void")
            if args.out is not None:
                args.out.write_text(json.dumps({"baseline": baseline}, indent=2) + "\n")
            return 1
    rows = []
    for mutant in chosen:
        row = run_mutant(mutant, args.tests)
        rows.append(row)
        print(json.dumps(row), flush=True)
    applied = [r for r in rows if r["status"] in ("killed", "survived")]
    killed = sum(1 for r in applied if r["status"] == "killed")
    summary = {
        "mutants": len(rows),
        "applied": len(applied),
        "killed": killed,
        "kill_rate": round(killed / len(applied), 3) if applied else None,
        "rows": rows,
    }
    print(f"kill rate: {killed}/{len(applied)}")
    if args.out is not None:
        args.out.write_text(json.dumps(summary, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
