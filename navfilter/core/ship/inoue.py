"""Wulder's adapted Inoue manoeuvring model (Wulder 1992, eq. 2.2.17) with roll and kinematics.

State x (ShipState order), SI units:

    x = [north_m, east_m, heading_rad, u_mps, v_mps, r_rad_s, roll_rad, roll_rate_rad_s]

Inputs (ShipInput order): rudder angle delta [rad, + turns the bow to starboard], shaft speed
n [rev/s], pitch ratio P = P/D [-], shaft torque Q [N m, mean per shaft]. Model I uses n,
model II uses P and Q; n still drives nothing else in model II.

Environment: earth-fixed current [north, east] m/s and external body forces
tau = [X N, Y N, N N m] (wind, wave drift).

Rudder inflow after Inoue et al. (1981) in the MMG form (Yasukawa & Yoshimura 2015, eqs. 22-27):

    u_P = u (1 - w),  T = (m + m_x) X_P / ((1 - t) n_prop)          thrust per propeller
    u_inf = sqrt(u_P^2 + 8 T / (pi rho D^2))                        actuator-disc slipstream
    u_R = eps sqrt(eta (u_P + kappa (u_inf - u_P))^2 + (1 - eta) u_P^2)
    v_R = -gamma_R (v + l_R r)                                      drift correction
    F = V_R^2 sin(alpha_R) = V_R (u_R sin(delta) - v_R cos(delta)), alpha_R = delta - atan(v_R/u_R)

Roll (centrifugal heel; e.g. Fossen 2021 §7.4 for the restoring form):

    p' = -2 zeta w_phi p - w_phi^2 (phi - phi_ss),  phi_ss = -h u r / (g GM)

Both functions are written with ``math`` on scalars: the simulator calls them ~10^5 times.
The Jacobian carries, for every intermediate quantity, its gradient with respect to
z = [u, v, r, phi, delta, n, P, Q] (forward-mode differentiation written out by hand).
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from .params import ShipParams

GRAVITY_MPS2 = 9.80665


class ShipState(IntEnum):
    NORTH = 0
    EAST = 1
    HEADING = 2
    U = 3
    V = 4
    R = 5
    ROLL = 6
    ROLL_RATE = 7


class ShipInput(IntEnum):
    RUDDER = 0
    RPS = 1
    PITCH = 2
    TORQUE = 3


N_STATE = len(ShipState)
N_INPUT = len(ShipInput)
_ZERO_ENV = (0.0, 0.0)
_ZERO_TAU = (0.0, 0.0, 0.0)


def propulsion_accel(params: ShipParams, u: float, rps: float, pitch: float, torque: float) -> float:
    """X_P of eq. 2.2.17: model I c_u5 n|n| + c_u6 (1-w) u|n|, model II (c_u5 + c_u6 P + c_u7 P^2) Q."""
    p = params.propulsion
    if p.model == "I":
        return p.c_u5 * rps * abs(rps) + p.c_u6 * (1.0 - p.wake_fraction) * u * abs(rps)
    return (p.c_u5 + p.c_u6 * pitch + p.c_u7 * pitch * pitch) * torque


def thrust_per_propeller_n(params: ShipParams, propulsion_accel_mps2: float) -> float:
    """Thrust of one propeller from the lumped X_P: T = (m + m_x) X_P / ((1 - t) n_prop)."""
    p = params.propulsion
    return params.hull.surge_mass_kg * propulsion_accel_mps2 / ((1.0 - p.thrust_deduction) * p.count)


def rudder_inflow(params: ShipParams, u: float, v: float, r: float, thrust_n: float) -> tuple[float, float]:
    """(u_R, v_R): effective rudder inflow velocity components (MMG, Yasukawa & Yoshimura 2015 eq. 23-26)."""
    rd, pr = params.rudder, params.propulsion
    u_p = u * (1.0 - pr.wake_fraction)
    s = u_p * u_p + 8.0 * max(thrust_n, 0.0) / (math.pi * params.hull.water_density_kg_m3 * pr.diameter_m**2)
    a = u_p + rd.slipstream_factor * (math.sqrt(s) - u_p)
    g = rd.propeller_coverage * a * a + (1.0 - rd.propeller_coverage) * u_p * u_p
    u_r = rd.wake_ratio * math.sqrt(g + 1e-12)
    v_r = -rd.flow_straightening * (v + rd.lever_m * r)
    return u_r, v_r


def derivative(params: ShipParams, x, inputs, current_ne=_ZERO_ENV, tau_ext=_ZERO_TAU) -> np.ndarray:
    """dx/dt of the adapted Inoue model, eq. 2.2.17, with roll and current kinematics."""
    return np.array(derivative_terms(params, x, inputs, current_ne, tau_ext))


def derivative_terms(params: ShipParams, x, inputs, current_ne=_ZERO_ENV, tau_ext=_ZERO_TAU) -> tuple:
    """:func:`derivative` as a tuple of floats (the filter assembles its own state vector from it)."""
    h, rd = params.hull, params.rudder
    heading, u, v, r, phi, p = x[2], x[3], x[4], x[5], x[6], x[7]
    delta, rps, pitch, torque = inputs[0], inputs[1], inputs[2], inputs[3]
    speed = math.sqrt(u * u + v * v + h.speed_floor_mps**2)
    x_p = propulsion_accel(params, u, rps, pitch, torque)
    u_r, v_r = rudder_inflow(params, u, v, r, thrust_per_propeller_n(params, x_p))
    v_rudder = math.sqrt(u_r * u_r + v_r * v_r)
    sd, cd = math.sin(delta), math.cos(delta)
    f_rudder = v_rudder * (u_r * sd - v_r * cd)  # V_R^2 sin(alpha_R)
    du = (h.c_u1 * v * r + h.c_u2 * u + h.c_u3 * u * abs(u) + h.c_u4 * u**3 + x_p
          + rd.c_u8 * f_rudder * sd + tau_ext[0] / h.surge_mass_kg)
    dv = (-(h.surge_mass_kg / h.sway_mass_kg) * u * r + h.c_v1 * v * speed + h.c_v2 * r * speed
          + h.c_v3 * v * abs(v) + h.c_v4 * v * abs(r) + h.c_v5 * r * abs(r)
          + rd.c_v6 * f_rudder * cd + tau_ext[1] / h.sway_mass_kg)
    dr = (h.c_r1 * v * speed + h.c_r2 * r * speed + h.c_r3 * v * v * r / speed + h.c_r4 * v * r * r / speed
          + h.c_r5 * r * abs(r) + h.c_r6 * phi * speed**2 + h.c_r7 * phi * v * speed
          + h.c_r8 * abs(phi) * r * speed + rd.c_r9 * f_rudder * cd + tau_ext[2] / h.yaw_inertia_kg_m2)
    w_roll = 2.0 * math.pi / params.roll.natural_period_s
    heel_ss = -params.roll.heel_arm_m * u * r / (GRAVITY_MPS2 * params.roll.metacentric_height_m)
    dp = -2.0 * params.roll.damping_ratio * w_roll * p - w_roll * w_roll * (phi - heel_ss)
    ch, sh = math.cos(heading), math.sin(heading)
    return (u * ch - v * sh + current_ne[0], u * sh + v * ch + current_ne[1], r, du, dv, dr, p, dp)


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def jacobians(params: ShipParams, x, inputs, current_ne=_ZERO_ENV, tau_ext=_ZERO_TAU):
    """Analytic (df/dx, df/du) of :func:`derivative`, shapes (8, 8) and (8, 4).

    Gradients are carried with respect to z = [u, v, r, phi, delta, n, P, Q], one scalar per
    component that can be non-zero (``g_<quantity>_<z>``; a component left out is identically
    zero): the same products and sums, in the same order, as the vector form of forward-mode
    differentiation, without its zero terms.
    """
    h, rd, pr = params.hull, params.rudder, params.propulsion
    heading, u, v, r, phi = x[2], x[3], x[4], x[5], x[6]
    delta, rps, pitch, torque = inputs[0], inputs[1], inputs[2], inputs[3]

    speed = math.sqrt(u * u + v * v + h.speed_floor_mps**2)
    gs_u, gs_v = u / speed, v / speed

    # propulsion X_P and thrust per propeller: gradients in (u, n, P, Q)
    if pr.model == "I":
        x_p = pr.c_u5 * rps * abs(rps) + pr.c_u6 * (1.0 - pr.wake_fraction) * u * abs(rps)
        gxp = (pr.c_u6 * (1.0 - pr.wake_fraction) * abs(rps),
               2.0 * pr.c_u5 * abs(rps) + pr.c_u6 * (1.0 - pr.wake_fraction) * u * _sign(rps), 0.0, 0.0)
    else:
        c_pitch = pr.c_u5 + pr.c_u6 * pitch + pr.c_u7 * pitch * pitch
        x_p = c_pitch * torque
        gxp = (0.0, 0.0, (pr.c_u6 + 2.0 * pr.c_u7 * pitch) * torque, c_pitch)
    k_thrust = h.surge_mass_kg / ((1.0 - pr.thrust_deduction) * pr.count)
    thrust = k_thrust * x_p
    gth = [k_thrust * g for g in gxp] if thrust > 0.0 else [0.0, 0.0, 0.0, 0.0]

    # rudder inflow u_R (gradients in u, n, P, Q), v_R (in v, r), V_R and F = V_R^2 sin(alpha_R)
    u_p = u * (1.0 - pr.wake_fraction)
    gup_u = 1.0 - pr.wake_fraction
    c_s = 8.0 / (math.pi * h.water_density_kg_m3 * pr.diameter_m**2)
    s = u_p * u_p + c_s * max(thrust, 0.0)
    u_inf = math.sqrt(s)
    if u_inf > 0.0:
        guinf = [(2.0 * u_p * gup_u + c_s * gth[0]) / (2.0 * u_inf)] + [c_s * g / (2.0 * u_inf) for g in gth[1:]]
    else:
        guinf = [0.0, 0.0, 0.0, 0.0]
    a = u_p + rd.slipstream_factor * (u_inf - u_p)
    ga = [(1.0 - rd.slipstream_factor) * gup_u + rd.slipstream_factor * guinf[0]] + [
        rd.slipstream_factor * g for g in guinf[1:]]
    eta = rd.propeller_coverage
    gg = eta * a * a + (1.0 - eta) * u_p * u_p + 1e-12
    root = math.sqrt(gg)
    u_r = rd.wake_ratio * root
    gur = [rd.wake_ratio * (eta * a * ga[0] + (1.0 - eta) * u_p * gup_u) / root] + [
        rd.wake_ratio * (eta * a * g) / root for g in ga[1:]]
    v_r = -rd.flow_straightening * (v + rd.lever_m * r)
    gvr_v, gvr_r = -rd.flow_straightening, -rd.flow_straightening * rd.lever_m
    v_rud = math.sqrt(u_r * u_r + v_r * v_r)
    if v_rud > 0.0:
        gvrud = [u_r * g / v_rud for g in gur]  # (u, n, P, Q)
        gvrud_v, gvrud_r = v_r * gvr_v / v_rud, v_r * gvr_r / v_rud
    else:
        gvrud, gvrud_v, gvrud_r = [0.0, 0.0, 0.0, 0.0], 0.0, 0.0
    sd, cd = math.sin(delta), math.cos(delta)
    inner = u_r * sd - v_r * cd
    f_r = v_rud * inner
    # g_F = g_VR inner + V_R g_inner, g_inner = g_uR sin(delta) - g_vR cos(delta) + (u_R cos + v_R sin) e_delta
    gf_u, gf_n, gf_p, gf_q = [gv * inner + v_rud * (g * sd) for gv, g in zip(gvrud, gur)]
    gf_v = gvrud_v * inner + v_rud * -(gvr_v * cd)
    gf_r = gvrud_r * inner + v_rud * -(gvr_r * cd)
    gf_d = v_rud * (u_r * cd + v_r * sd)

    # surge, sway, yaw (eq. 2.2.17): rows over (u, v, r, phi), columns of df/du over (delta, n, P, Q)
    k_u = h.c_u2 + 2.0 * h.c_u3 * abs(u) + 3.0 * h.c_u4 * u * u
    du_row = (k_u + gxp[0] + rd.c_u8 * (gf_u * sd), h.c_u1 * r + rd.c_u8 * (gf_v * sd),
              h.c_u1 * v + rd.c_u8 * (gf_r * sd), 0.0)
    du_in = (rd.c_u8 * (gf_d * sd + f_r * cd), gxp[1] + rd.c_u8 * (gf_n * sd), gxp[2] + rd.c_u8 * (gf_p * sd),
             gxp[3] + rd.c_u8 * (gf_q * sd))
    ratio = h.surge_mass_kg / h.sway_mass_kg
    dv_row = (-ratio * r + h.c_v1 * (v * gs_u) + h.c_v2 * (r * gs_u) + rd.c_v6 * (gf_u * cd),
              h.c_v1 * (speed + v * gs_v) + h.c_v2 * (r * gs_v) + 2.0 * h.c_v3 * abs(v) + h.c_v4 * abs(r)
              + rd.c_v6 * (gf_v * cd),
              -ratio * u + h.c_v2 * speed + h.c_v4 * (v * _sign(r)) + 2.0 * h.c_v5 * abs(r) + rd.c_v6 * (gf_r * cd),
              0.0)
    dv_in = (rd.c_v6 * (gf_d * cd - f_r * sd), rd.c_v6 * (gf_n * cd), rd.c_v6 * (gf_p * cd), rd.c_v6 * (gf_q * cd))
    dr_row = (h.c_r1 * (v * gs_u) + h.c_r2 * (r * gs_u) + h.c_r3 * -(v * v * r * gs_u / speed**2)
              + h.c_r4 * -(v * r * r * gs_u / speed**2) + h.c_r6 * (2.0 * phi * speed * gs_u)
              + h.c_r7 * (phi * v * gs_u) + h.c_r8 * (abs(phi) * r * gs_u) + rd.c_r9 * (gf_u * cd),
              h.c_r1 * (speed + v * gs_v) + h.c_r2 * (r * gs_v)
              + h.c_r3 * ((2.0 * v * r) / speed - v * v * r * gs_v / speed**2)
              + h.c_r4 * ((r * r) / speed - v * r * r * gs_v / speed**2) + h.c_r6 * (2.0 * phi * speed * gs_v)
              + h.c_r7 * (phi * speed + phi * v * gs_v) + h.c_r8 * (abs(phi) * r * gs_v) + rd.c_r9 * (gf_v * cd),
              h.c_r2 * speed + h.c_r3 * ((v * v) / speed) + h.c_r4 * ((2.0 * v * r) / speed)
              + 2.0 * h.c_r5 * abs(r) + h.c_r8 * (abs(phi) * speed) + rd.c_r9 * (gf_r * cd),
              h.c_r6 * speed**2 + h.c_r7 * (v * speed) + h.c_r8 * (_sign(phi) * r * speed))
    dr_in = (rd.c_r9 * (gf_d * cd - f_r * sd), rd.c_r9 * (gf_n * cd), rd.c_r9 * (gf_p * cd), rd.c_r9 * (gf_q * cd))

    w_roll = 2.0 * math.pi / params.roll.natural_period_s
    k_heel = -params.roll.heel_arm_m / (GRAVITY_MPS2 * params.roll.metacentric_height_m)
    ch, sh = math.cos(heading), math.sin(heading)
    jx = np.array((
        (0.0, 0.0, -u * sh - v * ch, ch, -sh, 0.0, 0.0, 0.0),
        (0.0, 0.0, u * ch - v * sh, sh, ch, 0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
        (0.0, 0.0, 0.0) + du_row + (0.0,),
        (0.0, 0.0, 0.0) + dv_row + (0.0,),
        (0.0, 0.0, 0.0) + dr_row + (0.0,),
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
        (0.0, 0.0, 0.0, w_roll**2 * k_heel * r, 0.0, w_roll**2 * k_heel * u, -w_roll**2,
         -2.0 * params.roll.damping_ratio * w_roll),
    ))
    ju = np.zeros((N_STATE, N_INPUT))
    ju[ShipState.U], ju[ShipState.V], ju[ShipState.R] = du_in, dv_in, dr_in
    return jx, ju
