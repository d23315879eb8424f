"""The anemometer as a known input of the process model: true wind from MWV, held, and its load.

From each valid relative (apparent) wind reading the filter (wind_switch.py) forms the true wind over ground
with the current state estimate (Fossen 2021 §10.1, the inverse of the anemometer's model in
:mod:`navfilter.core.sensors.anemometer`):

    a      = -V_a [cos g_a, sin g_a]                  air velocity past the sensor, body axes (toward)
    a     += tau_s da/dt,  da/dt = (r (a_y + v) - u', -r (a_x + u) - v')
                                                      first-order undo of the sensor's smoothing lag: the
                                                      apparent wind turns at -r in a turn and changes with
                                                      the ship's accelerations u', v' (process model)
    h      = tilt removed (VRU roll, pitch)           heading-level axes
    w_b    = h + [u_g - r l_y, v_g + r l_x - p l_z]   plus the sensor's own velocity over ground (u_g, v_g:
                                                      u, v plus the current in body axes; r = r + r_w)
    w      = Rz(psi + psi_w) w_b                      NED air velocity over ground

low-passes ``w`` (``tau_s`` of :class:`WindInputOptions`) and holds it in :class:`~.state.Inputs`.
The process model then evaluates the wind load at its own state, as the simulator does (the
relative wind at the reference point from the low-frequency motion):

    [a_x, a_y] = Rz(psi)^T w - [u_g, v_g],   tau_wind = Blendermann(a_x, a_y; ship windage)

(:func:`navfilter.core.disturbances.wind.wind_load_body`, the float twin of ``wind_force(*relative_wind())``)
and passes it to ``inoue.derivative_terms`` as the external load. Note that a_x, a_y equal the
(lag-corrected, level) reading at the state where ``w`` was formed: the load does not depend on the
filter's estimate of the ship's velocity except through the change of state since the reading.

Jacobian: the wind-load terms d(tau/m)/d(psi, u, v, current_n, current_e) are included (analytic,
``wind_load_body``'s gradient times da/dstate; checked against central differences in
tests/test_filter_math.py). They are small against the hull's own damping in surge and sway (for the
Zeefakkel in 8 m/s wind, d(X/m)/du ~ 1e-3 1/s against ~3e-2 1/s), but d(N/I)/dpsi — the weathercock
stiffness, ~1e-3 1/s^2 — is the only heading dependence the yaw equation has.

The wind is an input only while it is fresh (``max_age_s``). When it goes stale (anemometer
timed out or gated out), the wind switch adds the last wind load to the force states (``fold``) and
returns to the force-state noise of a ship without an anemometer, so the model's acceleration is
continuous and the force states take the wind over; when the wind comes back the same load is
taken out of them again. Each time the wind input starts, the force states' variance is brought down to
their stationary variance with the wind input (:func:`narrow_force_prior`): the filter starts with the
prior of a ship without an anemometer and keeps it until the first reading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navfilter.core.disturbances.wind import wind_load_body
from navfilter.core.sensors import anemometer
from navfilter.core.sensors.anemometer import AnemometerParams
from navfilter.core.ship.params import ShipParams

from .state import Inputs, S

LOAD_COLUMNS = (S.HEADING, S.U, S.V, S.CURRENT_N, S.CURRENT_E)
"""States the wind load depends on (columns of :func:`wind_load`'s Jacobian)."""


@dataclass(frozen=True)
class WindInputOptions:
    tau_s: float = 5.0  # low-pass of the true wind: passes the gusts (Harris time scale ~20 s at 8 m/s), smooths
    # the masthead's wave-frequency motion (0.1-0.2 Hz) and the 2 deg angle noise
    max_age_s: float = 10.0  # the wind is an input while its last reading is at most this old
    gate_probability: float = 0.9999  # chi-square (2 dof) gate on the true wind against the held one ...
    gate_sigma_mps: float = 1.0  # ... with this sigma per axis: gusts, masthead motion and reading noise ...
    gate_sigma_fraction: float = 0.15  # ... plus this fraction of the wind speed
    lockout_after: int = 10  # consecutive gated readings after which the held wind is restarted from them


@dataclass(frozen=True)
class WindReading:
    """The true wind one reading gives (NED air velocity over ground, m/s) and its gate figure."""

    north_mps: float
    east_mps: float
    nis: float  # |w - w_held|^2 / sigma^2 (nan when nothing is held)


def true_wind(params: AnemometerParams, speed_mps: float, angle_rad: float, x, rates, roll_rad: float,
              pitch_rad: float, roll_rate_rad_s: float) -> tuple[float, float]:
    """NED air velocity over ground (toward) from one apparent-wind reading at the filter state ``x`` with its
    rates ``rates`` (dx/dt of the process model, for the sensor-lag correction) and the VRU attitude."""
    heading, u, v = x[S.HEADING], x[S.U], x[S.V]
    r = x[S.R] + x[S.WAVE_YAW_RATE]
    a_x, a_y = anemometer.apparent_air_velocity(speed_mps, angle_rad)
    tau = params.smoothing_tau_s
    a_x, a_y = (a_x + tau * (r * (a_y + v) - rates[S.U]), a_y + tau * (-r * (a_x + u) - rates[S.V]))
    h_x, h_y = anemometer.level_air_velocity(a_x, a_y, roll_rad, pitch_rad)
    psi = heading + x[S.WAVE_YAW]
    ch, sh = math.cos(psi), math.sin(psi)
    u_g = u + x[S.CURRENT_N] * ch + x[S.CURRENT_E] * sh
    v_g = v - x[S.CURRENT_N] * sh + x[S.CURRENT_E] * ch
    s_x, s_y = anemometer.sensor_velocity_body(params, u_g, v_g, r, roll_rate_rad_s)
    w_x, w_y = h_x + s_x, h_y + s_y
    return float(w_x * ch - w_y * sh), float(w_x * sh + w_y * ch)


def reading(params: AnemometerParams, options: WindInputOptions, inputs: Inputs, speed_mps: float,
            angle_rad: float, x, rates, roll_rad: float, pitch_rad: float, roll_rate_rad_s: float) -> WindReading:
    """The true wind of one reading and its NIS against the held wind (``inputs`` when active)."""
    north, east = true_wind(params, speed_mps, angle_rad, x, rates, roll_rad, pitch_rad, roll_rate_rad_s)
    nis = math.nan
    if inputs.wind_active:
        held = math.hypot(inputs.wind_n_mps, inputs.wind_e_mps)
        sigma = options.gate_sigma_mps + options.gate_sigma_fraction * held
        nis = ((north - inputs.wind_n_mps) ** 2 + (east - inputs.wind_e_mps) ** 2) / (sigma * sigma)
    return WindReading(north, east, nis)


def hold(options: WindInputOptions, inputs: Inputs, new: WindReading, t_s: float, restart: bool) -> None:
    """Low-pass the true wind into ``inputs`` (first-order, exact step for the time since the last reading);
    ``restart`` (or a stale or absent held wind) takes the reading as it is."""
    dt = t_s - inputs.t_wind_s
    if restart or not inputs.wind_active or not dt <= options.max_age_s:
        inputs.wind_n_mps, inputs.wind_e_mps = new.north_mps, new.east_mps
    else:
        gain = 1.0 - math.exp(-max(dt, 0.0) / options.tau_s) if options.tau_s > 0.0 else 1.0
        inputs.wind_n_mps += gain * (new.north_mps - inputs.wind_n_mps)
        inputs.wind_e_mps += gain * (new.east_mps - inputs.wind_e_mps)
    inputs.t_wind_s = max(inputs.t_wind_s, t_s)


def wind_load(ship: ShipParams, xs, inputs: Inputs, with_jacobian: bool = False):
    """(tau, J): the wind load [X N, Y N, N N m] of the held wind at the filter state ``xs`` (a list or array),
    and (with_jacobian) J = d[X/m_x, Y/m_y, N/I_z] / d(LOAD_COLUMNS) as a (3, 5) array, else None."""
    heading, u, v = xs[S.HEADING], xs[S.U], xs[S.V]
    current_n, current_e = xs[S.CURRENT_N], xs[S.CURRENT_E]
    wind_n, wind_e = inputs.wind_n_mps, inputs.wind_e_mps
    ch, sh = math.cos(heading), math.sin(heading)
    c_x, c_y = current_n * ch + current_e * sh, -current_n * sh + current_e * ch
    w_x, w_y = wind_n * ch + wind_e * sh, -wind_n * sh + wind_e * ch
    a_x, a_y = w_x - (u + c_x), w_y - (v + c_y)
    if not with_jacobian:
        return wind_load_body(a_x, a_y, ship.windage), None
    tau, ((gxx, gxy), (gyx, gyy), (gnx, gny)) = wind_load_body(a_x, a_y, ship.windage, with_gradient=True)
    # d(a_x, a_y) / d(psi, u, v, current_n, current_e) = (w_y - c_y, -1, 0, -cos, -sin), (c_x - w_x, 0, -1, sin, -cos)
    d_psi_x, d_psi_y = w_y - c_y, c_x - w_x
    h = ship.hull
    rows = []
    for g_x, g_y, mass in ((gxx, gxy, h.surge_mass_kg), (gyx, gyy, h.sway_mass_kg), (gnx, gny, h.yaw_inertia_kg_m2)):
        g_x, g_y = g_x / mass, g_y / mass
        rows += (g_x * d_psi_x + g_y * d_psi_y, -g_x, -g_y, -g_x * ch + g_y * sh, -g_x * sh - g_y * ch)
    return tau, np.array(rows).reshape(3, 5)


def wind_acceleration(ship: ShipParams, xs, inputs: Inputs) -> tuple[float, float, float]:
    """[X/m_x, Y/m_y, N/I_z]: the held wind's load as the accelerations the force states stand for."""
    tau, _ = wind_load(ship, xs, inputs)
    h = ship.hull
    return tau[0] / h.surge_mass_kg, tau[1] / h.sway_mass_kg, tau[2] / h.yaw_inertia_kg_m2


def fold(ship: ShipParams, x: np.ndarray, inputs: Inputs, sign: float) -> None:
    """Move the held wind's load into (sign +1: the wind input goes stale) or out of (-1: it is back) the
    force states, so the model's acceleration does not jump (module docstring)."""
    for state, acc in zip((S.FORCE_U, S.FORCE_V, S.FORCE_R), wind_acceleration(ship, x.tolist(), inputs)):
        x[state] += sign * acc


def narrow_force_prior(p: np.ndarray, noise) -> None:
    """When the wind load enters the model the force states no longer stand for it: their variance is brought
    down to the stationary variance with the wind input (rows and columns scaled, so P stays positive
    semi-definite; a smaller variance is kept)."""
    for state, sigma in zip((S.FORCE_U, S.FORCE_V, S.FORCE_R), noise.force_sigmas(True)):
        variance = p[state, state]
        if variance > sigma * sigma:
            k = sigma / math.sqrt(variance)
            p[state, :] *= k
            p[:, state] *= k


def wind_values(inputs: Inputs) -> dict:
    """Estimate fields of the held true wind: speed, the direction it comes from, and whether it is in use."""
    n, e = inputs.wind_n_mps, inputs.wind_e_mps
    return {"wind_speed_mps": math.hypot(n, e), "wind_from_rad": math.atan2(-e, -n),
            "wind_input": 1.0 if inputs.wind_active else 0.0}
