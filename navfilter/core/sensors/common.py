"""Shared pieces of the sensor models: attitude rotation, lever arms, lags, the ground-truth sample.

Rotation body -> NED (Fossen 2021 eq. 2.18, zyx convention): R = Rz(psi) Ry(theta) Rx(phi).
A point at body offset l (x fwd, y stbd, z down, metres from the reference point) sits at
p_ref + R l and moves with v_ref + R (omega x l), omega = [p, q, r] the body angular rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TruthSample:
    """The true state of the ship at one instant, total motion (manoeuvring + first-order waves).

    Positions are of the ship's reference point (midships, centreline, waterline) in NED about the
    datum; ``velocity_ned_mps`` is over ground; ``water_velocity_body_mps`` is the ship's velocity
    relative to the water (u, v; current removed) including the wave-induced motion, minus the wave
    orbital velocity at the speed-log depth; ``accel_body_mps2`` is the reference point's
    acceleration over ground in body axes (no gravity). ``wind_*`` is the true wind over ground.
    """

    t_s: float
    north_m: float
    east_m: float
    down_m: float
    lat_rad: float
    lon_rad: float
    heading_rad: float
    roll_rad: float
    pitch_rad: float
    velocity_ned_mps: tuple[float, float, float]
    rate_body_rad_s: tuple[float, float, float]
    accel_body_mps2: tuple[float, float, float]
    water_velocity_body_mps: tuple[float, float]
    rudder_rad: float
    rps: float
    pitch_ratio: float
    torque_nm: float
    wind_speed_mps: float = 0.0  # true wind at the masthead height (the simulator's 10 m wind), m/s
    wind_from_rad: float = 0.0  # direction it comes from, clockwise from north


def body_to_ned(roll_rad: float, pitch_rad: float, heading_rad: float) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi), Fossen (2021) eq. 2.18."""
    cf, sf = math.cos(roll_rad), math.sin(roll_rad)
    ct, st = math.cos(pitch_rad), math.sin(pitch_rad)
    cp, sp = math.cos(heading_rad), math.sin(heading_rad)
    return np.array([
        [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
        [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
        [-st, ct * sf, ct * cf],
    ])


def lever_arm_position(truth: TruthSample, lever_arm_m) -> np.ndarray:
    """NED position of a body-fixed point: p_ref + R l."""
    rot = body_to_ned(truth.roll_rad, truth.pitch_rad, truth.heading_rad)
    return np.array([truth.north_m, truth.east_m, truth.down_m]) + rot @ np.asarray(lever_arm_m, float)


def lever_arm_velocity_body(truth: TruthSample, lever_arm_m) -> np.ndarray:
    """omega x l: the extra body-axis velocity of a point l away from the reference point."""
    return np.cross(np.asarray(truth.rate_body_rad_s, float), np.asarray(lever_arm_m, float))


def first_order_lag(previous: float, target: float, dt_s: float, time_constant_s: float) -> float:
    """Exact step of tau y' + y = target with target held over dt: y + (target - y)(1 - e^{-dt/tau})."""
    if time_constant_s <= 0.0:
        return target
    return previous + (target - previous) * (1.0 - math.exp(-dt_s / time_constant_s))


class LaggedVector:
    """A vector signal through the first-order lag of :func:`first_order_lag`, component by component;
    the first sample passes unlagged (a device switched on long ago has settled)."""

    def __init__(self, time_constant_s: float):
        self.time_constant_s = time_constant_s
        self._t_s: float | None = None
        self.value: np.ndarray | None = None

    def step(self, t_s: float, target: np.ndarray) -> np.ndarray:
        if self._t_s is None:
            self.value = np.array(target, dtype=float)
        else:
            dt = t_s - self._t_s
            self.value = np.array([first_order_lag(self.value[i], target[i], dt, self.time_constant_s)
                                   for i in range(len(target))])
        self._t_s = t_s
        return self.value


def quantise(value: float, step: float) -> float:
    """Round to the device's output resolution (step <= 0: no quantisation)."""
    return round(value / step) * step if step > 0.0 else value
