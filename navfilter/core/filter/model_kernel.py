"""The filter's process model f(x) and A = df/dx as one compiled (numba) kernel.

``ProcessModel.derivative`` calls :func:`filter_derivative`, ``ProcessModel.step_mean`` :func:`rk2_step`
(two evaluations), in place of ~300 Python float operations and five function layers per evaluation. The
ship part is the adapted Inoue model of ``navfilter.core.ship.inoue`` (``derivative_terms`` and
``jacobians``), the anemometer's wind load that of ``wind_input.wind_load`` (``disturbances.wind``,
Blendermann): both stay the references (the simulator runs them), which this kernel follows expression by
expression, and tests/test_kernels.py compares with them; the filter's own states (current, GPS bias,
gyrocompass loop, forces, wave yaw) are assembled as in ``ProcessModel``.
Compiled like ``kernels`` (``kernels.compiled``: cached, no fastmath, no parallel: deterministic IEEE arithmetic).

The ship's coefficients travel as one float array (:func:`ship_vector`, layout ``SHIP_FIELDS``), its windage
as another (:func:`wind_vector`), the filter's constants as a third (``CONST_FIELDS``, ProcessModel builds it).
"""

from __future__ import annotations

import math

import numpy as np

from navfilter.core.disturbances.wind import AIR_DENSITY_KG_M3, BLENDERMANN_COEFFICIENTS
from navfilter.core.ship.params import ShipParams

from .kernels import compiled
from .state import S

SHIP_FIELDS = tuple(("hull", name) for name in (
    "c_u1", "c_u2", "c_u3", "c_u4", "c_v1", "c_v2", "c_v3", "c_v4", "c_v5",
    "c_r1", "c_r2", "c_r3", "c_r4", "c_r5", "c_r6", "c_r7", "c_r8",
    "surge_mass_kg", "sway_mass_kg", "yaw_inertia_kg_m2", "speed_floor_mps", "water_density_kg_m3")) + tuple(
    ("propulsion", name) for name in (
        "model", "c_u5", "c_u6", "c_u7", "wake_fraction", "thrust_deduction", "count", "diameter_m")) + tuple(
    ("rudder", name) for name in (
        "slipstream_factor", "propeller_coverage", "wake_ratio", "flow_straightening", "lever_m", "c_u8", "c_v6",
        "c_r9"))
"""(part of ShipParams, field) of each entry of :func:`ship_vector`; propulsion.model is 1.0 for model I."""
CONST_FIELDS = ("gyro_c", "loop_00", "loop_01", "loop_10", "loop_11", "loop_drive", "inv_tau_c", "inv_tau_f",
                "gps_inv_tau", "wave_stiffness", "wave_damping")
"""gyro_c = R_e Omega cos(lat) (gyrocompass.steady_speed_error_rad); the loop matrix; the Gauss-Markov rates;
the wave-yaw shaping filter's gains (r_w' = stiffness psi_w - damping r_w)."""


WIND_FIELDS = ("cd_t", "cd_l_af_bow", "cd_l_af_stern", "delta", "frontal_area_m2", "lateral_area_m2", "length_oa_m",
               "lateral_centre_x_m", "rho_air")
"""Entries of :func:`wind_vector`: the ship type's Blendermann coefficients, its windage and the air density."""


def wind_vector(ship: ShipParams) -> np.ndarray:
    """The windage of disturbances.wind.wind_load_body in WIND_FIELDS order, read only."""
    w = ship.windage
    vector = np.array([*BLENDERMANN_COEFFICIENTS[w.vessel_type], w.frontal_area_m2, w.lateral_area_m2,
                       w.length_oa_m, w.lateral_centre_x_m, AIR_DENSITY_KG_M3], dtype=float)
    vector.flags.writeable = False
    return vector


def ship_vector(ship: ShipParams) -> np.ndarray:
    """The ship's coefficients in SHIP_FIELDS order, read only."""
    values = []
    for part, name in SHIP_FIELDS:
        value = getattr(getattr(ship, part), name)
        values.append((1.0 if value == "I" else 0.0) if name == "model" else float(value))
    vector = np.array(values)
    vector.flags.writeable = False
    return vector


