"""Masthead anemometer: the apparent wind at the sensor, with scale, offset, flow distortion, lag, noise.

Device model (a cup-and-vane or ultrasonic sensor in the ship's deck plane; angles as in
:mod:`navfilter.core.disturbances.wind`: the direction the air comes FROM, relative to the bow,
+ from starboard, in (-pi, pi]):

    w      = -V_W [cos beta_W, sin beta_W, 0]           true wind over ground (NED velocity it blows toward;
                                                         beta_W the direction it comes from)
    v_s    = v_ref + R (omega x l)                      the sensor's velocity over ground (lever arm l: a
                                                         masthead 12 m up has z = -12, so roll rate moves it)
    a      = (R^T (w - v_s))[x, y]                      apparent air velocity in the sensor's plane (roll and
                                                         pitch tilt that plane)
    a_lag  = lag_tau(a)                                  vane / cup inertia and internal averaging, on the vector
    V_out  = (1 + k)(1 + k_fd cos g) |a_lag| + w_V       scale k, mast flow distortion k_fd (speed-up over the
    g_out  = atan2(-a_lag_y, -a_lag_x) + b_g + w_g       bow, shadow from astern), angle offset b_g, white noise

The simulator's wind is the 10 m wind of :class:`~navfilter.core.disturbances.wind.GustyWind`; the
masthead sits near that height, so no wind profile is applied. Output: MWV, reference R (relative).

Filter side: :func:`level_air_velocity` undoes the tilt, :func:`apparent_air_velocity` turns a reading
into the air-velocity vector, and :func:`sensor_velocity_body` is the sensor's own motion from the
filter state; the filter forms the true wind from these (``navfilter.core.filter.wind_input``). The
filter does not estimate the device's scale, offset or flow distortion: they are part of the error
budget of the wind load (docs/tuning.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navfilter.core.angles import wrap_pi

from .common import LaggedVector, TruthSample, body_to_ned, lever_arm_velocity_body


SPEED_UNITS = ("N", "M", "K")  # MWV speed units: knots, m/s, km/h


@dataclass(frozen=True)
class AnemometerParams:
    """Defaults: a masthead cup-and-vane anemometer 12 m above the waterline, MWV at 1 Hz in knots."""

    source: str = "WI01"
    talker: str = "WI"
    rate_hz: float = 1.0
    latency_s: float = 0.1
    lever_arm_m: tuple[float, float, float] = (-2.0, 0.0, -12.0)
    speed_scale: float = 0.03
    speed_sigma_mps: float = 0.1
    speed_sigma_fraction: float = 0.02
    angle_offset_rad: float = math.radians(2.0)
    angle_sigma_rad: float = math.radians(2.0)
    smoothing_tau_s: float = 2.0
    flow_distortion: float = 0.0
    speed_units: str = "N"  # MWV speed units: N (knots), M (m/s) or K (km/h)

    def __post_init__(self):
        if self.speed_units not in SPEED_UNITS:
            raise ValueError(f"anemometer speed_units must be N, M or K, got {self.speed_units!r}")
        if self.smoothing_tau_s < 0.0 or self.rate_hz <= 0.0:
            raise ValueError("anemometer smoothing_tau_s must be >= 0 and rate_hz > 0")


@dataclass(frozen=True)
class AnemometerOutput:
    t_meas_s: float
    speed_mps: float  # apparent (relative) wind speed
    angle_rad: float  # apparent wind angle it comes FROM, relative to the bow, + starboard, (-pi, pi]


def true_wind_ned(speed_mps: float, from_rad: float) -> np.ndarray:
    """[north, east, 0] velocity of a wind of ``speed_mps`` coming from ``from_rad`` (clockwise from north)."""
    return -speed_mps * np.array([math.cos(from_rad), math.sin(from_rad), 0.0])


def true_wind_speed_from(north_mps: float, east_mps: float) -> tuple[float, float]:
    """(speed, direction it comes FROM) of a wind blowing toward [north, east]: the inverse of true_wind_ned."""
    return math.hypot(north_mps, east_mps), math.atan2(-east_mps, -north_mps)


def apparent_air_velocity(speed_mps: float, angle_rad: float) -> tuple[float, float]:
    """(a_x, a_y): the air velocity relative to the sensor (toward) of an apparent wind (speed, angle from)."""
    return -speed_mps * math.cos(angle_rad), -speed_mps * math.sin(angle_rad)


def apparent_wind(a_x: float, a_y: float) -> tuple[float, float]:
    """(speed, angle it comes from) of an air velocity (a_x, a_y) relative to the sensor."""
    return math.hypot(a_x, a_y), wrap_pi(math.atan2(-a_y, -a_x))


class AnemometerSimulator:
    def __init__(self, params: AnemometerParams, rng: np.random.Generator):
        self.params = params
        self._rng = rng
        self._lag = LaggedVector(params.smoothing_tau_s)

    def air_velocity_at_sensor(self, truth: TruthSample) -> np.ndarray:
        """(a_x, a_y): the apparent air velocity in the sensor's plane (module docstring), before the errors."""
        rot = body_to_ned(truth.roll_rad, truth.pitch_rad, truth.heading_rad)
        lever = lever_arm_velocity_body(truth, self.params.lever_arm_m)
        sensor = np.asarray(truth.velocity_ned_mps, float) + rot @ lever
        air = true_wind_ned(truth.wind_speed_mps, truth.wind_from_rad) - sensor
        return (rot.T @ air)[:2]

    def sample(self, truth: TruthSample) -> AnemometerOutput:
        p, rng = self.params, self._rng
        target = self.air_velocity_at_sensor(truth)
        lagged = self._lag.step(truth.t_s, target)
        speed, angle = apparent_wind(float(lagged[0]), float(lagged[1]))
        speed *= (1.0 + p.speed_scale) * (1.0 + p.flow_distortion * math.cos(angle))
        speed += math.hypot(p.speed_sigma_mps, p.speed_sigma_fraction * speed) * rng.standard_normal()
        angle = wrap_pi(angle + p.angle_offset_rad + p.angle_sigma_rad * rng.standard_normal())
        return AnemometerOutput(truth.t_s, max(speed, 0.0), angle)


def level_air_velocity(a_x: float, a_y: float, roll_rad: float, pitch_rad: float) -> tuple[float, float]:
    """Filter side: the horizontal air velocity (heading-level axes) whose components in the tilted sensor
    plane are (a_x, a_y). For a horizontal vector h, (R^T h)[x, y] = (cos(theta) h_1,
    cos(phi) h_2 + sin(phi) sin(theta) h_1) with R = Rz Ry Rx; this inverts it."""
    h_1 = a_x / math.cos(pitch_rad)
    return h_1, (a_y - math.sin(roll_rad) * math.sin(pitch_rad) * h_1) / math.cos(roll_rad)


def sensor_velocity_body(params: AnemometerParams, u_ground: float, v_ground: float, yaw_rate: float,
                         roll_rate: float) -> tuple[float, float]:
    """Filter side: the sensor's velocity over ground in body axes, [u_g, v_g] + (omega x l)[x, y] with
    omega = [p, 0, r] (the filter has no pitch rate; at sea it is a few tenths of the roll rate)."""
    lx, ly, lz = params.lever_arm_m
    return u_ground - yaw_rate * ly, v_ground + yaw_rate * lx - roll_rate * lz


def speed_noise_variance(params: AnemometerParams, speed_mps: float) -> float:
    """Variance of one reading's white speed noise (m/s)^2."""
    return params.speed_sigma_mps**2 + (params.speed_sigma_fraction * speed_mps) ** 2
