"""Physics checks of the plant model (acceptance criteria of the plant issue)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from can_io.contract import MotorMode
from plant_sim import model as m
from plant_sim.driver import RPM, run_engagement
from plant_sim.params import PlantParams, load_params, with_overrides
from plant_sim.plant import Plant, PlantInputs

LOSSLESS = {
    "powertrain.input_shaft_damping_nm_s_rad": 0.0,
    "powertrain.output_shaft_damping_nm_s_rad": 0.0,
    "powertrain.half_shaft_damping_nm_s_rad": 0.0,
    "powertrain.tyre_damping_nm_s_rad": 0.0,
    "powertrain.em_drag_nm_s_rad": 0.0,
    "powertrain.final_drive_drag_nm_s_rad": 0.0,
    "vehicle.rolling_resistance_coeff": 0.0,
    "vehicle.drag_coeff": 0.0,
    "sleeve.axial_damping_n_s_m": 0.0,
    "sleeve.end_stop_damping_n_s_m": 0.0,
    "sleeve.ring_contact_damping_n_s_m": 0.0,
    "sleeve.dog_contact_damping_n_s_m": 0.0,
    "sleeve.ring_chamfer_friction": 0.0,
    "sleeve.dog_chamfer_friction": 0.0,
    "sleeve.flank_friction": 0.0,
    "spring.spring_damping_nm_s_rad": 0.0,
    "spring.limiter_damping_nm_s_rad": 0.0,
}


@pytest.fixture(scope="module")
def params() -> PlantParams:
    return load_params()


def _lossless_engagement(p: PlantParams, dw_rad_s: float, force_n: float):
    """Run until one full engagement (+20 ms) or 0.4 s; return (engaged, drift J, scale J, E0)."""
    plant = Plant(
        p, "spring", initial_gear=0, vehicle_speed_m_s=10.0, speed_difference_rad_s=dw_rad_s
    )
    # constant force, EM off; the actuator lag state only feeds F, its work is W_SHIFT
    plant.apply_inputs(PlantInputs(force_n, True, MotorMode.OFF))
    ke0, pe0 = plant.energy_j()
    e0 = ke0 + pe0
    ke_rel0 = (
        0.5
        * (p.powertrain.em_inertia_kg_m2 + p.powertrain.input_inertia_kg_m2)
        * (dw_rad_s * p.powertrain.gear2_ratio) ** 2
    )
    drift = 0.0
    engaged_at = None
    for k in range(400):
        plant.advance(1e-3)
        ke, pe = plant.energy_j()
        drift = max(drift, abs(ke + pe - e0 - plant.x[m.W_SHIFT]))
        if engaged_at is None and plant.outputs().sync_stage == 6:
            engaged_at = k
        if engaged_at is not None and k - engaged_at >= 20:
            break
    return engaged_at is not None, drift, ke_rel0 + abs(plant.x[m.W_SHIFT]), e0


def test_energy_is_conserved_without_damping_and_friction(params: PlantParams) -> None:
    """Kinetic + spring + contact energy minus the shift-force work stays constant over one
    full engagement. Without damping many engagements rattle on for long, so the check uses
    the first of a few conditions that engages within 0.4 s."""
    p = with_overrides(params, LOSSLESS)
    for dw_rpm, force_n in ((30.0, 250.0), (60.0, 250.0), (60.0, 300.0), (30.0, 300.0)):
        engaged, drift, scale, e0 = _lossless_engagement(p, dw_rpm * RPM, force_n)
        if engaged:
            break
    assert engaged  # one full engagement, neutral to end stop
    assert drift / e0 < 0.01  # acceptance: < 1 % of the total (mostly vehicle) energy
    # and, much stricter, small against the energy the synchronizer actually exchanges
    assert drift / scale < 0.05


def test_halving_the_step_changes_ts_and_jerk_little(params: PlantParams) -> None:
    coarse = run_engagement(params, "spring", 30 * RPM, 150.0).metrics
    fine_params = with_overrides(params, {"sim.step_s": params.sim.step_s / 2})
    fine = run_engagement(fine_params, "spring", 30 * RPM, 150.0).metrics
    assert coarse.engaged and fine.engaged
    assert abs(coarse.t_s_s - fine.t_s_s) / fine.t_s_s < 0.01
    assert abs(coarse.jerk_max_m_s3 - fine.jerk_max_m_s3) / fine.jerk_max_m_s3 < 0.03


def test_zero_speed_difference_with_aligned_teeth_needs_no_synchronisation(
    params: PlantParams,
) -> None:
    """dw = 0 and the sleeve teeth in front of the gaps and slots: the sleeve passes straight,
    the torque spring is never loaded and stage 2 (speed synchronisation) never occurs.
    Drag and driving resistance are off so that the free EM side and the output side coast
    alike (otherwise they drift apart by a few rad/s^2 and create a speed difference)."""
    p = with_overrides(
        params,
        {
            "sleeve.initial_phase_fraction": 0.0,
            "spring.dog_offset_fraction": 0.0,
            "powertrain.em_drag_nm_s_rad": 0.0,
            "powertrain.final_drive_drag_nm_s_rad": 0.0,
            "vehicle.rolling_resistance_coeff": 0.0,
            "vehicle.drag_coeff": 0.0,
        },
    )
    res = run_engagement(p, "spring", 0.0, 150.0)
    tr = res.trace
    assert res.metrics.engaged
    assert np.max(np.abs(tr.spring_torque_nm)) < 1e-6
    assert not np.any(tr.sync_stage == 2) and not np.any(tr.sync_stage == 4)
    before_engaged = tr.sleeve_position_m < p.sleeve.engaged_detect_m
    assert np.max(np.abs(tr.speed_difference_rad_s[before_engaged])) < 1e-6


def test_in_gear_acceleration_matches_the_force_balance(params: PlantParams) -> None:
    torque_nm = 80.0
    plant = Plant(
        params, "spring", initial_gear=1, vehicle_speed_m_s=12.0, motor_torque_nm=torque_nm
    )
    inputs = PlantInputs(0.0, False, MotorMode.TORQUE, torque_nm)
    for _ in range(300):
        out = plant.step(inputs, 1e-3)
    pt, veh = params.powertrain, params.vehicle
    r = veh.wheel_radius_m
    v = out.vehicle_speed_m_s
    i_tot = pt.gear1_ratio * pt.final_drive_ratio
    w_m = v / r * i_tot
    f_res = (
        veh.mass_kg * veh.gravity_m_s2 * veh.rolling_resistance_coeff * math.tanh(v / 0.1)
        + 0.5 * veh.air_density_kg_m3 * veh.drag_coeff * veh.frontal_area_m2 * v * v
    )
    t_wheel = (torque_nm - pt.em_drag_nm_s_rad * w_m) * i_tot - pt.final_drive_drag_nm_s_rad * v / r
    j_tot = (
        veh.mass_kg * r**2
        + veh.tyre_inertia_kg_m2
        + pt.wheel_inertia_kg_m2
        + pt.final_drive_inertia_kg_m2
        + pt.final_drive_ratio**2 * (pt.output_inertia_kg_m2 + params.spring.ring_inertia_kg_m2)
        + i_tot**2 * (pt.em_inertia_kg_m2 + pt.input_inertia_kg_m2)
    )
    a_expected = (t_wheel - f_res * r) / j_tot * r
    assert out.engaged_gear == 1
    assert out.vehicle_accel_m_s2 == pytest.approx(a_expected, rel=0.01)
    assert out.motor_speed_rad_s == pytest.approx(w_m, rel=1e-3)


PHASES = (0.0, 0.25, 0.5, 0.75, 1.0)


@pytest.mark.parametrize("dw_rpm", [-60.0, -30.0, 30.0, 45.0, 60.0])
def test_engages_at_the_tcu_residual_from_any_tooth_phase(params: PlantParams, dw_rpm) -> None:
    """The TCU starts the engagement at a residual of about 30 rpm in the shift's natural
    direction; the spring synchronizer must engage from any tooth phase, both signs."""
    for phase in PHASES:
        p = with_overrides(params, {"sleeve.initial_phase_fraction": phase})
        res = run_engagement(p, "spring", dw_rpm * RPM, 150.0)
        assert res.metrics.engaged, (dw_rpm, phase)
        assert res.metrics.t_s_s < 0.2, (dw_rpm, phase, res.metrics.t_s_s)


@pytest.mark.xfail(
    strict=True,
    reason="known model deviation: with the dog slots half a pitch behind the guide-ring gaps "
    "the shift force alone cannot wind the spring far enough (index torque 5.8 N*m at 150 N "
    "< k_sp * offset 9.8 N*m); below about 25 rpm the sleeve stays blocked; see docs/model.md",
)
def test_engages_at_small_residual_speed_differences(params: PlantParams) -> None:
    for dw_rpm in (0.0, 5.0, 10.0, 20.0, -10.0):
        for phase in PHASES:
            p = with_overrides(params, {"sleeve.initial_phase_fraction": phase})
            assert run_engagement(p, "spring", dw_rpm * RPM, 150.0).metrics.engaged


def test_a_sleeve_stopped_just_short_of_the_end_stop_counts_engaged(params: PlantParams) -> None:
    """The TCU releases the force at its own threshold (9.5 mm); flank friction can hold the
    sleeve a fraction of a millimetre short of the stop. Plant and metrics call it engaged."""
    plant = Plant(params, "spring", initial_gear=1, vehicle_speed_m_s=10.0)
    plant.x[m.X_S] = -(params.sleeve.engaged_position_m - 0.3e-3)  # 9.7 mm, in the dog slots
    out = plant.step(PlantInputs(0.0, False, MotorMode.TORQUE, 0.0), 1e-3)
    assert out.engaged_gear == 1
