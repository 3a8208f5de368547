"""The plant as an object: ``Plant(params, ...).step(PlantInputs, dt_s) -> PlantOutputs``.

The object only holds the state vector and calls the compiled fixed-step kernel of
:mod:`plant_sim.model`; it does no I/O, so the same plant serves offline runs, the CAN nodes and
tests. ``step`` never raises on bad input values: NaN/inf requests are treated as zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from can_io.contract import MotorMode
from plant_sim import model as m
from plant_sim.params import ParameterError, PlantParams


@dataclass(frozen=True)
class PlantInputs:
    """Commands from the TCU (via the shift actuator controller and the inverter)."""

    shift_force_request_n: float = 0.0  # + pushes the sleeve towards gear 2
    shift_actuator_enable: bool = False  # False: the actuator force decays to 0
    motor_mode: int = MotorMode.OFF  # 0 OFF, 1 TORQUE, 2 SPEED
    motor_torque_request_nm: float = 0.0  # used in TORQUE mode
    motor_speed_request_rad_s: float = 0.0  # used in SPEED mode (inverter's own speed PI)


@dataclass(frozen=True)
class PlantOutputs:
    """Measurable plant state after a step, plus model diagnostics. SI units."""

    time_s: float
    sleeve_position_m: float  # 0 neutral, + towards gear 2
    sleeve_velocity_m_s: float
    shift_force_actual_n: float
    motor_speed_rad_s: float
    motor_torque_nm: float
    output_shaft_speed_rad_s: float
    vehicle_speed_m_s: float
    vehicle_accel_m_s2: float
    engaged_gear: int  # 0 neutral, 1, 2 from the sleeve geometry
    sync_stage: int  # 0 neutral, 1..5 engagement stages (Section 2.3), 6 engaged
    speed_difference_rad_s: float  # dog gear of the side the sleeve is on minus output shaft
    spring_torque_nm: float  # torque spring + limiter on that side's dog gear (spring type)
    cone_torque_nm: float  # cone friction torque on that side's ring (cone type)
    shift_work_j: float  # integral of F*v since start
    friction_work_j: float  # synchronizer friction work since start (chamfers, flanks, cone)


@dataclass
class RecordBuffer:
    """Rows of :data:`plant_sim.model.NREC` columns recorded during steps."""

    chunks: list[np.ndarray] = field(default_factory=list)

    def array(self) -> np.ndarray:
        if not self.chunks:
            return np.empty((0, m.NREC))
        return np.concatenate(self.chunks, axis=0)


def _finite(value: float) -> float:
    v = float(value)
    return v if math.isfinite(v) else 0.0


class Plant:
    """EV powertrain with the two-speed AMT; spring-based or cone synchronizer.

    Parameters
    ----------
    params: the plant parameters.
    synchronizer: "spring" (guide ring + torque springs) or "cone" (blocking-ring cone).
    initial_gear: 1 or 2 to start in gear at a quasi-steady state with ``motor_torque_nm``;
        0 to start in neutral with ``speed_difference_rad_s`` on the side of ``target_gear``.
    vehicle_speed_m_s: initial vehicle speed [m/s] (>= 0).
    speed_difference_rad_s: neutral start only; dog gear speed minus output shaft speed of
        ``target_gear`` [rad/s], i.e. motor_speed/i_gn - output_shaft_speed.
    record_every_s: if given, the state is recorded at this interval (see :meth:`records`).
    """

    def __init__(
        self,
        params: PlantParams,
        synchronizer: str = "spring",
        initial_gear: int = 1,
        vehicle_speed_m_s: float = 10.0,
        *,
        motor_torque_nm: float = 0.0,
        speed_difference_rad_s: float = 0.0,
        target_gear: int = 2,
        record_every_s: float | None = None,
        idle_dog_phase_fraction: float = 0.0,
    ) -> None:
        if synchronizer not in ("spring", "cone"):
            raise ParameterError(f"synchronizer must be 'spring' or 'cone', got {synchronizer!r}")
        if initial_gear not in (0, 1, 2):
            raise ParameterError(f"initial_gear must be 0, 1 or 2, got {initial_gear!r}")
        if target_gear not in (1, 2):
            raise ParameterError(f"target_gear must be 1 or 2, got {target_gear!r}")
        for name, value in (
            ("vehicle_speed_m_s", vehicle_speed_m_s),
            ("motor_torque_nm", motor_torque_nm),
            ("speed_difference_rad_s", speed_difference_rad_s),
        ):
            if not math.isfinite(float(value)):
                raise ParameterError(f"{name} must be finite, got {value!r}")
        if vehicle_speed_m_s < 0.0 or vehicle_speed_m_s > 70.0:
            raise ParameterError(
                f"vehicle_speed_m_s must be within [0, 70] m/s, got {vehicle_speed_m_s}"
            )
        if not 0.0 <= idle_dog_phase_fraction < 1.0:
            raise ParameterError(
                f"idle_dog_phase_fraction must be within [0, 1), got {idle_dog_phase_fraction}"
            )
        if abs(speed_difference_rad_s) > 200.0:
            raise ParameterError(
                f"speed_difference_rad_s must be within +-200 rad/s, got {speed_difference_rad_s}"
            )
        self.params = params
        self.synchronizer = synchronizer
        self._syn = m.SYNC_SPRING if synchronizer == "spring" else m.SYNC_CONE
        self._p = m.pack_params(params)
        self._h = params.sim.step_s
        self._method = (
            m.METHOD_SYMPLECTIC_EULER
            if params.sim.integrator == "symplectic_euler"
            else m.METHOD_RK4
        )
        self._u = np.zeros(m.NU)
        self._diag = np.zeros(m.ND)
        self._scratch = np.zeros((1, m.NREC))
        self.time_s = 0.0
        if initial_gear == 0:
            self.x = neutral_state(
                params, self._syn, target_gear, vehicle_speed_m_s, speed_difference_rad_s
            )
        else:
            self.x = in_gear_state(
                params,
                self._syn,
                initial_gear,
                vehicle_speed_m_s,
                motor_torque_nm,
                idle_dog_phase_fraction,
            )
        self._record_every = 0
        self._record: RecordBuffer | None = None
        if record_every_s is not None:
            if not record_every_s > 0.0:
                raise ParameterError("record_every_s must be > 0")
            self._record_every = max(1, round(record_every_s / self._h))
            self._record = RecordBuffer()
        # evaluate diagnostics of the initial state
        m.integrate(
            self.x,
            self._u,
            self._p,
            self._syn,
            0.0,
            self._h,
            0,
            self._method,
            0,
            self._scratch,
            self._diag,
        )

    @classmethod
    def in_gear(
        cls,
        params: PlantParams,
        synchronizer: str = "spring",
        gear: int = 1,
        vehicle_speed_m_s: float = 10.0,
        motor_torque_nm: float = 0.0,
        record_every_s: float | None = None,
    ) -> Plant:
        """Start with ``gear`` engaged at the quasi-steady state of ``motor_torque_nm``."""
        return cls(
            params,
            synchronizer,
            gear,
            vehicle_speed_m_s,
            motor_torque_nm=motor_torque_nm,
            record_every_s=record_every_s,
        )

    @classmethod
    def in_neutral(
        cls,
        params: PlantParams,
        synchronizer: str = "spring",
        target_gear: int = 2,
        vehicle_speed_m_s: float = 10.0,
        speed_difference_rad_s: float = 0.0,
        record_every_s: float | None = None,
    ) -> Plant:
        """Start in neutral, the ``target_gear`` dog gear ``speed_difference_rad_s`` faster than
        the output shaft (motor_speed / i_gn - output_shaft_speed)."""
        return cls(
            params,
            synchronizer,
            0,
            vehicle_speed_m_s,
            speed_difference_rad_s=speed_difference_rad_s,
            target_gear=target_gear,
            record_every_s=record_every_s,
        )

    # ------------------------------------------------------------------ stepping
    def step(self, inputs: PlantInputs, dt_s: float) -> PlantOutputs:
        """Advance exactly ``dt_s`` seconds (sub-stepped internally) and return the outputs."""
        self.apply_inputs(inputs)
        self.advance(dt_s)
        return self.outputs()

    def apply_inputs(self, inputs: PlantInputs) -> None:
        u = self._u
        u[m.U_FORCE] = _finite(inputs.shift_force_request_n)
        u[m.U_ENABLE] = 1.0 if inputs.shift_actuator_enable else 0.0
        mode = int(inputs.motor_mode) if inputs.motor_mode in (0, 1, 2) else 0
        u[m.U_MODE] = float(mode)
        u[m.U_TORQUE] = _finite(inputs.motor_torque_request_nm)
        u[m.U_SPEED] = _finite(inputs.motor_speed_request_rad_s)

    def advance(self, dt_s: float) -> None:
        """Integrate ``dt_s`` seconds with the current inputs (no output object built)."""
        if not (dt_s > 0.0 and math.isfinite(dt_s)):
            return
        n = max(1, round(dt_s / self._h))
        h = dt_s / n
        if self._record is not None:
            rows = -(-n // self._record_every)
            rec = np.empty((rows, m.NREC))
            written = m.integrate(
                self.x,
                self._u,
                self._p,
                self._syn,
                self.time_s,
                h,
                n,
                self._method,
                self._record_every,
                rec,
                self._diag,
            )
            rec[:, m.R_VV] *= self.params.vehicle.wheel_radius_m
            self._record.chunks.append(rec[:written])
        else:
            m.integrate(
                self.x,
                self._u,
                self._p,
                self._syn,
                self.time_s,
                h,
                n,
                self._method,
                0,
                self._scratch,
                self._diag,
            )
        self.time_s += dt_s

    def outputs(self) -> PlantOutputs:
        x, d = self.x, self._diag
        return PlantOutputs(
            time_s=self.time_s,
            sleeve_position_m=float(x[m.X_S]),
            sleeve_velocity_m_s=float(x[m.V_S]),
            shift_force_actual_n=float(x[m.F_ACT]),
            motor_speed_rad_s=float(x[m.W_M]),
            motor_torque_nm=float(x[m.T_EM]),
            output_shaft_speed_rad_s=float(x[m.W_S]),
            vehicle_speed_m_s=float(x[m.W_V] * self.params.vehicle.wheel_radius_m),
            vehicle_accel_m_s2=float(d[m.D_ACCEL]),
            engaged_gear=int(d[m.D_GEAR]),
            sync_stage=int(d[m.D_STAGE]),
            speed_difference_rad_s=float(d[m.D_DW]),
            spring_torque_nm=float(d[m.D_SPRING_T]),
            cone_torque_nm=float(d[m.D_CONE_T]),
            shift_work_j=float(x[m.W_SHIFT]),
            friction_work_j=float(x[m.W_FRIC]),
        )

    def records(self) -> np.ndarray:
        """All recorded rows so far (columns ``plant_sim.model.R_*``); empty if not recording."""
        return self._record.array() if self._record is not None else np.empty((0, m.NREC))

    def energy_j(self) -> tuple[float, float]:
        """(kinetic, potential) energy of the current state [J]; potential includes shaft and
        torque springs, contacts, limiter/lug stops, end stop and the neutral detent."""
        return m.kinetic_energy(self.x, self._p, self._syn), float(self._diag[m.D_EPOT])


# ====================================================================== initial states
def _resistance_torque(params: PlantParams, v_m_s: float) -> float:
    veh = params.vehicle
    f = veh.mass_kg * veh.gravity_m_s2 * (
        veh.rolling_resistance_coeff * math.cos(veh.grade_rad) * math.tanh(v_m_s / 0.1)
        + math.sin(veh.grade_rad)
    ) + 0.5 * veh.air_density_kg_m3 * veh.drag_coeff * veh.frontal_area_m2 * v_m_s * abs(v_m_s)
    return f * veh.wheel_radius_m


def _ratio(params: PlantParams, gear: int) -> float:
    return params.powertrain.gear1_ratio if gear == 1 else params.powertrain.gear2_ratio


def initial_phase_rad(params: PlantParams, speed_difference_rad_s: float) -> float:
    """Sleeve tooth angle relative to the gap centre at engagement start [rad].

    Placed upstream of the relative rotation (the rotation carries the tooth towards the gap),
    so that sweeps see the same geometric situation at every point.
    """
    pitch = 2.0 * math.pi / params.sleeve.teeth
    sign = 1.0 if speed_difference_rad_s >= 0.0 else -1.0
    return sign * params.sleeve.initial_phase_fraction * pitch / 2.0


def _output_side(
    params: PlantParams, x: np.ndarray, omega_v: float, alpha: float, t_sleeve: float
) -> None:
    """Fill output-side speeds and quasi-static twists for vehicle angular accel ``alpha``."""
    pt = params.powertrain
    r = params.vehicle.wheel_radius_m
    i0 = pt.final_drive_ratio
    jv = params.vehicle.mass_kg * r**2 + params.vehicle.tyre_inertia_kg_m2
    t_res = _resistance_torque(params, omega_v * r)
    omega_d = omega_v
    t2 = t_sleeve - pt.output_inertia_kg_m2 * i0 * alpha
    t3 = i0 * t2 - pt.final_drive_drag_nm_s_rad * omega_d - pt.final_drive_inertia_kg_m2 * alpha
    t4 = t3 - pt.wheel_inertia_kg_m2 * alpha
    del jv, t_res  # the balance J_v*alpha = t4 - t_res holds by construction of alpha
    x[m.W_V] = omega_v
    x[m.W_W] = omega_v
    x[m.W_D] = omega_d
    x[m.W_S] = i0 * omega_d
    x[m.TH_V] = 0.0
    x[m.TH_W] = t4 / pt.tyre_stiffness_nm_rad
    x[m.TH_D] = x[m.TH_W] + t3 / pt.half_shaft_stiffness_nm_rad
    x[m.TH_S] = i0 * x[m.TH_D] + t2 / pt.output_shaft_stiffness_nm_rad


def neutral_state(
    params: PlantParams,
    syn: int,
    target_gear: int,
    vehicle_speed_m_s: float,
    speed_difference_rad_s: float,
) -> np.ndarray:
    """Sleeve in neutral, motor idle, target dog gear ``speed_difference_rad_s`` faster than
    the output shaft; output side decelerating quasi-statically under the driving resistance."""
    pt = params.powertrain
    r = params.vehicle.wheel_radius_m
    i0 = pt.final_drive_ratio
    x = np.zeros(m.NX)
    omega_v = vehicle_speed_m_s / r
    jv = params.vehicle.mass_kg * r**2 + params.vehicle.tyre_inertia_kg_m2
    j_out = (
        jv + pt.wheel_inertia_kg_m2 + pt.final_drive_inertia_kg_m2 + pt.output_inertia_kg_m2 * i0**2
    )
    alpha = (
        -_resistance_torque(params, vehicle_speed_m_s) - pt.final_drive_drag_nm_s_rad * omega_v
    ) / j_out
    _output_side(params, x, omega_v, alpha, 0.0)
    i_n = _ratio(params, target_gear)
    omega_g = i_n * (x[m.W_S] + speed_difference_rad_s)
    x[m.W_G] = omega_g
    x[m.W_M] = omega_g
    jin = pt.em_inertia_kg_m2 + pt.input_inertia_kg_m2
    t1 = -pt.em_drag_nm_s_rad * omega_g * pt.input_inertia_kg_m2 / jin
    x[m.TH_G] = 0.0
    x[m.TH_M] = t1 / pt.input_shaft_stiffness_nm_rad
    phase = initial_phase_rad(params, speed_difference_rad_s)
    for gear in (1, 2):
        i_g = _ratio(params, gear)
        off_idx = m.OFF_D1 if gear == 1 else m.OFF_D2
        th_idx, w_idx = (m.TH_R1, m.W_R1) if gear == 1 else (m.TH_R2, m.W_R2)
        ph = phase if gear == target_gear else 0.0
        x[off_idx] = x[m.TH_S] - ph - x[m.TH_G] / i_g
        th_dog = x[m.TH_G] / i_g + x[off_idx]
        # spring type: theta_dog is the guide ring's rest angle; the dog slots sit doff behind
        if syn == m.SYNC_SPRING:
            x[th_idx] = th_dog  # guide ring at rest on its dog gear (gap over slot)
            x[w_idx] = omega_g / i_g
        else:
            # blocking ring dragged by the cone oil film to its index stop
            sign = 1.0 if (omega_g / i_g - x[m.W_S]) >= 0.0 else -1.0
            x[th_idx] = x[m.TH_S] + (
                sign * params.cone.index_angle_rad if gear == target_gear else 0.0
            )
            x[w_idx] = x[m.W_S]
    x[m.X_S] = 0.0
    return x


def in_gear_state(
    params: PlantParams,
    syn: int,
    gear: int,
    vehicle_speed_m_s: float,
    motor_torque_nm: float,
    idle_dog_phase_fraction: float = 0.0,
) -> np.ndarray:
    """Gear ``gear`` engaged, EM in torque mode at ``motor_torque_nm``, quasi-steady state.

    ``idle_dog_phase_fraction``: the idle gear's dog teeth (with its ring) stand that fraction
    of a tooth pitch behind the sleeve teeth (0: in line), so the tooth phase that the next
    engagement meets can be varied."""
    pt = params.powertrain
    sl = params.sleeve
    r = params.vehicle.wheel_radius_m
    i0 = pt.final_drive_ratio
    i_n = _ratio(params, gear)
    x = np.zeros(m.NX)
    omega_v = vehicle_speed_m_s / r
    omega_m = omega_v * i0 * i_n
    jr = (
        params.spring.ring_inertia_kg_m2 if syn == m.SYNC_SPRING else params.cone.ring_inertia_kg_m2
    )
    jv = params.vehicle.mass_kg * r**2 + params.vehicle.tyre_inertia_kg_m2
    j_tot = (
        jv
        + pt.wheel_inertia_kg_m2
        + pt.final_drive_inertia_kg_m2
        + i0**2
        * (pt.output_inertia_kg_m2 + jr + i_n**2 * (pt.em_inertia_kg_m2 + pt.input_inertia_kg_m2))
    )
    t_drive = (motor_torque_nm - pt.em_drag_nm_s_rad * omega_m) * i_n * i0
    alpha = (
        t_drive
        - pt.final_drive_drag_nm_s_rad * omega_v
        - _resistance_torque(params, vehicle_speed_m_s)
    ) / j_tot
    alpha_m = alpha * i0 * i_n
    t1 = motor_torque_nm - pt.em_drag_nm_s_rad * omega_m - pt.em_inertia_kg_m2 * alpha_m
    t_sleeve = i_n * (t1 - pt.input_inertia_kg_m2 * alpha_m) - jr * alpha * i0
    _output_side(params, x, omega_v, alpha, t_sleeve)
    x[m.W_G] = omega_m
    x[m.W_M] = omega_m
    x[m.TH_G] = 0.0
    x[m.TH_M] = t1 / pt.input_shaft_stiffness_nm_rad
    x[m.T_EM] = motor_torque_nm
    # dog flank penetration carrying the sleeve torque
    n = sl.contact_exponent
    k = sl.dog_contact_stiffness_n_m
    o_d = (abs(t_sleeve) / (sl.dog_contact_radius_m * k)) ** (1.0 / n)
    sgn = 1.0 if t_sleeve >= 0.0 else -1.0
    phi_sd = -sgn * (sl.dog_clearance_m + o_d) / sl.dog_contact_radius_m
    doff = params.spring.dog_offset_fraction * math.pi / sl.teeth if syn == m.SYNC_SPRING else 0.0
    for g in (1, 2):
        i_g = _ratio(params, g)
        off_idx = m.OFF_D1 if g == 1 else m.OFF_D2
        th_idx, w_idx = (m.TH_R1, m.W_R1) if g == 1 else (m.TH_R2, m.W_R2)
        ph = phi_sd + doff if g == gear else idle_dog_phase_fraction * 2.0 * math.pi / sl.teeth
        x[off_idx] = x[m.TH_S] - ph - x[m.TH_G] / i_g
        th_dog = x[m.TH_G] / i_g + x[off_idx]
        if syn == m.SYNC_SPRING:
            if g == gear:
                # guide ring held on the sleeve flank by the torque spring, wound by ~doff
                t_spring = params.spring.spring_stiffness_nm_rad * doff
                o_r = (t_spring / (sl.ring_contact_radius_m * sl.ring_contact_stiffness_n_m)) ** (
                    1.0 / n
                )
                x[th_idx] = x[m.TH_S] - (sl.ring_clearance_m + o_r) / sl.ring_contact_radius_m
                x[w_idx] = x[m.W_S]
            else:
                x[th_idx] = th_dog
                x[w_idx] = omega_m / i_g
        else:
            x[th_idx] = x[m.TH_S]
            x[w_idx] = x[m.W_S]
    x[m.X_S] = (1.0 if gear == 2 else -1.0) * sl.engaged_position_m
    return x
