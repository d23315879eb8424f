"""Gyrocompass: speed error, ballistic deflection through the damped Schuler loop, lag, quantisation.

Device model (Wulder 1992 ch. 3.3; Gelb 1974 ch. 6 for the Schuler-tuned north-seeking loop):

    e_ss  = -atan(V_N / (R_e Omega cos(lat)))         steady speed error (0 if the compass corrects it)
    e     = b + k_b e_ss + x                          k_b: fraction deflected ballistically at once
    x'' + 2 zeta w0 x' + w0^2 x = w0^2 (1 - k_b) e_ss  the rest settles through the damped loop,
                                                      w0 = 2 pi / T_schuler (T ≈ 84.4 min)
    psi_out = Q_0.1deg(lag_tau(psi + e) + w)          follow-up lag, white noise, 0.1 deg steps

so in steady motion e -> b + e_ss, and every change of northward speed (acceleration, course
change) leaves a slowly decaying ballistic transient. ROT: r through the same lag, plus noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navfilter.core.angles import wrap_2pi, wrap_pi
from navfilter.core.geodesy import EARTH_RADIUS_M, EARTH_RATE_RAD_S

from .common import TruthSample, quantise


@dataclass(frozen=True)
class GyrocompassParams:
    """Defaults: a marine gyrocompass without speed/latitude correction (IMO A.424)."""

    source: str = "HE01"
    talker: str = "HE"
    rate_hz: float = 5.0
    latency_s: float = 0.02
    speed_corrected: bool = False
    bias_rad: float = math.radians(0.1)
    schuler_period_s: float = 5064.0
    damping_ratio: float = 0.5
    ballistic_fraction: float = 0.8
    follow_up_tau_s: float = 0.3
    white_sigma_rad: float = math.radians(0.02)
    resolution_rad: float = math.radians(0.1)
    rot_sigma_rad_s: float = math.radians(0.5) / 60.0
    rot_resolution_rad_s: float = math.radians(0.1) / 60.0


@dataclass(frozen=True)
class GyroOutput:
    t_meas_s: float
    heading_rad: float
    rate_of_turn_rad_s: float


def steady_speed_error_rad(north_speed_mps: float, lat_rad: float) -> float:
    """e_ss = -atan(V_N / (R_e Omega cos(lat))): ≈ -1 deg at 10 kn north at 52 deg N."""
    return -math.atan(north_speed_mps / (EARTH_RADIUS_M * EARTH_RATE_RAD_S * math.cos(lat_rad)))


class GyrocompassSimulator:
    def __init__(self, params: GyrocompassParams, rng: np.random.Generator):
        self.params = params
        self._rng = rng
        self._last_t: float | None = None
        self._loop = np.zeros(2)  # x, x'
        self._heading_lagged = 0.0
        self._rate_lagged = 0.0
        self._target = 0.0  # the lag's inputs at the previous sample (set by every sample)
        self._rate = 0.0
        self._error = 0.0

    @property
    def error_rad(self) -> float:
        """Current compass error e (before lag and noise) — for tests and truth logs."""
        return self._error

    def _speed_error(self, truth: TruthSample) -> float:
        if self.params.speed_corrected:
            return 0.0
        return steady_speed_error_rad(truth.velocity_ned_mps[0], truth.lat_rad)

    def sample(self, truth: TruthSample) -> GyroOutput:
        p, rng = self.params, self._rng
        e_ss = self._speed_error(truth)
        if self._last_t is None:  # a compass switched on long ago has settled
            self._loop[:] = ((1.0 - p.ballistic_fraction) * e_ss, 0.0)
            self._heading_lagged = truth.heading_rad + p.bias_rad + e_ss
            self._rate_lagged = truth.rate_body_rad_s[2]
            dt = 0.0
        else:
            dt = truth.t_s - self._last_t
        self._last_t = truth.t_s
        w0 = 2.0 * math.pi / p.schuler_period_s
        x, xd = self._loop
        xdd = w0 * w0 * ((1.0 - p.ballistic_fraction) * e_ss - x) - 2.0 * p.damping_ratio * w0 * xd
        xd += xdd * dt  # semi-implicit Euler: w0 dt ~ 1e-4, exact to plotting precision
        x += xd * dt
        self._loop[:] = (x, xd)
        self._error = p.bias_rad + p.ballistic_fraction * e_ss + x
        target, rate_in = truth.heading_rad + self._error, truth.rate_body_rad_s[2]
        if dt > 0.0:
            tau = p.follow_up_tau_s
            self._heading_lagged = wrap_pi(target + follow_up_offset(
                wrap_pi(self._heading_lagged - self._target), wrap_pi(target - self._target), dt, tau))
            self._rate_lagged = rate_in + follow_up_offset(self._rate_lagged - self._rate, rate_in - self._rate,
                                                           dt, tau)
        self._target, self._rate = target, rate_in
        heading = quantise(wrap_2pi(self._heading_lagged + p.white_sigma_rad * rng.standard_normal()),
                           p.resolution_rad)
        rate = quantise(self._rate_lagged + p.rot_sigma_rad_s * rng.standard_normal(), p.rot_resolution_rad_s)
        return GyroOutput(truth.t_s, wrap_pi(heading), rate)


def follow_up_offset(offset: float, change: float, dt: float, tau: float) -> float:
    """y_k - x_k of the follow-up lag tau y' = x - y over one sample interval dt, its input ramped linearly
    from x_{k-1} to x_k (first-order hold, exact): y_k - x_k = e^{-dt/tau} (y_{k-1} - x_{k-1})
    - tau (x_k - x_{k-1})/dt (1 - e^{-dt/tau}), with offset = y_{k-1} - x_{k-1} and change = x_k - x_{k-1}.

    The compass's follow-up is continuous: its output sampled at any rate lags a turn by tau r (on a
    ramp, exactly), which is what the filter's measurement model assumes (updates: psi - tau r)."""
    if tau <= 0.0:
        return 0.0
    decay = math.exp(-dt / tau)
    return decay * offset - tau * change / dt * (1.0 - decay)


def speed_error_gradient(north_speed_mps: float, lat_rad: float) -> float:
    """d e_ss / d V_N of :func:`steady_speed_error_rad`."""
    c = EARTH_RADIUS_M * EARTH_RATE_RAD_S * math.cos(lat_rad)
    return -1.0 / (c * (1.0 + (north_speed_mps / c) ** 2))


def loop_matrix(params: GyrocompassParams) -> np.ndarray:
    """Filter side: d/dt [x, x'] = M [x, x'] + [0, w0^2 (1 - k_b)] e_ss — the same loop the simulator runs."""
    w0 = 2.0 * math.pi / params.schuler_period_s
    return np.array([[0.0, 1.0], [-w0 * w0, -2.0 * params.damping_ratio * w0]])


def loop_drive_gain(params: GyrocompassParams) -> float:
    """w0^2 (1 - k_b): how the steady speed error drives the loop (0 when the compass corrects it)."""
    if params.speed_corrected:
        return 0.0
    return (2.0 * math.pi / params.schuler_period_s) ** 2 * (1.0 - params.ballistic_fraction)


def heading_noise_variance(params: GyrocompassParams) -> float:
    """White noise plus the quantisation step's uniform variance (step^2 / 12)."""
    return params.white_sigma_rad**2 + params.resolution_rad**2 / 12.0


def rate_noise_variance(params: GyrocompassParams) -> float:
    return params.rot_sigma_rad_s**2 + params.rot_resolution_rad_s**2 / 12.0
