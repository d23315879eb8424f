"""Speed log (electromagnetic or Doppler): water velocity at the sensor, scale, offset, lag, noise.

Device model (Wulder 1992 ch. 3.4):

    u_s = u_w - y_s r + z_s q,   v_s = v_w + x_s r - z_s p      lever arm l_s = (x_s, y_s, z_s)
    z   = lag_tau((1 + k) [u_s, v_s] + b) + w                   scale k, offset b, internal smoothing

u_w, v_w is the ship's velocity through the water including its wave-induced motion minus the
wave orbital velocity at the sensor depth — the coloured wave-band noise of a hull-mounted log.
``kind`` "VBW" reports both axes (dual-axis); "VHW" only the longitudinal one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .common import LaggedVector, TruthSample, lever_arm_velocity_body


SPEED_LOG_KINDS = ("VBW", "VHW")  # dual-axis (VBW) or longitudinal only (VHW)


@dataclass(frozen=True)
class SpeedLogParams:
    """Defaults: a dual-axis EM log 15 m forward of midships, 2.2 m below the waterline."""

    source: str = "VW01"
    talker: str = "VW"
    kind: str = "VBW"
    rate_hz: float = 1.0
    latency_s: float = 0.02
    lever_arm_m: tuple[float, float, float] = (15.0, 0.0, 2.2)
    scale_factor: float = 0.02
    offset_mps: tuple[float, float] = (0.05, 0.0)
    smoothing_tau_s: float = 3.0
    white_sigma_mps: float = 0.03

    def __post_init__(self):
        if self.kind not in SPEED_LOG_KINDS:
            raise ValueError(f"speed log kind must be VBW or VHW, got {self.kind!r}")


@dataclass(frozen=True)
class SpeedLogOutput:
    t_meas_s: float
    longitudinal_mps: float
    transverse_mps: float | None  # None for a single-axis (VHW) log


class SpeedLogSimulator:
    def __init__(self, params: SpeedLogParams, rng: np.random.Generator):
        self.params = params
        self._rng = rng
        self._lag = LaggedVector(params.smoothing_tau_s)

    def sensor_water_velocity(self, truth: TruthSample) -> np.ndarray:
        """[u_s, v_s]: the water velocity past the sensor, in body axes (before the device's errors)."""
        return np.asarray(truth.water_velocity_body_mps) + lever_arm_velocity_body(truth, self.params.lever_arm_m)[:2]

    def sample(self, truth: TruthSample) -> SpeedLogOutput:
        p, rng = self.params, self._rng
        target = (1.0 + p.scale_factor) * self.sensor_water_velocity(truth) + np.asarray(p.offset_mps)
        lagged = self._lag.step(truth.t_s, target)
        noisy = lagged + p.white_sigma_mps * rng.standard_normal(2)
        transverse = float(noisy[1]) if p.kind == "VBW" else None
        return SpeedLogOutput(truth.t_s, float(noisy[0]), transverse)
