"""Smoothed ship states of one trial: kinematic Kalman filter + Rauch-Tung-Striebel smoother.

Identification needs u, v, r and their time derivatives at the ship's reference point; raw
differences of noisy GPS positions are useless for that. Each signal is smoothed with a
constant-acceleration model (white jerk, e.g. Bar-Shalom, Li & Kirubarajan 2001 §6.3.3)

    x = [p, p', p''],  x_{k+1} = F x_k + w_k,  Q = q [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2],
                                                      [dt^3/6, dt^2/2, dt]]

forward with a Kalman filter, backward with the RTS smoother (Rauch, Tung & Striebel 1965).

* Heading: gyro heading (its speed error / ballistic deflection removed, below) and ROT give
  psi, r, r'.
* Position: GPS antenna position and Doppler velocity, moved to the reference point through the
  lever arm (p_ref = p_ant - R(phi, theta, psi) l, v_ref = v_ant - R (omega x l)), give north,
  east, their velocities and accelerations over ground. North and east share one covariance
  recursion (same measurement times and noise).
* Water-relative velocity: [u, v] = R(psi)^T (v_ground - v_current); body accelerations
  u' = a_x + v r, v' = a_y - u r, with a the ground acceleration in body axes.
* Anemometer (when fitted): its apparent air velocity interpolated onto the grid and levelled (the
  roll and pitch tilt of its plane undone); the true wind is formed from it in
  :func:`navfilter.core.sysid.signals.prepare_signals`, after the low-pass.

Gyrocompass speed error (the device model of ``navfilter.core.sensors.gyrocompass``, Gelb 1974 ch. 6):
e_ss = -atan(V_N / (R_e Omega cos lat)), e = k_b e_ss + x, x'' + 2 zeta w0 x' + w0^2 x = w0^2 (1 - k_b) e_ss.
It is computed from the first pass's northward speed and removed before the second pass.
The compass's settle-point bias is not observable here and is assumed zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navfilter.core.angles import wrap_pi
from navfilter.core.filter.wind_input import WindInputOptions
from navfilter.core.sensors import anemometer
from navfilter.core.sensors.common import body_to_ned
from navfilter.core.sensors.gyrocompass import steady_speed_error_rad


@dataclass(frozen=True)
class Series:
    """Samples of one measured quantity: times [s] and values (SI), both 1-D and sorted by time."""

    t_s: np.ndarray
    values: np.ndarray

    @property
    def empty(self) -> bool:
        return len(self.t_s) == 0


EMPTY = Series(np.empty(0), np.empty(0))


@dataclass(frozen=True)
class TrialMeasurements:
    """What the ship's sensors reported during one trial, already in SI (positions NED about the datum)."""

    gps_north_m: Series
    gps_east_m: Series
    gps_velocity_north_mps: Series
    gps_velocity_east_mps: Series
    heading_rad: Series
    rate_of_turn_rad_s: Series
    log_longitudinal_mps: Series
    log_transverse_mps: Series  # EMPTY for a single-axis (VHW) log
    roll_rad: Series
    pitch_rad: Series
    rudder_rad: Series
    rps: Series
    pitch_ratio: Series
    torque_nm: Series
    apparent_wind_x_mps: Series = EMPTY  # anemometer: air velocity past the sensor in its plane (toward), body x
    apparent_wind_y_mps: Series = EMPTY  # ... and y; EMPTY without an anemometer


@dataclass(frozen=True)
class Installation:
    """Where the sensors sit and how they err (from the sensor suite file), for the smoother."""

    gps_lever_arm_m: tuple[float, float, float]
    gps_position_sigma_m: float
    gps_velocity_sigma_mps: float
    heading_sigma_rad: float
    rate_sigma_rad_s: float
    log_lever_arm_m: tuple[float, float, float]
    latitude_rad: float
    log_lag_s: float = 0.0
    gyro_speed_corrected: bool = True
    gyro_ballistic_fraction: float = 0.0
    gyro_schuler_period_s: float = 5064.0
    gyro_damping_ratio: float = 0.5
    gyro_follow_up_tau_s: float = 0.0
    anemometer_lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    anemometer_lag_s: float = 0.0


