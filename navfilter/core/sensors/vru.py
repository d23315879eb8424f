"""Vertical reference unit: roll, pitch, heave with the acceleration-induced tilt error.

A gravity-referenced VRU aligns its vertical with the apparent gravity g - a. Horizontal
acceleration tilts that vertical; the unit's long internal time constant tau only filters it
(Wulder 1992 ch. 3.5, proposition 4). Body axes x fwd, y stbd, z down; phi + starboard down,
theta + bow up:

    tau e_phi'   + e_phi   = -atan(a_y / g)      (steady turn: a_y = u r)
    tau e_theta' + e_theta = +atan(a_x / g)
    phi_out = phi + e_phi + w,  theta_out = theta + e_theta + w,  heave_out = heave + w_h

Heave is the (wave) vertical displacement at the unit, + down inside navfilter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .common import TruthSample, body_to_ned, first_order_lag

GRAVITY_MPS2 = 9.80665


VRU_SENTENCES = ("PASHR", "TSS1")


@dataclass(frozen=True)
class VruParams:
    """Defaults: a mid-range VRU at the reference point (roll/pitch 0.05 deg, heave 5 cm or 5 %)."""

    source: str = "VR01"
    rate_hz: float = 10.0
    latency_s: float = 0.02
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    time_constant_s: float = 60.0
    angle_sigma_rad: float = math.radians(0.05)
    heave_sigma_m: float = 0.05
    sentence: str = "PASHR"

    def __post_init__(self):
        if self.sentence not in VRU_SENTENCES:
            raise ValueError(f"VRU sentence must be PASHR or TSS1, got {self.sentence!r}")


@dataclass(frozen=True)
class VruOutput:
    t_meas_s: float
    roll_rad: float
    pitch_rad: float
    heave_m: float
    heading_rad: float
    roll_error_rad: float  # the acceleration-induced part, kept for tests and truth logs
    pitch_error_rad: float


def tilt_error_target(accel_body_mps2) -> tuple[float, float]:
    """(-atan(a_y/g), +atan(a_x/g)): the tilt a perfect pendulum would read in steady acceleration."""
    return -math.atan(accel_body_mps2[1] / GRAVITY_MPS2), math.atan(accel_body_mps2[0] / GRAVITY_MPS2)


class VruSimulator:
    def __init__(self, params: VruParams, rng: np.random.Generator):
        self.params = params
        self._rng = rng
        self._last_t: float | None = None
        self._error = np.zeros(2)

    def sample(self, truth: TruthSample) -> VruOutput:
        p, rng = self.params, self._rng
        target = tilt_error_target(truth.accel_body_mps2)
        if self._last_t is None:
            self._error = np.array(target)
        else:
            dt = truth.t_s - self._last_t
            self._error = np.array([first_order_lag(self._error[i], target[i], dt, p.time_constant_s)
                                    for i in range(2)])
        self._last_t = truth.t_s
        rot = body_to_ned(truth.roll_rad, truth.pitch_rad, truth.heading_rad)
        heave = truth.down_m + float(rot[2] @ np.asarray(p.lever_arm_m, float))
        return VruOutput(
            t_meas_s=truth.t_s,
            roll_rad=truth.roll_rad + self._error[0] + p.angle_sigma_rad * rng.standard_normal(),
            pitch_rad=truth.pitch_rad + self._error[1] + p.angle_sigma_rad * rng.standard_normal(),
            heave_m=heave + p.heave_sigma_m * rng.standard_normal(),
            heading_rad=truth.heading_rad,
            roll_error_rad=float(self._error[0]),
            pitch_error_rad=float(self._error[1]),
        )