(_CU1, _CU2, _CU3, _CU4, _CV1, _CV2, _CV3, _CV4, _CV5, _CR1, _CR2, _CR3, _CR4, _CR5, _CR6, _CR7, _CR8,
 _MX, _MY, _IZ, _FLOOR, _RHO, _MODEL_ONE, _CU5, _CU6, _CU7, _WAKE, _THRUST_DED, _COUNT, _DIAM,
 _SLIP, _COVER, _WAKE_RATIO, _STRAIGHT, _LEVER, _CU8, _CV6, _CR9) = range(len(SHIP_FIELDS))
_GYRO_C, _L00, _L01, _L10, _L11, _DRIVE, _INV_TAU_C, _INV_TAU_F, _GPS_INV_TAU, _STIFF, _DAMP = range(len(CONST_FIELDS))

# state indices (state.S; plain literals: a compiled function cannot read a class's attributes)
_N, _E, _PSI, _U, _V, _R, _CN, _CE, _BN, _BE = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
_LOOP, _LOOP_RATE, _RUDDER_OFFSET, _FU, _FV, _FR, _WY, _WYR = 11, 12, 16, 17, 18, 19, 20, 21
assert (_N, _E, _PSI, _U, _V, _R, _CN, _CE, _BN, _BE, _LOOP, _LOOP_RATE, _RUDDER_OFFSET, _FU, _FV, _FR, _WY, _WYR) == (
    S.NORTH, S.EAST, S.HEADING, S.U, S.V, S.R, S.CURRENT_N, S.CURRENT_E, S.GPS_BIAS_N, S.GPS_BIAS_E, S.GYRO_LOOP,
    S.GYRO_LOOP_RATE, S.RUDDER_OFFSET, S.FORCE_U, S.FORCE_V, S.FORCE_R, S.WAVE_YAW, S.WAVE_YAW_RATE), "state.S moved"


