"""Pure plant dynamics: state layout, f(t, x, u, p) and the fixed-step integrators (numba).

Everything here is a function of arrays so that the same code runs compiled (numba, the real-time
and sweep path) and from Python (the scipy ``solve_ivp`` reference path calls :func:`derivs`).
Sign conventions: rotation positive forwards; sleeve position x positive towards gear 2; shift
force positive pushes towards gear 2. See docs/model.md for the equations.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numba import njit

from plant_sim.params import PlantParams

# ---------------------------------------------------------------- state vector x (SI units)
TH_M, W_M = 0, 1  # EM rotor angle [rad], speed [rad/s]
TH_G, W_G = 2, 3  # input shaft with its gears (J'_g)
TH_S, W_S = 4, 5  # sleeve + hub + output shaft (J_s)
TH_D, W_D = 6, 7  # final drive / differential (J_d), half-shaft speed
TH_W, W_W = 8, 9  # wheel hubs (J_w)
TH_V, W_V = 10, 11  # vehicle equivalent (J_v = m r^2 + tyres); v = W_V * r
TH_R1, W_R1 = 12, 13  # guide ring (spring) or blocking ring (cone) of gear 1
TH_R2, W_R2 = 14, 15  # same, gear 2
X_S, V_S = 16, 17  # sleeve axial position [m] and velocity [m/s]
F_ACT = 18  # shift actuator force [N] (first-order lag state)
T_EM = 19  # EM air-gap torque [N*m] (first-order lag state)
I_SPD = 20  # integral of the inverter speed-PI error [rad]
W_SHIFT = 21  # shift-motor work  integral F*v dt [J]
W_FRIC = 22  # all synchronizer friction work (chamfers, flanks, cone) [J]
W_CONE = 23  # cone friction work alone [J]
OFF_D1, OFF_D2 = 24, 25  # constant dog-gear phase offsets: theta_dn = theta_g/i_gn + off_n
NX = 26
POSITION_INDICES = (TH_M, TH_G, TH_S, TH_D, TH_W, TH_V, TH_R1, TH_R2, X_S)

# ---------------------------------------------------------------- inputs u
U_FORCE, U_ENABLE, U_MODE, U_TORQUE, U_SPEED = 0, 1, 2, 3, 4
NU = 5

# ---------------------------------------------------------------- diagnostics of one evaluation
D_ACCEL, D_STAGE, D_GEAR, D_SPRING_T, D_CONE_T, D_EPOT, D_DW, D_RING_FN, D_DOG_FN = range(9)
ND = 9

# ---------------------------------------------------------------- recorded trace columns
(
    R_T,
    R_X,
    R_V,
    R_F,
    R_WM,
    R_TM,
    R_WS,
    R_VV,
    R_ACC,
    R_STAGE,
    R_GEAR,
    R_TSP,
    R_TCONE,
    R_WSH,
    R_WFR,
    R_WCN,
    R_DW,
    R_EPOT,
) = range(18)
NREC = 18

SYNC_SPRING, SYNC_CONE = 0, 1
METHOD_SYMPLECTIC_EULER, METHOD_RK4 = 0, 1

# ---------------------------------------------------------------- packed parameter vector p
_next_index = itertools.count().__next__
# one index per parameter, in the order of the vector; NP is its length
P_JM = _next_index()
P_JG = _next_index()
P_JS = _next_index()
P_JD = _next_index()
P_JW = _next_index()
P_JV = _next_index()
P_I1 = _next_index()
P_I2 = _next_index()
P_I0 = _next_index()
P_K1 = _next_index()
P_C1 = _next_index()
P_K2 = _next_index()
P_C2 = _next_index()
P_K3 = _next_index()
P_C3 = _next_index()
P_K4 = _next_index()
P_C4 = _next_index()
P_CG = _next_index()
P_CD = _next_index()
P_MASS = _next_index()
P_R = _next_index()
P_F = _next_index()
P_CDA = _next_index()
P_RHO = _next_index()
P_GRADE = _next_index()
P_G = _next_index()
P_MS = _next_index()
P_CS = _next_index()
P_DETF = _next_index()
P_DETW = _next_index()
P_UR0 = _next_index()
P_UD0 = _next_index()
P_USTOP = _next_index()
P_UDET = _next_index()
P_BAND = _next_index()
P_KEND = _next_index()
P_CEND = _next_index()
P_N = _next_index()
P_EXP = _next_index()
P_BETA = _next_index()
P_HCH = _next_index()
P_HCHD = _next_index()
P_RR = _next_index()
P_RD = _next_index()
P_CR = _next_index()
P_CDCL = _next_index()
P_KSG = _next_index()
P_CSG = _next_index()
P_KSD = _next_index()
P_CSD = _next_index()
P_DRAMP = _next_index()
P_MUR = _next_index()
P_MUD = _next_index()
P_MUFL = _next_index()
P_VEPS = _next_index()
P_JRSP = _next_index()
P_KSP = _next_index()
P_CSP = _next_index()
P_LIM = _next_index()
P_KLIM = _next_index()
P_CLIM = _next_index()
P_DOFF = _next_index()
P_JRCONE = _next_index()
P_IDX = _next_index()
P_KLUG = _next_index()
P_CLUG = _next_index()
P_MUC = _next_index()
P_RC = _next_index()
P_ALPHA = _next_index()
P_FPS = _next_index()
P_UPS = _next_index()
P_WEPS = _next_index()
P_FMAX = _next_index()
P_TAUACT = _next_index()
P_TMAX = _next_index()
P_PMAX = _next_index()
P_TAUINV = _next_index()
P_KP = _next_index()
P_KI = _next_index()
P_PRE = _next_index()
P_BETAD = _next_index()
NP = _next_index()


def pack_params(params: PlantParams) -> np.ndarray:
    """Flatten :class:`PlantParams` into the float vector the compiled kernel reads."""
    pt, veh, sl, sp, cn = (
        params.powertrain,
        params.vehicle,
        params.sleeve,
        params.spring,
        params.cone,
    )
    act, inv = params.actuator, params.inverter
    jv = veh.mass_kg * veh.wheel_radius_m**2 + veh.tyre_inertia_kg_m2
    p = np.full(NP, np.nan)
    p[P_JM] = pt.em_inertia_kg_m2
    p[P_JG] = pt.input_inertia_kg_m2
    p[P_JS] = pt.output_inertia_kg_m2
    p[P_JD] = pt.final_drive_inertia_kg_m2
    p[P_JW] = pt.wheel_inertia_kg_m2
    p[P_JV] = jv
    p[P_I1] = pt.gear1_ratio
    p[P_I2] = pt.gear2_ratio
    p[P_I0] = pt.final_drive_ratio
    p[P_K1] = pt.input_shaft_stiffness_nm_rad
    p[P_C1] = pt.input_shaft_damping_nm_s_rad
    p[P_K2] = pt.output_shaft_stiffness_nm_rad
    p[P_C2] = pt.output_shaft_damping_nm_s_rad
    p[P_K3] = pt.half_shaft_stiffness_nm_rad
    p[P_C3] = pt.half_shaft_damping_nm_s_rad
    p[P_K4] = pt.tyre_stiffness_nm_rad
    p[P_C4] = pt.tyre_damping_nm_s_rad
    p[P_CG] = pt.em_drag_nm_s_rad
    p[P_CD] = pt.final_drive_drag_nm_s_rad
    p[P_MASS] = veh.mass_kg
    p[P_R] = veh.wheel_radius_m
    p[P_F] = veh.rolling_resistance_coeff
    p[P_CDA] = veh.drag_coeff * veh.frontal_area_m2
    p[P_RHO] = veh.air_density_kg_m3
    p[P_GRADE] = veh.grade_rad
    p[P_G] = veh.gravity_m_s2
    p[P_MS] = sl.mass_kg
    p[P_CS] = sl.axial_damping_n_s_m
    p[P_DETF] = sl.detent_peak_force_n
    p[P_DETW] = sl.detent_width_m
    p[P_UR0] = sl.ring_entry_m
    p[P_UD0] = sl.dog_entry_m
    p[P_USTOP] = sl.engaged_position_m
    p[P_UDET] = sl.engaged_detect_m
    p[P_BAND] = sl.neutral_band_m
    p[P_KEND] = sl.end_stop_stiffness_n_m
    p[P_CEND] = sl.end_stop_damping_n_s_m
    p[P_N] = float(sl.teeth)
    p[P_EXP] = sl.contact_exponent
    p[P_BETA] = sl.chamfer_half_angle_rad
    p[P_HCH] = sl.chamfer_depth_m
    p[P_HCHD] = sl.dog_chamfer_depth_m
    p[P_RR] = sl.ring_contact_radius_m
    p[P_RD] = sl.dog_contact_radius_m
    p[P_CR] = sl.ring_clearance_m
    p[P_CDCL] = sl.dog_clearance_m
    p[P_KSG] = sl.ring_contact_stiffness_n_m
    p[P_CSG] = sl.ring_contact_damping_n_s_m
    p[P_KSD] = sl.dog_contact_stiffness_n_m
    p[P_CSD] = sl.dog_contact_damping_n_s_m
    p[P_DRAMP] = sl.damping_ramp_m
    p[P_MUR] = sl.ring_chamfer_friction
    p[P_MUD] = sl.dog_chamfer_friction
    p[P_MUFL] = sl.flank_friction
    p[P_VEPS] = sl.friction_speed_m_s
    p[P_JRSP] = sp.ring_inertia_kg_m2
    p[P_KSP] = sp.spring_stiffness_nm_rad
    p[P_CSP] = sp.spring_damping_nm_s_rad
    p[P_LIM] = sp.limiter_angle_rad
    p[P_KLIM] = sp.limiter_stiffness_nm_rad
    p[P_CLIM] = sp.limiter_damping_nm_s_rad
    p[P_DOFF] = sp.dog_offset_fraction * math.pi / sl.teeth
    p[P_JRCONE] = cn.ring_inertia_kg_m2
    p[P_IDX] = cn.index_angle_rad
    p[P_KLUG] = cn.lug_stiffness_nm_rad
    p[P_CLUG] = cn.lug_damping_nm_s_rad
    p[P_MUC] = cn.cone_friction_coeff
    p[P_RC] = cn.cone_radius_m
    p[P_ALPHA] = cn.cone_half_angle_rad
    p[P_FPS] = cn.presync_force_n
    p[P_UPS] = cn.presync_start_m
    p[P_WEPS] = cn.friction_speed_rad_s
    p[P_FMAX] = act.force_limit_n
    p[P_TAUACT] = act.time_constant_s
    p[P_TMAX] = inv.torque_limit_nm
    p[P_PMAX] = inv.power_limit_w
    p[P_TAUINV] = inv.time_constant_s
    p[P_KP] = inv.speed_kp_nm_s_rad
    p[P_KI] = inv.speed_ki_nm_rad
    p[P_PRE] = sp.preload_torque_nm
    p[P_BETAD] = sl.dog_chamfer_half_angle_rad
    unset = np.flatnonzero(np.isnan(p))
    if unset.size:
        raise ValueError(f"parameter vector: indices {unset.tolist()} not set (or NaN)")
    return p


# ================================================================ compiled kernel
@njit(cache=True, inline="always")
def _wrap(angle: float, period: float) -> float:
    """Angle wrapped into [-period/2, period/2)."""
    return angle - period * math.floor(angle / period + 0.5)


@njit(cache=True, inline="always")
def _pen_force(delta: float, delta_dot: float, k: float, c: float, n: float, ramp: float) -> float:
    """Nonlinear penalty contact F = k*delta^n + c*delta_dot (damping faded in over ``ramp``)."""
    fade = delta / ramp
    if fade > 1.0:
        fade = 1.0
    f = k * delta**n + c * delta_dot * fade
    return f if f > 0.0 else 0.0


@njit(cache=True)
def _tooth_contact(
    z, zdot, phi, phidot, radius, clear, pitch, k, c, n, ramp, beta, hch, mu_ch, mu_fl, v_eps
):
    """Contact of the sleeve teeth with one toothed part (guide/blocking ring or dog gear).

    z: axial depth of the sleeve past the part's gap entry [m] (< 0: in front of it);
    phi: sleeve angle minus the part's gap-centre angle [rad]. Returns
    (axial force on sleeve (+ = further in) N, circumferential force on sleeve N,
     friction power W, potential energy J, normal force N, 1.0 if chamfer contact).
    """
    s = radius * _wrap(phi, pitch)
    sdot = radius * phidot
    sig = 1.0 if s >= 0.0 else -1.0
    overlap = abs(s) - clear
    if overlap <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    # chamfer on chamfer: parallel faces at half angle beta from the axis; beyond the chamfer
    # width the flat tooth tops meet (no circumferential component). Just past the gap entry
    # (z > 0) the sleeve corner is still nearer the chamfer face than the flank face: the
    # penetration is the smaller of the two distances, which keeps the contact potential
    # continuous across z = 0.
    sb = math.sin(beta)
    cb = math.cos(beta)
    o_max = hch * math.tan(beta)  # hch: combined roof depth of sleeve and part
    on_top = overlap > o_max
    o_ch = o_max if on_top else overlap
    delta = z * sb + o_ch * cb
    if z <= 0.0 or delta < overlap:
        if delta <= 0.0:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        if on_top:
            fn = _pen_force(delta, zdot * sb, k, c, n, ramp)
            ff = mu_ch * fn * math.tanh(sig * sdot / v_eps)  # sliding across the top
            return (
                -fn * sb,
                -sig * ff,
                ff * sig * sdot,
                k * delta ** (n + 1.0) / (n + 1.0),
                fn,
                1.0,
            )
        ddot = zdot * sb + sig * sdot * cb
        fn = _pen_force(delta, ddot, k, c, n, ramp)
        v_t = zdot * cb - sig * sdot * sb  # sliding speed along the face
        ff = mu_ch * fn * math.tanh(v_t / v_eps)
        return (
            -fn * sb - ff * cb,
            -sig * fn * cb + sig * ff * sb,
            ff * v_t,
            k * delta ** (n + 1.0) / (n + 1.0),
            fn,
            1.0,
        )
    # flank on flank inside the gap: circumferential collision, axial flank friction
    fn = _pen_force(overlap, sig * sdot, k, c, n, ramp)
    ff = mu_fl * fn * math.tanh(zdot / v_eps)
    return -ff, -sig * fn, ff * zdot, k * overlap ** (n + 1.0) / (n + 1.0), fn, 0.0


@njit(cache=True)
def derivs(x, u, p, syn, dx, diag):
    """dx = f(x, u, p) for synchronizer type ``syn`` (0 spring, 1 cone); fills ``diag``."""
    pitch = 2.0 * math.pi / p[P_N]
    n_exp = p[P_EXP]
    i1 = p[P_I1]
    i2 = p[P_I2]
    i0 = p[P_I0]
    epot = 0.0

    # ---- EM inverter: torque limit from peak torque and peak power
    wm = x[W_M]
    aw = abs(wm)
    t_lim = p[P_TMAX]
    if aw * t_lim > p[P_PMAX]:
        t_lim = p[P_PMAX] / aw
    mode = int(u[U_MODE] + 0.5)
    d_int = 0.0
    if mode == 1:
        t_tgt = u[U_TORQUE]
    elif mode == 2:
        err = u[U_SPEED] - wm
        t_raw = p[P_KP] * err + p[P_KI] * x[I_SPD]
        t_tgt = t_raw
        # conditional integration (anti-windup): freeze while saturated outward
        if not ((t_raw > t_lim and err > 0.0) or (t_raw < -t_lim and err < 0.0)):
            d_int = err
    else:
        t_tgt = 0.0
        d_int = -x[I_SPD] / 0.01
    if t_tgt > t_lim:
        t_tgt = t_lim
    elif t_tgt < -t_lim:
        t_tgt = -t_lim
    if mode != 2 and mode != 0:
        d_int = -x[I_SPD] / 0.01
    tm = x[T_EM]
    dx[T_EM] = (t_tgt - tm) / p[P_TAUINV]
    dx[I_SPD] = d_int

    # ---- shift actuator: force request with enable -> lagged, limited force
    f_tgt = 0.0
    if u[U_ENABLE] > 0.5:
        f_tgt = u[U_FORCE]
        if f_tgt > p[P_FMAX]:
            f_tgt = p[P_FMAX]
        elif f_tgt < -p[P_FMAX]:
            f_tgt = -p[P_FMAX]
    f_act = x[F_ACT]
    dx[F_ACT] = (f_tgt - f_act) / p[P_TAUACT]

    # ---- shafts, tyre, driving resistance (eqs. 1-4)
    tw1 = x[TH_M] - x[TH_G]
    tw2 = x[TH_S] - i0 * x[TH_D]
    tw3 = x[TH_D] - x[TH_W]
    tw4 = x[TH_W] - x[TH_V]
    t1 = p[P_K1] * tw1 + p[P_C1] * (wm - x[W_G])
    t2 = p[P_K2] * tw2 + p[P_C2] * (x[W_S] - i0 * x[W_D])
    t3 = p[P_K3] * tw3 + p[P_C3] * (x[W_D] - x[W_W])
    t4 = p[P_K4] * tw4 + p[P_C4] * (x[W_W] - x[W_V])
    epot += 0.5 * (
        p[P_K1] * tw1 * tw1 + p[P_K2] * tw2 * tw2 + p[P_K3] * tw3 * tw3 + p[P_K4] * tw4 * tw4
    )
    r = p[P_R]
    v_veh = x[W_V] * r
    f_res = p[P_MASS] * p[P_G] * (
        p[P_F] * math.cos(p[P_GRADE]) * math.tanh(v_veh / 0.1) + math.sin(p[P_GRADE])
    ) + 0.5 * p[P_RHO] * p[P_CDA] * v_veh * abs(v_veh)
    t_res = f_res * r

    # ---- synchronizer
    xs = x[X_S]
    vs = x[V_S]
    sig_side = 1.0 if xs >= 0.0 else -1.0
    target = 2 if xs >= 0.0 else 1
    u_ax = sig_side * xs
    u_dot = sig_side * vs
    th_d1 = x[TH_G] / i1 + x[OFF_D1]
    th_d2 = x[TH_G] / i2 + x[OFF_D2]
    w_d1 = x[W_G] / i1
    w_d2 = x[W_G] / i2
    th_s = x[TH_S]
    w_s = x[W_S]

    t_ring1 = 0.0
    t_ring2 = 0.0
    t_dog1 = 0.0
    t_dog2 = 0.0
    t_sleeve = 0.0
    p_fric = 0.0
    p_cone = 0.0
    t_spring_target = 0.0
    t_cone_target = 0.0

    if syn == 0:
        # torque springs + limiting mechanism between each guide ring and its dog gear
        for gear in range(1, 3):
            if gear == 1:
                psi = x[TH_R1] - th_d1
                psid = x[W_R1] - w_d1
            else:
                psi = x[TH_R2] - th_d2
                psid = x[W_R2] - w_d2
            t_sp = p[P_KSP] * psi + p[P_CSP] * psid
            epot += 0.5 * p[P_KSP] * psi * psi
            t_pre = p[P_PRE]
            if t_pre > 0.0:
                # preloaded spring sets: the ring rests on its stops (stiffness k_lim) until the
                # torque exceeds the preload, then the spring moves with preload + k_sp * psi
                psi_s = t_pre / p[P_KLIM]
                if abs(psi) < psi_s:
                    t_sp += p[P_KLIM] * psi
                    epot += 0.5 * p[P_KLIM] * psi * psi
                else:
                    t_sp += t_pre if psi > 0.0 else -t_pre
                    epot += t_pre * (abs(psi) - 0.5 * psi_s)
            over = abs(psi) - p[P_LIM]
            if over > 0.0:
                sg = 1.0 if psi > 0.0 else -1.0
                t_l = sg * p[P_KLIM] * over + p[P_CLIM] * psid
                if t_l * sg < 0.0:
                    t_l = 0.0
                t_sp += t_l
                epot += 0.5 * p[P_KLIM] * over * over
            if gear == 1:
                t_ring1 -= t_sp
                t_dog1 += t_sp
            else:
                t_ring2 -= t_sp
                t_dog2 += t_sp
            if gear == target:
                t_spring_target = t_sp
    else:
        # blocking-ring lugs in the hub slots: free within +-index angle
        for gear in range(1, 3):
            eta = (x[TH_R1] if gear == 1 else x[TH_R2]) - th_s
            etad = (x[W_R1] if gear == 1 else x[W_R2]) - w_s
            over = abs(eta) - p[P_IDX]
            if over > 0.0:
                sg = 1.0 if eta > 0.0 else -1.0
                t_l = sg * p[P_KLUG] * over + p[P_CLUG] * etad
                if t_l * sg < 0.0:
                    t_l = 0.0
                epot += 0.5 * p[P_KLUG] * over * over
                if gear == 1:
                    t_ring1 -= t_l
                else:
                    t_ring2 -= t_l
                t_sleeve += t_l

    # tooth contacts on the target side only (the sleeve cannot touch both sides at once)
    if target == 1:
        th_r = x[TH_R1]
        w_r = x[W_R1]
        th_dg = th_d1
        w_dg = w_d1
    else:
        th_r = x[TH_R2]
        w_r = x[W_R2]
        th_dg = th_d2
        w_dg = w_d2
    cring = _tooth_contact(
        u_ax - p[P_UR0],
        u_dot,
        th_s - th_r,
        w_s - w_r,
        p[P_RR],
        p[P_CR],
        pitch,
        p[P_KSG],
        p[P_CSG],
        n_exp,
        p[P_DRAMP],
        p[P_BETA],
        p[P_HCH],
        p[P_MUR],
        p[P_MUFL],
        p[P_VEPS],
    )
    # spring type: dog slots sit ``doff`` behind the guide-ring gaps at rest
    doff = p[P_DOFF] if syn == 0 else 0.0
    cdog = _tooth_contact(
        u_ax - p[P_UD0],
        u_dot,
        th_s - th_dg - doff,
        w_s - w_dg,
        p[P_RD],
        p[P_CDCL],
        pitch,
        p[P_KSD],
        p[P_CSD],
        n_exp,
        p[P_DRAMP],
        p[P_BETAD],
        p[P_HCHD],
        p[P_MUD],
        p[P_MUFL],
        p[P_VEPS],
    )
    f_axial_u = cring[0] + cdog[0]
    t_on_sleeve_ring = p[P_RR] * cring[1]
    t_on_sleeve_dog = p[P_RD] * cdog[1]
    t_sleeve += t_on_sleeve_ring + t_on_sleeve_dog
    t_ring_c = -t_on_sleeve_ring
    t_dog_c = -t_on_sleeve_dog
    p_fric += cring[2] + cdog[2]
    epot += cring[3] + cdog[3]

    if syn == 1:
        # cone clutch between blocking ring and gear: normal force from the sleeve chamfers
        # (the ring's reaction) plus the presynchronizer struts
        f_cone = -cring[0] if cring[5] > 0.5 else 0.0
        if f_cone < 0.0:
            f_cone = 0.0
        if u_ax >= p[P_UPS] and u_ax < p[P_UR0]:
            f_cone += p[P_FPS]
            f_axial_u -= p[P_FPS]  # the sleeve pushes the struts
        slip = w_dg - w_r
        t_cone = p[P_MUC] * f_cone * p[P_RC] / math.sin(p[P_ALPHA]) * math.tanh(slip / p[P_WEPS])
        t_ring_c += t_cone
        t_dog_c -= t_cone
        p_cone = t_cone * slip
        p_fric += p_cone
        t_cone_target = t_cone
    if target == 1:
        t_ring1 += t_ring_c
        t_dog1 += t_dog_c
    else:
        t_ring2 += t_ring_c
        t_dog2 += t_dog_c

    # axial end stop in the dog-gear slots
    over = u_ax - p[P_USTOP]
    if over > 0.0:
        f_axial_u -= _pen_force(over, u_dot, p[P_KEND], p[P_CEND], n_exp, p[P_DRAMP])
        epot += p[P_KEND] * over ** (n_exp + 1.0) / (n_exp + 1.0)
    # neutral detent (F_r1): conservative sine profile
    f_det = 0.0
    w_det = p[P_DETW]
    if abs(xs) < w_det:
        f_det = -p[P_DETF] * math.sin(math.pi * xs / w_det)
        epot += p[P_DETF] * w_det / math.pi * (1.0 - math.cos(math.pi * xs / w_det))
    else:
        epot += 2.0 * p[P_DETF] * w_det / math.pi

    # ---- equations of motion
    dx[TH_M] = wm
    dx[W_M] = (tm - t1 - p[P_CG] * wm) / p[P_JM]
    dx[TH_G] = x[W_G]
    dx[W_G] = (t1 + t_dog1 / i1 + t_dog2 / i2) / p[P_JG]
    dx[TH_S] = w_s
    dx[W_S] = (-t2 + t_sleeve) / p[P_JS]
    dx[TH_D] = x[W_D]
    dx[W_D] = (i0 * t2 - t3 - p[P_CD] * x[W_D]) / p[P_JD]
    dx[TH_W] = x[W_W]
    dx[W_W] = (t3 - t4) / p[P_JW]
    dx[TH_V] = x[W_V]
    dx[W_V] = (t4 - t_res) / p[P_JV]
    jr = p[P_JRSP] if syn == 0 else p[P_JRCONE]
    dx[TH_R1] = x[W_R1]
    dx[W_R1] = t_ring1 / jr
    dx[TH_R2] = x[W_R2]
    dx[W_R2] = t_ring2 / jr
    dx[X_S] = vs
    dx[V_S] = (f_act - p[P_CS] * vs + f_det + sig_side * f_axial_u) / p[P_MS]
    dx[W_SHIFT] = f_act * vs
    dx[W_FRIC] = p_fric
    dx[W_CONE] = p_cone
    dx[OFF_D1] = 0.0
    dx[OFF_D2] = 0.0

    # ---- diagnostics: stage of the engagement from the geometry
    stage = 0
    if abs(xs) >= p[P_BAND]:
        if u_ax >= p[P_UDET]:
            stage = 6
        elif u_ax >= p[P_UD0]:
            stage = 5
        elif cdog[5] > 0.5 and u_ax >= p[P_UR0]:
            stage = 4
        elif u_ax >= p[P_UR0]:
            stage = 3
        elif cring[5] > 0.5:
            stage = 2
        else:
            stage = 1
    diag[D_ACCEL] = dx[W_V] * r
    diag[D_STAGE] = stage
    diag[D_GEAR] = target if u_ax >= p[P_UDET] else 0
    diag[D_SPRING_T] = t_spring_target
    diag[D_CONE_T] = t_cone_target
    diag[D_EPOT] = epot
    diag[D_DW] = w_dg - w_s
    diag[D_RING_FN] = cring[4]
    diag[D_DOG_FN] = cdog[4]


@njit(cache=True)
def _record(rec, row, t, x, diag):
    rec[row, R_T] = t
    rec[row, R_X] = x[X_S]
    rec[row, R_V] = x[V_S]
    rec[row, R_F] = x[F_ACT]
    rec[row, R_WM] = x[W_M]
    rec[row, R_TM] = x[T_EM]
    rec[row, R_WS] = x[W_S]
    rec[row, R_VV] = x[W_V]  # [rad/s]; times wheel radius outside
    rec[row, R_ACC] = diag[D_ACCEL]
    rec[row, R_STAGE] = diag[D_STAGE]
    rec[row, R_GEAR] = diag[D_GEAR]
    rec[row, R_TSP] = diag[D_SPRING_T]
    rec[row, R_TCONE] = diag[D_CONE_T]
    rec[row, R_WSH] = x[W_SHIFT]
    rec[row, R_WFR] = x[W_FRIC]
    rec[row, R_WCN] = x[W_CONE]
    rec[row, R_DW] = diag[D_DW]
    rec[row, R_EPOT] = diag[D_EPOT]


@njit(cache=True)
def integrate(x, u, p, syn, t0, h, n_steps, method, rec_every, rec, diag):
    """Advance ``x`` in place by ``n_steps`` fixed steps of ``h`` seconds with inputs ``u``.

    method 0: semi-implicit (symplectic) Euler: velocities and first-order states first, then
    positions with the new velocities. method 1: classical RK4. If ``rec_every`` > 0, the
    state before every ``rec_every``-th step is written to ``rec`` (rows of NREC columns).
    ``diag`` holds the diagnostics of the last evaluation. Returns the number of rows written.
    """
    dx = np.empty(NX)
    rows = 0
    if method == 0:
        for i in range(n_steps):
            derivs(x, u, p, syn, dx, diag)
            if rec_every > 0 and i % rec_every == 0 and rows < rec.shape[0]:
                _record(rec, rows, t0 + i * h, x, diag)
                rows += 1
            for j in range(NX):
                if j < 18 and j % 2 == 0:
                    continue
                x[j] += h * dx[j]
            for j in range(0, 18, 2):
                x[j] += h * x[j + 1]
    else:
        k1 = np.empty(NX)
        k2 = np.empty(NX)
        k3 = np.empty(NX)
        xt = np.empty(NX)
        for i in range(n_steps):
            derivs(x, u, p, syn, k1, diag)
            if rec_every > 0 and i % rec_every == 0 and rows < rec.shape[0]:
                _record(rec, rows, t0 + i * h, x, diag)
                rows += 1
            for j in range(NX):
                xt[j] = x[j] + 0.5 * h * k1[j]
            derivs(xt, u, p, syn, k2, diag)
            for j in range(NX):
                xt[j] = x[j] + 0.5 * h * k2[j]
            derivs(xt, u, p, syn, k3, diag)
            for j in range(NX):
                xt[j] = x[j] + h * k3[j]
            derivs(xt, u, p, syn, dx, diag)
            for j in range(NX):
                x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + dx[j])
    derivs(x, u, p, syn, dx, diag)  # diagnostics of the final state
    return rows


def kinetic_energy(x: np.ndarray, p: np.ndarray, syn: int) -> float:
    """Kinetic energy of all bodies [J] (rotors, rings, sleeve axial)."""
    jr = p[P_JRSP] if syn == SYNC_SPRING else p[P_JRCONE]
    return 0.5 * (
        p[P_JM] * x[W_M] ** 2
        + p[P_JG] * x[W_G] ** 2
        + p[P_JS] * x[W_S] ** 2
        + p[P_JD] * x[W_D] ** 2
        + p[P_JW] * x[W_W] ** 2
        + p[P_JV] * x[W_V] ** 2
        + jr * (x[W_R1] ** 2 + x[W_R2] ** 2)
        + p[P_MS] * x[V_S] ** 2
    )