@dataclass(frozen=True)
class SmoothedTrial:
    """Smoothed low-frequency states on a uniform time grid (SI, radians, heading unwrapped)."""

    t_s: np.ndarray
    north_m: np.ndarray
    east_m: np.ndarray
    heading_rad: np.ndarray  # unwrapped
    velocity_north_mps: np.ndarray  # over ground
    velocity_east_mps: np.ndarray
    accel_north_mps2: np.ndarray
    accel_east_mps2: np.ndarray
    r_rad_s: np.ndarray
    r_dot_rad_s2: np.ndarray
    roll_rad: np.ndarray
    rudder_rad: np.ndarray  # as indicated (offset not removed)
    rps: np.ndarray
    pitch_ratio: np.ndarray
    torque_nm: np.ndarray
    log_longitudinal_mps: np.ndarray  # at the log, NaN where there is no log
    log_transverse_mps: np.ndarray
    gyro_error_rad: np.ndarray  # the compass error removed from the heading
    apparent_wind_x_mps: np.ndarray | None = None  # anemometer, tilt removed (heading-level axes); None: none fitted
    apparent_wind_y_mps: np.ndarray | None = None

    def water_velocity(self, current_ne_mps=(0.0, 0.0)):
        """(u, v, u', v') at the reference point for a constant current [north, east] m/s.

        u, v = R(psi)^T (v_ground - v_c);  u' = a_x + v r,  v' = a_y - u r (Fossen 2021 eq. 6.25 kinematics).
        """
        ch, sh = np.cos(self.heading_rad), np.sin(self.heading_rad)
        vn = self.velocity_north_mps - current_ne_mps[0]
        ve = self.velocity_east_mps - current_ne_mps[1]
        u = ch * vn + sh * ve
        v = -sh * vn + ch * ve
        a_x = ch * self.accel_north_mps2 + sh * self.accel_east_mps2
        a_y = -sh * self.accel_north_mps2 + ch * self.accel_east_mps2
        return u, v, a_x + v * self.r_rad_s, a_y - u * self.r_rad_s

    def ground_velocity_at(self, lever_arm_m) -> tuple[np.ndarray, np.ndarray]:
        """Body-axis ground velocity of a point of the hull: R^T v_ground + r e_z x l (horizontal part)."""
        ch, sh = np.cos(self.heading_rad), np.sin(self.heading_rad)
        u = ch * self.velocity_north_mps + sh * self.velocity_east_mps
        v = -sh * self.velocity_north_mps + ch * self.velocity_east_mps
        return u - self.r_rad_s * lever_arm_m[1], v + self.r_rad_s * lever_arm_m[0]


def constant_acceleration_model(dt_s: float, jerk_psd: float) -> tuple[np.ndarray, np.ndarray]:
    """(F, Q) of the white-jerk constant-acceleration model (Bar-Shalom et al. 2001 eq. 6.3.3-4)."""
    f = np.array([[1.0, dt_s, 0.5 * dt_s**2], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0]])
    d = dt_s
    q = jerk_psd * np.array([[d**5 / 20, d**4 / 8, d**3 / 6], [d**4 / 8, d**3 / 3, d**2 / 2],
                             [d**3 / 6, d**2 / 2, d]])
    return f, q


def rts_smooth(n_steps: int, dt_s: float, jerk_psd: float, observations, x0, p0, innovation_wrap=None):
    """Kalman filter + RTS smoother of the constant-acceleration model on a uniform grid.

    ``observations``: list of (grid_index array, values array of shape (n, m), sigma, h): each a
    measurement z = h . x (h a length-3 row, e.g. [1, 0, 0] the level) of all m columns, which
    share the covariance. ``x0``: (3, m) initial state. ``innovation_wrap`` (e.g. wrap_pi) is
    applied to innovations of measurements of the level. Returns the smoothed states, shape (n_steps, 3, m).
    """
    f, q = constant_acceleration_model(dt_s, jerk_psd)
    at_step: dict[int, list[tuple[np.ndarray, np.ndarray, float]]] = {}
    for indices, values, sigma, h in observations:
        h = np.asarray(h, float)
        for i, value in zip(indices, values):
            at_step.setdefault(int(i), []).append((h, np.atleast_1d(value), sigma * sigma))
    x = np.array(x0, dtype=float)
    p = np.array(p0, dtype=float)
    xs_f = np.empty((n_steps,) + x.shape)
    ps_f = np.empty((n_steps, 3, 3))
    xs_p = np.empty_like(xs_f)
    ps_p = np.empty_like(ps_f)
    for k in range(n_steps):
        if k:
            x = f @ x
            p = f @ p @ f.T + q
        xs_p[k], ps_p[k] = x, p
        for h, value, variance in at_step.get(k, ()):
            innovation = value - h @ x
            if h[0] != 0.0 and innovation_wrap is not None:
                innovation = innovation_wrap(innovation)
            ph = p @ h
            gain = ph / (h @ ph + variance)
            x = x + np.outer(gain, innovation)
            p = p - np.outer(gain, ph)
        xs_f[k], ps_f[k] = x, p
    xs = xs_f.copy()
    for k in range(n_steps - 2, -1, -1):
        c = ps_f[k] @ f.T @ np.linalg.inv(ps_p[k + 1])
        xs[k] = xs_f[k] + c @ (xs[k + 1] - xs_p[k + 1])
    return xs