@compiled
def _sign(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@compiled
def _ship_rates(sp, u, v, r, phi, delta, rps, pitch, torque, tau_x, tau_y, tau_n):
    """(du, dv, dr) of inoue.derivative_terms."""
    speed = math.sqrt(u * u + v * v + sp[_FLOOR] ** 2.0)
    if sp[_MODEL_ONE] == 1.0:
        x_p = sp[_CU5] * rps * abs(rps) + sp[_CU6] * (1.0 - sp[_WAKE]) * u * abs(rps)
    else:
        x_p = (sp[_CU5] + sp[_CU6] * pitch + sp[_CU7] * pitch * pitch) * torque
    thrust = sp[_MX] * x_p / ((1.0 - sp[_THRUST_DED]) * sp[_COUNT])
    u_p = u * (1.0 - sp[_WAKE])
    s = u_p * u_p + 8.0 * max(thrust, 0.0) / (math.pi * sp[_RHO] * sp[_DIAM] ** 2.0)
    a = u_p + sp[_SLIP] * (math.sqrt(s) - u_p)
    g = sp[_COVER] * a * a + (1.0 - sp[_COVER]) * u_p * u_p
    u_r = sp[_WAKE_RATIO] * math.sqrt(g + 1e-12)
    v_r = -sp[_STRAIGHT] * (v + sp[_LEVER] * r)
    v_rudder = math.sqrt(u_r * u_r + v_r * v_r)
    sd, cd = math.sin(delta), math.cos(delta)
    f_rudder = v_rudder * (u_r * sd - v_r * cd)
    du = (sp[_CU1] * v * r + sp[_CU2] * u + sp[_CU3] * u * abs(u) + sp[_CU4] * u ** 3.0 + x_p
          + sp[_CU8] * f_rudder * sd + tau_x / sp[_MX])
    dv = (-(sp[_MX] / sp[_MY]) * u * r + sp[_CV1] * v * speed + sp[_CV2] * r * speed
          + sp[_CV3] * v * abs(v) + sp[_CV4] * v * abs(r) + sp[_CV5] * r * abs(r)
          + sp[_CV6] * f_rudder * cd + tau_y / sp[_MY])
    dr = (sp[_CR1] * v * speed + sp[_CR2] * r * speed + sp[_CR3] * v * v * r / speed + sp[_CR4] * v * r * r / speed
          + sp[_CR5] * r * abs(r) + sp[_CR6] * phi * speed ** 2.0 + sp[_CR7] * phi * v * speed
          + sp[_CR8] * abs(phi) * r * speed + sp[_CR9] * f_rudder * cd + tau_n / sp[_IZ])
    return du, dv, dr


@compiled
def _ship_jacobian(sp, a, u, v, r, phi, delta, rps, pitch, torque):
    """Rows u, v, r of inoue.jacobians over the columns u, v, r into a[3:6, 3:6], and -d/d(delta) into a[3:6, 16]
    (the rudder offset enters as delta = rudder - offset)."""
    speed = math.sqrt(u * u + v * v + sp[_FLOOR] ** 2.0)
    gs_u, gs_v = u / speed, v / speed
    wake = sp[_WAKE]
    if sp[_MODEL_ONE] == 1.0:  # X_P and its gradient in u (the input columns other than delta are not needed)
        x_p = sp[_CU5] * rps * abs(rps) + sp[_CU6] * (1.0 - wake) * u * abs(rps)
        gxp0 = sp[_CU6] * (1.0 - wake) * abs(rps)
    else:
        x_p = (sp[_CU5] + sp[_CU6] * pitch + sp[_CU7] * pitch * pitch) * torque
        gxp0 = 0.0
    k_thrust = sp[_MX] / ((1.0 - sp[_THRUST_DED]) * sp[_COUNT])
    thrust = k_thrust * x_p
    gth0 = k_thrust * gxp0 if thrust > 0.0 else 0.0
    u_p = u * (1.0 - wake)
    gup_u = 1.0 - wake
    c_s = 8.0 / (math.pi * sp[_RHO] * sp[_DIAM] ** 2.0)
    s = u_p * u_p + c_s * max(thrust, 0.0)
    u_inf = math.sqrt(s)
    guinf0 = (2.0 * u_p * gup_u + c_s * gth0) / (2.0 * u_inf) if u_inf > 0.0 else 0.0
    kappa, eta, eps = sp[_SLIP], sp[_COVER], sp[_WAKE_RATIO]
    a_in = u_p + kappa * (u_inf - u_p)
    ga0 = (1.0 - kappa) * gup_u + kappa * guinf0
    gg = eta * a_in * a_in + (1.0 - eta) * u_p * u_p + 1e-12
    root = math.sqrt(gg)
    u_r = eps * root
    gur0 = eps * (eta * a_in * ga0 + (1.0 - eta) * u_p * gup_u) / root
    v_r = -sp[_STRAIGHT] * (v + sp[_LEVER] * r)
    gvr_v, gvr_r = -sp[_STRAIGHT], -sp[_STRAIGHT] * sp[_LEVER]
    v_rud = math.sqrt(u_r * u_r + v_r * v_r)
    if v_rud > 0.0:
        gvrud0, gvrud_v, gvrud_r = u_r * gur0 / v_rud, v_r * gvr_v / v_rud, v_r * gvr_r / v_rud
    else:
        gvrud0, gvrud_v, gvrud_r = 0.0, 0.0, 0.0
    sd, cd = math.sin(delta), math.cos(delta)
    inner = u_r * sd - v_r * cd
    f_r = v_rud * inner
    gf_u = gvrud0 * inner + v_rud * (gur0 * sd)
    gf_v = gvrud_v * inner + v_rud * -(gvr_v * cd)
    gf_r = gvrud_r * inner + v_rud * -(gvr_r * cd)
    gf_d = v_rud * (u_r * cd + v_r * sd)
    cu8, cv6, cr9 = sp[_CU8], sp[_CV6], sp[_CR9]
    k_u = sp[_CU2] + 2.0 * sp[_CU3] * abs(u) + 3.0 * sp[_CU4] * u * u
    a[_U, _U] = k_u + gxp0 + cu8 * (gf_u * sd)
    a[_U, _V] = sp[_CU1] * r + cu8 * (gf_v * sd)
    a[_U, _R] = sp[_CU1] * v + cu8 * (gf_r * sd)
    ratio = sp[_MX] / sp[_MY]
    cv1, cv2, cv3, cv4, cv5 = sp[_CV1], sp[_CV2], sp[_CV3], sp[_CV4], sp[_CV5]
    a[_V, _U] = -ratio * r + cv1 * (v * gs_u) + cv2 * (r * gs_u) + cv6 * (gf_u * cd)
    a[_V, _V] = (cv1 * (speed + v * gs_v) + cv2 * (r * gs_v) + 2.0 * cv3 * abs(v) + cv4 * abs(r)
                 + cv6 * (gf_v * cd))
    a[_V, _R] = -ratio * u + cv2 * speed + cv4 * (v * _sign(r)) + 2.0 * cv5 * abs(r) + cv6 * (gf_r * cd)
    cr1, cr2, cr3, cr4, cr5, cr6, cr7, cr8 = (sp[_CR1], sp[_CR2], sp[_CR3], sp[_CR4], sp[_CR5], sp[_CR6], sp[_CR7],
                                              sp[_CR8])
    a[_R, _U] = (cr1 * (v * gs_u) + cr2 * (r * gs_u) + cr3 * -(v * v * r * gs_u / speed ** 2.0)
                 + cr4 * -(v * r * r * gs_u / speed ** 2.0) + cr6 * (2.0 * phi * speed * gs_u)
                 + cr7 * (phi * v * gs_u) + cr8 * (abs(phi) * r * gs_u) + cr9 * (gf_u * cd))
    a[_R, _V] = (cr1 * (speed + v * gs_v) + cr2 * (r * gs_v)
                 + cr3 * ((2.0 * v * r) / speed - v * v * r * gs_v / speed ** 2.0)
                 + cr4 * ((r * r) / speed - v * r * r * gs_v / speed ** 2.0) + cr6 * (2.0 * phi * speed * gs_v)
                 + cr7 * (phi * speed + phi * v * gs_v) + cr8 * (abs(phi) * r * gs_v) + cr9 * (gf_v * cd))
    a[_R, _R] = (cr2 * speed + cr3 * ((v * v) / speed) + cr4 * ((2.0 * v * r) / speed)
                 + 2.0 * cr5 * abs(r) + cr8 * (abs(phi) * speed) + cr9 * (gf_r * cd))
    a[_U, _RUDDER_OFFSET] = -(cu8 * (gf_d * sd + f_r * cd))
    a[_V, _RUDDER_OFFSET] = -(cv6 * (gf_d * cd - f_r * sd))
    a[_R, _RUDDER_OFFSET] = -(cr9 * (gf_d * cd - f_r * sd))


_CD_T, _CD_BOW, _CD_STERN, _BL_DELTA, _A_F, _A_L, _L_OA, _S_L, _RHO_AIR = range(len(WIND_FIELDS))


@compiled
def _wind_load(wp, sp, jac, heading, u, v, current_n, current_e, wind_n, wind_e, with_jacobian):
    """wind_input.wind_load of the held wind at the state: returns (X, Y, N); with_jacobian fills jac (3 x 5) with
    d[X/m_x, Y/m_y, N/I_z] / d(psi, u, v, current_n, current_e). The load of disturbances.wind.wind_load_body
    (Blendermann's coefficients, _coefficients_float) on the air velocity relative to the hull."""
    ch, sh = math.cos(heading), math.sin(heading)
    c_x, c_y = current_n * ch + current_e * sh, -current_n * sh + current_e * ch
    w_x, w_y = wind_n * ch + wind_e * sh, -wind_n * sh + wind_e * ch
    a_x, a_y = w_x - (u + c_x), w_y - (v + c_y)
    speed_sq = a_x * a_x + a_y * a_y
    gamma = math.atan2(-a_y, -a_x)
    cd_t, delta = wp[_CD_T], wp[_BL_DELTA]
    g = abs(gamma)
    cd_l_af = wp[_CD_BOW] if g <= math.pi / 2.0 else wp[_CD_STERN]
    cd_l = cd_l_af * wp[_A_F] / wp[_A_L]
    k = 0.5 * delta * (1.0 - cd_l / cd_t)
    sin_g, cos_g = math.sin(g), math.cos(g)
    s2 = math.sin(2.0 * g)
    den = 1.0 - k * s2 * s2
    cx = -cd_l_af * cos_g / den
    c_y_port = cd_t * sin_g / den
    arm = wp[_S_L] / wp[_L_OA] - 0.18 * (g - math.pi / 2.0)
    c_n_port = arm * c_y_port
    side = 1.0 if gamma < 0.0 else -1.0
    cy, cn = side * c_y_port, side * c_n_port
    rho = wp[_RHO_AIR]
    q = 0.5 * rho * speed_sq
    a_f, a_l, length = wp[_A_F], wp[_A_L], wp[_L_OA]
    load_x, load_y, load_n = q * cx * a_f, q * cy * a_l, q * cn * a_l * length
    if with_jacobian:
        d_den = -2.0 * k * math.sin(4.0 * g)
        d_c_y_port = cd_t * (cos_g * den - sin_g * d_den) / (den * den)
        sign = 1.0 if gamma > 0.0 else (-1.0 if gamma < 0.0 else 0.0)
        dcx = sign * (cd_l_af * (sin_g * den + cos_g * d_den) / (den * den))
        dcy, dcn = -d_c_y_port, -(-0.18 * c_y_port + arm * d_c_y_port)
        half = 0.5 * rho
        d_psi_x, d_psi_y = w_y - c_y, c_x - w_x
        areas = (a_f, a_l, a_l * length)
        coefficients = (cx, cy, cn)
        slopes = (dcx, dcy, dcn)
        masses = (sp[_MX], sp[_MY], sp[_IZ])
        for i in range(3):
            area, c, dc = areas[i], coefficients[i], slopes[i]
            g_x = (rho * a_x * area * c + half * -a_y * area * dc) / masses[i]
            g_y = (rho * a_y * area * c + half * a_x * area * dc) / masses[i]
            jac[i, 0] = g_x * d_psi_x + g_y * d_psi_y
            jac[i, 1] = -g_x
            jac[i, 2] = -g_y
            jac[i, 3] = -g_x * ch + g_y * sh
            jac[i, 4] = -g_x * sh - g_y * ch
    return load_x, load_y, load_n


@compiled
def filter_derivative(sp, wp, c, a_fixed, x, model_based, with_jacobian, rudder, rps, pitch, torque, roll,
                      wind_active, wind_n, wind_e):
    """(dx/dt, A) of the filter state (ProcessModel.derivative); A is 0 x 0 without ``with_jacobian``.

    ``rudder``, ``rps``, ``pitch``, ``torque``: the held inputs (rudder before the offset state); ``roll``: the
    VRU's low-frequency roll; ``wind_active``: the held true wind (``wind_n``, ``wind_e``, toward, m/s) loads the
    ship model (wind_input), its Jacobian over (psi, u, v, current) added to A."""
    wind_jac = np.zeros((3, 5))
    tau = (0.0, 0.0, 0.0)
    if model_based and wind_active:
        tau = _wind_load(wp, sp, wind_jac, x[_PSI], x[_U], x[_V], x[_CN], x[_CE], wind_n, wind_e, with_jacobian)
    return _assemble(sp, c, a_fixed, x, model_based, with_jacobian, rudder, rps, pitch, torque, roll, tau, wind_jac)


@compiled
def rk2_step(sp, wp, c, a_fixed, x, model_based, rudder, rps, pitch, torque, roll, wind_active, wind_n, wind_e,
             dt):
    """(x(t + dt) by the midpoint rule on f, f(x) at the start): ProcessModel.step_mean in one call."""
    k1, _ = filter_derivative(sp, wp, c, a_fixed, x, model_based, False, rudder, rps, pitch, torque, roll,
                              wind_active, wind_n, wind_e)
    k2, _ = filter_derivative(sp, wp, c, a_fixed, x + 0.5 * dt * k1, model_based, False, rudder, rps, pitch, torque,
                              roll, wind_active, wind_n, wind_e)
    return x + dt * k2, k1


@compiled
def _assemble(sp, c, a_fixed, x, model_based, with_jacobian, rudder, rps, pitch, torque, roll,
              tau, wind_jac):
    """f(x) and A given the external load tau and its Jacobian (filter_derivative)."""
    n = x.shape[0]
    heading, u, v, r = x[_PSI], x[_U], x[_V], x[_R]
    current_n, current_e = x[_CN], x[_CE]
    ch, sh = math.cos(heading), math.sin(heading)
    dx = np.zeros(n)  # the calibration states are random constants
    dx[_N] = u * ch - v * sh + current_n
    dx[_E] = u * sh + v * ch + current_e
    dx[_PSI] = r
    delta = rudder - x[_RUDDER_OFFSET]
    if model_based:
        du, dv, dr = _ship_rates(sp, u, v, r, roll, delta, rps, pitch, torque, tau[0], tau[1], tau[2])
        dx[_U], dx[_V], dx[_R] = du + x[_FU], dv + x[_FV], dr + x[_FR]
    dx[_CN], dx[_CE] = -c[_INV_TAU_C] * current_n, -c[_INV_TAU_C] * current_e
    dx[_BN], dx[_BE] = -c[_GPS_INV_TAU] * x[_BN], -c[_GPS_INV_TAU] * x[_BE]
    v_north = u * ch - v * sh + current_n
    e_ss = -math.atan(v_north / c[_GYRO_C])
    dx[_LOOP] = c[_L00] * x[_LOOP] + c[_L01] * x[_LOOP_RATE]
    dx[_LOOP_RATE] = (c[_L10] * x[_LOOP] + c[_L11] * x[_LOOP_RATE]) + c[_DRIVE] * e_ss
    dx[_FU], dx[_FV], dx[_FR] = -c[_INV_TAU_F] * x[_FU], -c[_INV_TAU_F] * x[_FV], -c[_INV_TAU_F] * x[_FR]
    dx[_WY], dx[_WYR] = x[_WYR], c[_STIFF] * x[_WY] - c[_DAMP] * x[_WYR]
    if not with_jacobian:
        return dx, np.zeros((0, 0))
    a = a_fixed.copy()
    a[_N, _PSI] = -u * sh - v * ch
    a[_N, _U], a[_N, _V] = ch, -sh
    a[_E, _PSI] = u * ch - v * sh
    a[_E, _U], a[_E, _V] = sh, ch
    if model_based:
        a[_PSI, _R] = 1.0
        _ship_jacobian(sp, a, u, v, r, roll, delta, rps, pitch, torque)
        for i in range(3):
            for j in range(3):
                a[_U + i, _PSI + j] += wind_jac[i, j]
            a[_U + i, _CN] += wind_jac[i, 3]
            a[_U + i, _CE] += wind_jac[i, 4]
    g = c[_DRIVE] * (-1.0 / (c[_GYRO_C] * (1.0 + (v_north / c[_GYRO_C]) ** 2.0)))
    a[_LOOP_RATE, _PSI] = g * (-u * sh - v * ch)
    a[_LOOP_RATE, _U] = g * ch
    a[_LOOP_RATE, _V] = -g * sh
    a[_LOOP_RATE, _CN] = g
    return dx, a
