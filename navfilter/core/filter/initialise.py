"""Initialisation (Wulder 7.3.2.3): the filter starts from the first valid position and heading, with a wide
covariance; speed and rate of turn are taken from the first log or GPS velocity and ROT seen before."""

from __future__ import annotations

import math

import numpy as np

from navfilter.core.geodesy import Datum
from navfilter.core.measurement import Measurement
from navfilter.core.ship.params import ShipParams

from .options import FilterOptions
from .outputs import Output
from .state import N_STATES, FilterState, S


class Initialiser:
    def __init__(self, ship: ShipParams, options: FilterOptions):
        self.ship, self.options = ship, options
        self._seen: dict[str, Measurement] = {}  # the latest filtered measurement of each kind before the start

    def offer(self, st: FilterState, m: Measurement, datum: Datum, outputs: list[Output]) -> bool:
        """Take ``m`` as a candidate; once a position and a heading are in, start ``st`` at ``m``'s time (x, P,
        t_s, the alignment's start, the output grid, the last fix) and return True."""
        seen = self._seen
        seen[m.kind.value] = m
        if "position" not in seen or "heading" not in seen:
            return False
        pos, heading = seen["position"], seen["heading"]
        north, east, _ = datum.to_ned(pos.values["lat_rad"], pos.values["lon_rad"], 0.0)
        x = np.zeros(N_STATES)
        x[S.NORTH], x[S.EAST], x[S.HEADING] = float(north), float(east), heading.values["heading_rad"]
        if "water_speed" in seen:
            x[S.U] = seen["water_speed"].values["long_mps"]
        elif "ground_velocity" in seen:
            x[S.U] = seen["ground_velocity"].values["sog_mps"]
        if "rate_of_turn" in seen:
            x[S.R] = seen["rate_of_turn"].values["rate_rad_s"]
        for name, value in (self.options.initial_state or {}).items():
            x[getattr(S, name.upper())] += value
        st.x, st.p, st.t_s = x, np.diag(self._initial_variance("water_speed" in seen or "ground_velocity" in seen)), \
            m.t_meas_s
        st.t_initialised = m.t_meas_s
        period = self.options.output_period_s
        st.next_output_s = math.ceil(m.t_meas_s / period - 1e-9) * period
        st.last_fix_s = pos.t_meas_s
        outputs.append(Output("event", m.t_meas_s, {"event": "initialised", "north_m": float(x[S.NORTH]),
                                                    "east_m": float(x[S.EAST]), "heading_rad": float(x[S.HEADING]),
                                                    "u_mps": float(x[S.U])}))
        return True

    def _initial_variance(self, speed_seen: bool) -> np.ndarray:
        sig = self.options.initial_sigma
        var = np.zeros(N_STATES)
        var[[S.NORTH, S.EAST]] = sig["position_m"] ** 2
        var[S.HEADING] = sig["heading_rad"] ** 2
        var[[S.U, S.V]] = sig["velocity_mps"] ** 2
        if not speed_seen:
            # no speed seen yet (u starts at 0): anywhere in the ship's envelope, up to twice its service speed (the
            # model's plausibility limit), so a ship under way passes the gates of its first log and GPS velocity
            var[S.U] = max(var[S.U], (2.0 * self.ship.service_speed_mps) ** 2)
        var[S.R] = sig["rate_rad_s"] ** 2
        var[[S.CURRENT_N, S.CURRENT_E]] = sig["current_mps"] ** 2
        var[[S.GPS_BIAS_N, S.GPS_BIAS_E]] = sig["gps_bias_m"] ** 2
        var[S.GYRO_BIAS] = sig["gyro_bias_rad"] ** 2
        var[S.GYRO_LOOP] = sig["gyro_loop_rad"] ** 2
        var[S.GYRO_LOOP_RATE] = (sig["gyro_loop_rad"] * 2 * math.pi / 5064.0) ** 2
        var[S.LOG_SCALE] = sig["log_scale"] ** 2
        var[[S.LOG_OFFSET_U, S.LOG_OFFSET_V]] = sig["log_offset_mps"] ** 2
        var[S.RUDDER_OFFSET] = sig["rudder_offset_rad"] ** 2
        noise = self.options.noise
        var[S.FORCE_U] = noise.force_surge_sigma_mps2**2
        var[S.FORCE_V] = noise.force_sway_sigma_mps2**2
        var[S.FORCE_R] = noise.force_yaw_sigma_rad_s2**2
        var[S.WAVE_YAW] = noise.wave_yaw_sigma_rad**2
        var[S.WAVE_YAW_RATE] = (noise.wave_yaw_omega_rad_s * noise.wave_yaw_sigma_rad) ** 2
        return var