def gyro_speed_error(t_s, north_speed_mps, installation: Installation) -> np.ndarray:
    """Compass error e(t) = k_b e_ss + x of a gyrocompass without speed correction (module docstring)."""
    if installation.gyro_speed_corrected:
        return np.zeros_like(t_s)
    e_ss = np.array([steady_speed_error_rad(float(vn), installation.latitude_rad) for vn in north_speed_mps])
    k_b = installation.gyro_ballistic_fraction
    w0 = 2.0 * math.pi / installation.gyro_schuler_period_s
    x, xd = (1.0 - k_b) * e_ss[0], 0.0
    loop = np.empty_like(e_ss)
    for k in range(len(t_s)):
        if k:
            dt = t_s[k] - t_s[k - 1]
            xdd = w0 * w0 * ((1.0 - k_b) * e_ss[k] - x) - 2.0 * installation.gyro_damping_ratio * w0 * xd
            xd += xdd * dt
            x += xd * dt
        loop[k] = x
    return k_b * e_ss + loop


def _grid_index(t_grid, t_s):
    dt = t_grid[1] - t_grid[0]
    idx = np.round((np.asarray(t_s) - t_grid[0]) / dt).astype(int)
    keep = (idx >= 0) & (idx < len(t_grid))
    return idx, keep


def _interp(t_grid, series: Series, fill=np.nan):
    if series.empty:
        return np.full_like(t_grid, fill)
    return np.interp(t_grid, series.t_s, series.values)


def _smooth_heading(t_grid, m: TrialMeasurements, inst: Installation, gyro_error, jerk_psd):
    dt = t_grid[1] - t_grid[0]
    idx, keep = _grid_index(t_grid, m.heading_rad.t_s)
    corrected = wrap_pi(m.heading_rad.values - np.interp(m.heading_rad.t_s, t_grid, gyro_error))
    lag = inst.gyro_follow_up_tau_s  # a lagged slow signal reads x(t) - tau x'(t) (gyrocompass.follow_up_offset)
    obs = [(idx[keep], corrected[keep, None], inst.heading_sigma_rad, (1.0, -lag, 0.0))]
    if not m.rate_of_turn_rad_s.empty:
        ridx, rkeep = _grid_index(t_grid, m.rate_of_turn_rad_s.t_s)
        obs.append((ridx[rkeep], m.rate_of_turn_rad_s.values[rkeep, None], inst.rate_sigma_rad_s, (0.0, 1.0, -lag)))
    x0 = np.array([[corrected[keep][0]], [0.0], [0.0]])
    xs = rts_smooth(len(t_grid), dt, jerk_psd, obs, x0, np.diag([0.1, 0.01, 1e-3]), innovation_wrap=wrap_pi)
    heading = np.unwrap(xs[:, 0, 0])
    return heading, xs[:, 1, 0], xs[:, 2, 0]


def _antenna_offsets(t_s, heading_grid, t_grid, m: TrialMeasurements, lever_arm, r_grid):
    """NED offset R l of the antenna and its velocity R (omega x l) at the GPS times."""
    heading = np.interp(t_s, t_grid, heading_grid)
    roll = np.interp(t_s, m.roll_rad.t_s, m.roll_rad.values) if not m.roll_rad.empty else np.zeros_like(t_s)
    pitch = np.interp(t_s, m.pitch_rad.t_s, m.pitch_rad.values) if not m.pitch_rad.empty else np.zeros_like(t_s)
    roll_rate = np.gradient(roll, t_s) if len(t_s) > 2 else np.zeros_like(t_s)
    pitch_rate = np.gradient(pitch, t_s) if len(t_s) > 2 else np.zeros_like(t_s)
    r = np.interp(t_s, t_grid, r_grid)
    arm = np.asarray(lever_arm, float)
    offsets = np.empty((len(t_s), 2))
    velocities = np.empty((len(t_s), 2))
    for k in range(len(t_s)):
        rot = body_to_ned(roll[k], pitch[k], heading[k])
        offsets[k] = (rot @ arm)[:2]
        velocities[k] = (rot @ np.cross([roll_rate[k], pitch_rate[k], r[k]], arm))[:2]
    return offsets, velocities


