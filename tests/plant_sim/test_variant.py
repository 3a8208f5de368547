"""The aligned, preloaded guide-ring variant (reading C of docs/model.md) and the preload term.

The shipped set keeps the half-pitch dog offset (reading A); these tests pin what the variant
delivers that the shipped set does not (engagement from 0 rpm, t_s rising with inertia), so a
change of the shipped reading can be judged against them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from plant_sim import model as m
from plant_sim.driver import RPM, run_engagement
from plant_sim.params import PlantParams, load_params, with_overrides
from plant_sim.plant import Plant
from studies.experiments import run_sweep

VARIANT = Path(__file__).parents[2] / "plant_sim" / "data" / "variant_aligned_preloaded.toml"
NO_DRAG = {
    "powertrain.em_drag_nm_s_rad": 0.0,
    "powertrain.final_drive_drag_nm_s_rad": 0.0,
    "vehicle.rolling_resistance_coeff": 0.0,
    "vehicle.drag_coeff": 0.0,
}


@pytest.fixture(scope="module")
def variant() -> PlantParams:
    return load_params(VARIANT)


def test_zero_preload_leaves_the_shipped_model_unchanged() -> None:
    shipped = load_params()
    assert shipped.spring.preload_torque_nm == 0.0
    a = run_engagement(shipped, "spring", 30 * RPM, 150.0).metrics
    b = run_engagement(
        with_overrides(shipped, {"spring.preload_torque_nm": 0.0}), "spring", 30 * RPM, 150.0
    ).metrics
    assert a.t_s_s == b.t_s_s and a.jerk_max_m_s3 == b.jerk_max_m_s3


def test_preload_holds_the_ring_on_its_stops_below_the_preload(variant: PlantParams) -> None:
    """Torque on the spring set vs wind-up: the stop stiffness up to the preload, then
    preload + k_sp * psi; the potential is the integral (energy test below relies on it)."""
    plant = Plant(variant, "spring", initial_gear=0, speed_difference_rad_s=0.0)
    pre, k_sp = variant.spring.preload_torque_nm, variant.spring.spring_stiffness_nm_rad
    k_stop = variant.spring.limiter_stiffness_nm_rad
    psi_stop = pre / k_stop
    p, u = m.pack_params(variant), np.zeros(m.NU)
    dx, diag = np.zeros(m.NX), np.zeros(m.ND)
    energy = []
    for psi, expected in (
        (0.5 * psi_stop, (k_stop + k_sp) * 0.5 * psi_stop),
        (0.05, pre + k_sp * 0.05),
        (0.05 + 1e-6, pre + k_sp * (0.05 + 1e-6)),
    ):
        x = plant.x.copy()
        x[m.TH_R2] += psi  # ring speed = dog speed: no spring damping torque
        m.derivs(x, u, p, m.SYNC_SPRING, dx, diag)
        assert diag[m.D_SPRING_T] == pytest.approx(expected, rel=1e-6)
        energy.append(diag[m.D_EPOT])
    # the potential's slope is the spring torque (conservative)
    assert (energy[2] - energy[1]) / 1e-6 == pytest.approx(pre + k_sp * 0.05, rel=1e-3)


@pytest.mark.parametrize("dw_rpm", [-60.0, -30.0, -10.0, 0.0, 5.0, 10.0, 20.0, 30.0, 45.0, 60.0])
def test_variant_engages_from_any_residual_and_tooth_phase(variant: PlantParams, dw_rpm) -> None:
    for phase in (0.0, 0.25, 0.5, 0.75, 1.0):
        p = with_overrides(variant, {"sleeve.initial_phase_fraction": phase})
        res = run_engagement(p, "spring", dw_rpm * RPM, 150.0)
        assert res.metrics.engaged, (dw_rpm, phase)


def test_variant_zero_speed_difference_in_front_of_the_gaps_needs_nothing(
    variant: PlantParams,
) -> None:
    """Shipped variant geometry (no artificial dog offset): with the sleeve in front of the
    gaps and no speed difference it passes straight through ring and dog: no spring torque,
    no stage 2 or 4, no speed difference."""
    p = with_overrides(variant, {**NO_DRAG, "sleeve.initial_phase_fraction": 0.0})
    tr = run_engagement(p, "spring", 0.0, 150.0).trace
    assert np.max(np.abs(tr.spring_torque_nm)) < 1e-6
    assert not np.any(tr.sync_stage == 2) and not np.any(tr.sync_stage == 4)
    assert np.max(tr.sleeve_position_m) >= p.sleeve.engaged_detect_m


def test_variant_engaging_time_and_jerk_rise_with_inertia(variant: PlantParams) -> None:
    rows = run_sweep("inertia", variant, workers=1).rows
    ts = np.array([r["t_s_s"] for r in rows])
    jerk = np.array([r["jerk_max_m_s3"] for r in rows])
    assert np.all(np.diff(ts) > 0), ts
    assert np.all(np.diff(jerk) > 0), jerk


def test_variant_conserves_energy_without_damping_and_friction(variant: PlantParams) -> None:
    """At 30 rpm / 150 N: 0.008 J of 8e4 J. (At 60 rpm / 250 N the undamped ring rattles
    chaotically against its stops; single hard impacts give 0.14 J at 10 us, 50 J at 5 us.)"""
    from tests.plant_sim.test_physics import LOSSLESS, _lossless_engagement

    p = with_overrides(variant, LOSSLESS)
    engaged, drift, scale, e0 = _lossless_engagement(p, 30 * RPM, 150.0)
    assert engaged
    assert drift / e0 < 0.01 and drift / scale < 0.05
