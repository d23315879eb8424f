"""Step 5 of the identification: the day's wind load and the open-loop prediction of a trial.

A trials engineer validates a model by running it from the measured state at the start of the
manoeuvre on the measured rudder and shaft, with the current of step 1 and the environmental load
of the day. With an anemometer that is the measured true wind (:func:`measured_wind`) on the ship
file's windage, as in the filter. Without one the load is estimated from the square (Wulder §2.2.3: the square
"also averages out wind"): on its straight legs the ship is in equilibrium, so what the model lacks,

    a_meas - f(x, inputs) = tau_wind(V_W, beta_W; x) / m   (per equation, m = m+m_x, m+m_y, I_z+J_z),

is fitted (nonlinear least squares, :func:`fit_steady_wind`) by one true wind (speed V_W, from
beta_W) acting through the ship file's windage and Blendermann's coefficients
(navfilter.core.disturbances.wind). The fitted wind also stands for the mean wave drift (it blows
from the same side) and for the ship's own air drag. Each model is given its own fitted wind (the
load it needs to hold the square's legs), so the comparison of models is fair.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from navfilter.core.disturbances.wind import relative_wind, wind_force
from navfilter.core.sensors.anemometer import true_wind_speed_from
from navfilter.core.ship import inoue
from navfilter.core.ship.inoue import ShipState
from navfilter.core.ship.params import ShipParams

STRAIGHT_RATE_RAD_S = math.radians(0.2)
APPROACH_AVERAGE_S = 20.0
CALM = (0.0, 0.0)


@dataclass(frozen=True)
class Prediction:
    """Open-loop run of a model over a trial from its execute time, against the smoothed measurement."""

    t_s: np.ndarray
    north_m: np.ndarray
    east_m: np.ndarray
    heading_rad: np.ndarray
    measured_north_m: np.ndarray
    measured_east_m: np.ndarray
    measured_heading_rad: np.ndarray
    manoeuvre_end_index: int  # the first sample on the final course (the whole run when there is none)

    @property
    def track_error_m(self) -> np.ndarray:
        return np.hypot(self.north_m - self.measured_north_m, self.east_m - self.measured_east_m)

    @property
    def heading_error_rad(self) -> np.ndarray:
        return self.heading_rad - self.measured_heading_rad

    @property
    def end_track_error_m(self) -> float:
        return float(self.track_error_m[-1])

    @property
    def heading_rms_rad(self) -> float:
        return float(np.sqrt(np.mean(self.heading_error_rad**2)))

    @property
    def manoeuvre_track_error_m(self) -> float:
        """Track error when the ship reaches the final course (the end of a Williamson turn proper)."""
        return float(self.track_error_m[self.manoeuvre_end_index])

    @property
    def manoeuvre_heading_rms_rad(self) -> float:
        return float(np.sqrt(np.mean(self.heading_error_rad[: self.manoeuvre_end_index + 1] ** 2)))


def _ground_velocity_body(u, v, heading, current_ne):
    ch, sh = np.cos(heading), np.sin(heading)
    return u + current_ne[0] * ch + current_ne[1] * sh, v - current_ne[0] * sh + current_ne[1] * ch


def wind_load(params: ShipParams, heading_rad: float, u: float, v: float, current_ne, wind) -> np.ndarray:
    """[X, Y, N] of a true wind (speed m/s, from rad) on the ship file's windage at one state.

    ``CALM`` (speed exactly 0) means no air load at all: without a wind estimate the ship's own air
    drag stays in the fitted resistance, as it did in the fit."""
    if wind[0] == 0.0:
        return np.zeros(3)
    u_g, v_g = _ground_velocity_body(u, v, heading_rad, current_ne)
    return wind_force(*relative_wind(u_g, v_g, heading_rad, wind[0], wind[1]), params.windage)


def _masses(params: ShipParams) -> np.ndarray:
    h = params.hull
    return np.array([h.surge_mass_kg, h.sway_mass_kg, h.yaw_inertia_kg_m2])


def wind_accelerations(params: ShipParams, s, current_ne, wind) -> np.ndarray:
    """(n, 3) accelerations [u', v', r'] of the wind load along signals ``s`` (rows of eq. 2.2.17); ``wind``
    (speed, from) or a function of time giving it (e.g. :func:`measured_wind`)."""
    wind_at = _as_function_of_time(wind)
    loads = np.array([wind_load(params, s.heading_rad[k], s.u[k], s.v[k], current_ne, wind_at(s.t_s[k]))
                      for k in range(len(s.t_s))]).reshape(-1, 3)
    return loads / _masses(params)


def _as_function_of_time(wind):
    """``wind`` as t -> (speed, from): a function of time as it is, a constant (speed, from) held."""
    return wind if callable(wind) else (lambda t_s: wind)


def measured_wind(s):
    """t -> (speed m/s, from rad) of the anemometer's true wind along signals ``s`` (its north and east
    components interpolated), or None when ``s`` has no anemometer."""
    if not s.has_measured_wind:
        return None

    def at(t_s: float) -> tuple[float, float]:
        return true_wind_speed_from(float(np.interp(t_s, s.t_s, s.wind_north_mps)),
                                    float(np.interp(t_s, s.t_s, s.wind_east_mps)))

    return at


def model_accelerations(params: ShipParams, s, rows: np.ndarray) -> np.ndarray:
    """(len(rows), 3) right-hand sides [f_u, f_v, f_r] of the calm-water model at the measured states."""
    out = np.empty((len(rows), 3))
    for i, k in enumerate(rows):
        x = np.zeros(inoue.N_STATE)
        x[ShipState.HEADING], x[ShipState.U], x[ShipState.V], x[ShipState.R] = (
            s.heading_rad[k], s.u[k], s.v[k], s.r[k])
        x[ShipState.ROLL] = s.roll[k]
        out[i] = inoue.derivative(params, x, (s.rudder[k], s.rps[k], s.pitch[k], s.torque[k]))[3:6]
    return out


def fit_steady_wind(params: ShipParams, signals: list, current_ne) -> tuple[float, float] | None:
    """(speed m/s, from rad) of the one true wind that best closes the model's equations on the
    straight legs (|r| < 0.2 deg/s) of ``signals`` (module docstring); None without straight legs.

    Each equation is weighted by the inverse rms of its residual, so surge, sway and yaw count alike."""
    blocks = []
    for s in signals:
        rows = np.flatnonzero(np.abs(s.r) < STRAIGHT_RATE_RAD_S)
        if len(rows):
            measured = np.column_stack([s.du[rows], s.dv[rows], s.dr[rows]])
            blocks.append((s, rows, measured - model_accelerations(params, s, rows)))
    if not blocks:
        return None
    scale = np.std(np.vstack([b[2] for b in blocks]), axis=0) + 1e-12
    masses = _masses(params)

    def residual(wind_ne):
        speed, from_rad = math.hypot(*wind_ne), math.atan2(wind_ne[1], wind_ne[0])
        out = []
        for s, rows, missing in blocks:
            load = np.array([wind_load(params, s.heading_rad[k], s.u[k], s.v[k], current_ne, (speed, from_rad))
                             for k in rows])
            out.append(((missing - load / masses) / scale).ravel())
        return np.concatenate(out)

    solution = least_squares(residual, np.array([1.0, 1.0])).x  # wind FROM north / east components
    return float(math.hypot(*solution)), float(math.atan2(solution[1], solution[0]))


def final_course_index(heading_rad: np.ndarray, tolerance_rad: float = math.radians(5.0)) -> int:
    """First sample where the heading is within ``tolerance`` of its final value and stays there."""
    outside = np.flatnonzero(np.abs(heading_rad - heading_rad[-1]) > tolerance_rad)
    return int(min(outside[-1] + 1, len(heading_rad) - 1)) if len(outside) else 0


def predict(params: ShipParams, s, start_index: int, current_ne, wind=CALM, dt_s: float = 0.5,
            average_samples: int = 0, extra_load=None) -> Prediction:
    """Run the model (RK4, inoue.derivative) from the measured state at ``start_index`` on the measured
    inputs (rudder with its offset removed, shaft speed, pitch, torque), the current and the wind load
    of a true ``wind`` (speed, from) on the ship file's windage (:func:`wind_load`).

    ``wind`` may also be a function of time (s) giving (speed, from), held over each step at its mid-step
    value; ``extra_load(heading_rad)`` adds a known [X, Y, N] (e.g. a sea state's mean wave drift).
    u, v, r start as the mean of the ``average_samples`` samples before the start (a steady approach
    averages out the measurement noise); position and heading as measured at the start."""
    t = s.t_s[start_index:]
    grid = np.arange(t[0], t[-1] + 1e-9, dt_s)
    midpoints = grid + 0.5 * dt_s  # inputs held over a step at their mid-step value
    inputs = np.column_stack([np.interp(midpoints, s.t_s, x) for x in (s.rudder, s.rps, s.pitch, s.torque)])
    x = np.zeros(inoue.N_STATE)
    x[ShipState.NORTH], x[ShipState.EAST] = s.north_m[start_index], s.east_m[start_index]
    x[ShipState.HEADING] = s.heading_rad[start_index]
    steady = slice(max(0, start_index - average_samples), start_index + 1)  # the steady approach before execute
    x[ShipState.U], x[ShipState.V], x[ShipState.R] = s.u[steady].mean(), s.v[steady].mean(), s.r[steady].mean()
    x[ShipState.ROLL] = s.roll[start_index]
    states = np.empty((len(grid), inoue.N_STATE))
    current = (float(current_ne[0]), float(current_ne[1]))

    wind_at = _as_function_of_time(wind)

    def f(y, u_k, wind_k):
        load = wind_load(params, y[ShipState.HEADING], y[ShipState.U], y[ShipState.V], current, wind_k)
        if extra_load is not None:
            load = load + np.asarray(extra_load(y[ShipState.HEADING]), float)
        return inoue.derivative(params, y, u_k, current, load)

    for k in range(len(grid)):
        states[k] = x
        u_k, wind_k = inputs[k], wind_at(midpoints[k])
        k1 = f(x, u_k, wind_k)
        k2 = f(x + 0.5 * dt_s * k1, u_k, wind_k)
        k3 = f(x + 0.5 * dt_s * k2, u_k, wind_k)
        k4 = f(x + dt_s * k3, u_k, wind_k)
        x = x + dt_s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    at = lambda col: np.interp(t, grid, states[:, col])  # noqa: E731
    measured_heading = s.heading_rad[start_index:]
    return Prediction(t, at(ShipState.NORTH), at(ShipState.EAST), at(ShipState.HEADING), s.north_m[start_index:],
                      s.east_m[start_index:], measured_heading, final_course_index(measured_heading))
