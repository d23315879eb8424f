"""Signals for the identification steps: one trial's smoothed states, low-passed, on a coarser grid.

One zero-phase low-pass of states and inputs (regression.zero_phase_lowpass) removes the wave band
and the smoother's noise before the regressions (prefiltering, Ljung 1999 §7.3); the current and
the mean rudder offset of step 1 are taken out here, so u, v are water-relative.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .regression import zero_phase_lowpass
from .smoother import SmoothedTrial


@dataclass(frozen=True)
class TrialData:
    """One trial for identification: its type, smoothed states and when the manoeuvre began."""

    label: str
    kind: str
    smoothed: SmoothedTrial
    t_execute_s: float | None = None
    log_lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    log_lag_s: float = 0.0  # the speed log's smoothing time constant
    anemometer_lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    anemometer_lag_s: float = 0.0  # the anemometer's smoothing time constant


@dataclass(frozen=True)
class Signals:
    """Low-passed states and inputs of one trial, current and rudder offset removed (SI, radians)."""

    t_s: np.ndarray
    north_m: np.ndarray
    east_m: np.ndarray
    heading_rad: np.ndarray
    u: np.ndarray
    v: np.ndarray
    r: np.ndarray
    du: np.ndarray
    dv: np.ndarray
    dr: np.ndarray
    roll: np.ndarray
    rudder: np.ndarray
    rps: np.ndarray
    pitch: np.ndarray
    torque: np.ndarray
    wind_north_mps: np.ndarray | None = None  # true wind over ground (NED, toward) from the anemometer; None
    wind_east_mps: np.ndarray | None = None  # without one

    @property
    def has_measured_wind(self) -> bool:
        return self.wind_north_mps is not None


def lowpass(trial: SmoothedTrial, cutoff_rad_s: float, x: np.ndarray) -> np.ndarray:
    return zero_phase_lowpass(x, float(trial.t_s[1] - trial.t_s[0]), cutoff_rad_s)


def prepare_signals(trial: TrialData, current_ne, rudder_offset_rad: float, cutoff_rad_s: float,
                    trim_s: float, every_s: float, log_offset_v_mps: float = 0.0, log_scale: float = 0.0) -> Signals:
    """Low-passed signals of a trial on a coarser grid, ``trim_s`` cut from each end (filter edges).

    With a dual-axis log, v (and v') is the mean of the GPS value and the log's, the log read as
    v = (z_v - b_v) / (1 + k) - x_s r after undoing its first-order lag (z + tau z')."""
    s = trial.smoothed
    u, v, du, dv = s.water_velocity(current_ne)
    lp = lambda x: lowpass(s, cutoff_rad_s, x)  # noqa: E731
    dt = float(s.t_s[1] - s.t_s[0])
    if not np.all(np.isnan(s.log_transverse_mps)):
        z = lp(np.nan_to_num(s.log_transverse_mps))
        z = z + trial.log_lag_s * np.gradient(z, dt)
        v_log = (z - log_offset_v_mps) / (1.0 + log_scale) - trial.log_lever_arm_m[0] * lp(s.r_rad_s)
        v = 0.5 * (lp(v) + v_log)
        dv = 0.5 * (lp(dv) + np.gradient(v_log, dt))
    stride = max(1, round(every_s / dt))
    trim = int(round(trim_s / dt))
    pick = slice(trim, len(s.t_s) - trim, stride)
    wind = {name: w[pick] for name, w in zip(("wind_north_mps", "wind_east_mps"), measured_wind(trial, lp))}
    return Signals(
        t_s=s.t_s[pick], north_m=lp(s.north_m)[pick], east_m=lp(s.east_m)[pick], heading_rad=lp(s.heading_rad)[pick],
        u=lp(u)[pick], v=lp(v)[pick], r=lp(s.r_rad_s)[pick], du=lp(du)[pick], dv=lp(dv)[pick],
        dr=lp(s.r_dot_rad_s2)[pick], roll=lp(s.roll_rad)[pick], rudder=lp(s.rudder_rad - rudder_offset_rad)[pick],
        rps=lp(s.rps)[pick], pitch=lp(s.pitch_ratio)[pick], torque=lp(s.torque_nm)[pick], **wind)


def measured_wind(trial: TrialData, lp) -> tuple[np.ndarray, ...]:
    """(north, east) of the true wind over ground (toward, m/s) from the anemometer, or () without one.

    The filter's formation (navfilter.core.filter.wind_input) on the low-passed signals: the levelled
    apparent air velocity h, its lag undone (h + tau h'), plus the sensor's ground velocity in body axes
    (R^T v_ground + r e_z x l, the roll-rate term is wave-band and low-passed away), turned to NED by the
    heading."""
    s = trial.smoothed
    if s.apparent_wind_x_mps is None:
        return ()
    dt = float(s.t_s[1] - s.t_s[0])
    tau = trial.anemometer_lag_s
    h_x, h_y = lp(s.apparent_wind_x_mps), lp(s.apparent_wind_y_mps)
    g_x, g_y = s.ground_velocity_at(trial.anemometer_lever_arm_m)
    w_x, w_y = h_x + tau * np.gradient(h_x, dt) + lp(g_x), h_y + tau * np.gradient(h_y, dt) + lp(g_y)
    heading = lp(s.heading_rad)
    ch, sh = np.cos(heading), np.sin(heading)
    return w_x * ch - w_y * sh, w_x * sh + w_y * ch


def concat(signals: list[Signals]) -> Signals:
    """One Signals of several trials end to end (the measured wind only if every trial has it)."""
    names = [n for n in Signals.__dataclass_fields__ if all(getattr(s, n) is not None for s in signals)]
    return Signals(**{name: np.concatenate([getattr(s, name) for s in signals]) for name in names})