def _smooth_position(t_grid, m: TrialMeasurements, inst: Installation, heading, r, jerk_psd):
    dt = t_grid[1] - t_grid[0]
    t_pos = m.gps_north_m.t_s
    offsets, _ = _antenna_offsets(t_pos, heading, t_grid, m, inst.gps_lever_arm_m, r)
    pos = np.column_stack([m.gps_north_m.values, m.gps_east_m.values]) - offsets
    idx, keep = _grid_index(t_grid, t_pos)
    obs = [(idx[keep], pos[keep], inst.gps_position_sigma_m, (1.0, 0.0, 0.0))]
    vel0 = np.zeros(2)
    if not m.gps_velocity_north_mps.empty:
        t_vel = m.gps_velocity_north_mps.t_s
        _, vel_offsets = _antenna_offsets(t_vel, heading, t_grid, m, inst.gps_lever_arm_m, r)
        vel = np.column_stack([m.gps_velocity_north_mps.values, m.gps_velocity_east_mps.values]) - vel_offsets
        vidx, vkeep = _grid_index(t_grid, t_vel)
        obs.append((vidx[vkeep], vel[vkeep], inst.gps_velocity_sigma_mps, (0.0, 1.0, 0.0)))
        vel0 = vel[vkeep][0]
    x0 = np.vstack([pos[keep][0], vel0, np.zeros(2)])
    xs = rts_smooth(len(t_grid), dt, jerk_psd, obs, x0, np.diag([25.0, 4.0, 1.0]))
    return xs[:, 0, :], xs[:, 1, :], xs[:, 2, :]


def smooth_trial(m: TrialMeasurements, inst: Installation, dt_s: float = 0.2,
                 heading_jerk_psd: float = 1e-6, position_jerk_psd: float = 1e-3) -> SmoothedTrial:
    """Smoothed states of one trial (module docstring): two passes, the second with the compass error removed."""
    if m.heading_rad.empty or m.gps_north_m.empty:
        raise ValueError("a trial needs gyro heading and GPS position to be smoothed")
    t0 = max(m.heading_rad.t_s[0], m.gps_north_m.t_s[0])
    t1 = min(m.heading_rad.t_s[-1], m.gps_north_m.t_s[-1])
    t_grid = t0 + dt_s * np.arange(int((t1 - t0) / dt_s) + 1)
    gyro_error = np.zeros_like(t_grid)
    for first_pass in (True, False):
        heading, r, r_dot = _smooth_heading(t_grid, m, inst, gyro_error, heading_jerk_psd)
        pos, vel, acc = _smooth_position(t_grid, m, inst, heading, r, position_jerk_psd)
        if first_pass:
            gyro_error = gyro_speed_error(t_grid, vel[:, 0], inst)
    pitch_ratio = _interp(t_grid, m.pitch_ratio, 0.0)
    return SmoothedTrial(
        t_s=t_grid, north_m=pos[:, 0], east_m=pos[:, 1], heading_rad=heading,
        velocity_north_mps=vel[:, 0], velocity_east_mps=vel[:, 1], accel_north_mps2=acc[:, 0],
        accel_east_mps2=acc[:, 1], r_rad_s=r, r_dot_rad_s2=r_dot, roll_rad=_interp(t_grid, m.roll_rad, 0.0),
        rudder_rad=_interp(t_grid, m.rudder_rad, 0.0), rps=_interp(t_grid, m.rps, 0.0), pitch_ratio=pitch_ratio,
        torque_nm=_interp(t_grid, m.torque_nm, 0.0), log_longitudinal_mps=_interp(t_grid, m.log_longitudinal_mps),
        log_transverse_mps=_interp(t_grid, m.log_transverse_mps), gyro_error_rad=gyro_error,
        **_level_apparent_wind(t_grid, m))


MAX_WIND_GAP_S = WindInputOptions().max_age_s  # the age after which the filter's wind input goes stale


def _level_apparent_wind(t_grid, m: TrialMeasurements) -> dict:
    """The anemometer's apparent air velocity on the grid in heading-level axes (its plane's roll and pitch
    tilt undone, anemometer.level_air_velocity); nothing without an anemometer, or when its readings leave a
    gap longer than ``MAX_WIND_GAP_S`` anywhere on the grid (the wind over that gap is not known)."""
    t = m.apparent_wind_x_mps.t_s
    if len(t) == 0 or np.max(np.diff(np.concatenate([[t_grid[0]], t, [t_grid[-1]]]))) > MAX_WIND_GAP_S:
        return {}
    level = np.vectorize(anemometer.level_air_velocity)
    h_x, h_y = level(_interp(t_grid, m.apparent_wind_x_mps), _interp(t_grid, m.apparent_wind_y_mps),
                     _interp(t_grid, m.roll_rad, 0.0), _interp(t_grid, m.pitch_rad, 0.0))
    return {"apparent_wind_x_mps": h_x, "apparent_wind_y_mps": h_y}
