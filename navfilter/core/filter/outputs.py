"""The filter's outputs: the estimate published at each output-grid time, its mode, and events.

An estimate is built from the filter state alone (and the health's view of which devices deliver,
for the mode); building one changes nothing. Published north_m / east_m are about the output datum
(the first one), whatever the working datum (timeline.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navfilter.core.angles import wrap_pi
from navfilter.core.geodesy import Datum
from navfilter.core.sensors.suite import SensorSuite

from . import wind_input
from .health import HealthMonitor
from .options import FilterOptions
from .state import FilterState, S


@dataclass(frozen=True)
class Output:
    kind: str  # "state" | "event"
    t_s: float
    values: dict


def mode(health: HealthMonitor, primary: dict[str, str], last_fix_s: float, t_s: float) -> tuple[str, float]:
    """(mode, seconds since the last accepted GPS fix): full, dead_reckoning, no_heading, model_only."""
    gps = health.available("position", t_s, primary.get("gps"))
    heading = health.available("heading", t_s, primary.get("gyrocompass"))
    if gps:
        name = "full" if heading else "no_heading"
    else:
        name = "dead_reckoning" if heading else "model_only"
    return name, t_s - last_fix_s


class EstimateBuilder:
    def __init__(self, options: FilterOptions, suite: SensorSuite, health: HealthMonitor, primary: dict[str, str],
                 output_datum: Datum):
        self.wave_yaw_sigma_rad = options.noise.wave_yaw_sigma_rad
        self.anemometer = suite.anemometer is not None
        self.health, self.primary, self.output_datum = health, primary, output_datum

    def estimate(self, st: FilterState, datum: Datum) -> Output:
        """The estimate at the fused time (on Python floats: the same values as numpy's scalars, cheaper)."""
        x, t = st.x.tolist(), st.t_s
        sd = np.sqrt(st.p.diagonal()).tolist()
        mode_name, since_fix = mode(self.health, self.primary, st.last_fix_s, t)
        lat, lon, _ = datum.to_geodetic(x[S.NORTH], x[S.EAST], 0.0)
        north, east = x[S.NORTH], x[S.EAST]
        if datum is not self.output_datum:
            north, east = (float(c) for c in self.output_datum.to_ned(lat, lon, 0.0)[:2])
        ch, sh = math.cos(x[S.HEADING]), math.sin(x[S.HEADING])
        v_n = x[S.U] * ch - x[S.V] * sh + x[S.CURRENT_N]
        v_e = x[S.U] * sh + x[S.V] * ch + x[S.CURRENT_E]
        e = st.vru.estimate
        values = {
            "lat_rad": lat, "lon_rad": lon, "north_m": north, "east_m": east,
            "heading_rad": x[S.HEADING], "sog_mps": math.hypot(v_n, v_e), "cog_rad": math.atan2(v_e, v_n),
            "u_mps": x[S.U], "v_mps": x[S.V], "r_radps": x[S.R],
            "heading_total_rad": wrap_pi(x[S.HEADING] + x[S.WAVE_YAW]),
            "r_total_radps": x[S.R] + x[S.WAVE_YAW_RATE], "wave_yaw_rad": x[S.WAVE_YAW],
            "wave_yaw_sigma_rad": self.wave_yaw_sigma_rad * math.sqrt(st.inputs.wave_variance_scale),
            "current_n_mps": x[S.CURRENT_N], "current_e_mps": x[S.CURRENT_E],
            "roll_rad": e.roll_rad, "pitch_rad": e.pitch_rad, "heave_m": e.heave_m,
            "sigma_north_m": sd[S.NORTH], "sigma_east_m": sd[S.EAST],
            "sigma_heading_rad": sd[S.HEADING], "sigma_u_mps": sd[S.U], "sigma_v_mps": sd[S.V],
            "sigma_r_radps": sd[S.R], "sigma_current_mps": math.hypot(sd[S.CURRENT_N], sd[S.CURRENT_E]),
            "mode": mode_name, "time_since_fix_s": since_fix,
            "process_model": "model" if st.model_based else "kinematic",
            "gps_bias_n_m": x[S.GPS_BIAS_N], "gps_bias_e_m": x[S.GPS_BIAS_E],
            "gyro_error_rad": x[S.GYRO_BIAS] + x[S.GYRO_LOOP], "log_scale": x[S.LOG_SCALE],
            "log_offset_u_mps": x[S.LOG_OFFSET_U], "rudder_offset_rad": x[S.RUDDER_OFFSET],
        }
        if self.anemometer:
            values.update(wind_input.wind_values(st.inputs))
        return Output("state", t, values)
