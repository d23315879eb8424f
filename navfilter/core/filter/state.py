"""The filter's state index and held inputs: defined once, here.

``S`` numbers the state vector x (model.py's docstring says what each state is). Its first six
entries are the ship model's own states in ``inoue.ShipState`` order (north, east, heading, u, v, r):
the process model copies the ship Jacobian's 6x6 block straight into the filter's, so that order is
asserted here, not assumed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from navfilter.core.ship.inoue import ShipState
from navfilter.core.ship.params import ShipParams


class S:
    """Indices into the state vector. Plain ints, not an IntEnum: on Python 3.11 every look-up of an enum
    member goes through the enum metaclass (~0.1 us), and the model reads ~60 of them per derivative."""

    NORTH = 0
    EAST = 1
    HEADING = 2
    U = 3
    V = 4
    R = 5
    CURRENT_N = 6
    CURRENT_E = 7
    GPS_BIAS_N = 8
    GPS_BIAS_E = 9
    GYRO_BIAS = 10
    GYRO_LOOP = 11
    GYRO_LOOP_RATE = 12
    LOG_SCALE = 13
    LOG_OFFSET_U = 14
    LOG_OFFSET_V = 15
    RUDDER_OFFSET = 16
    FORCE_U = 17
    FORCE_V = 18
    FORCE_R = 19
    WAVE_YAW = 20
    WAVE_YAW_RATE = 21


N_STATES = sum(1 for name in vars(S) if name.isupper())
STATE_GROUPS = {
    "position": (S.NORTH, S.EAST),
    "heading": (S.HEADING,),
    "velocity": (S.U, S.V),
    "rate_of_turn": (S.R,),
    "current": (S.CURRENT_N, S.CURRENT_E),
}


assert all(getattr(S, n.name) == n.value for n in ShipState if n.value < 6), "S must start in ShipState order"
SHIP_BLOCK = 6
"""The first SHIP_BLOCK states are the ship model's (ShipState order)."""


@dataclass
class Inputs:
    """Held control inputs (zero-order hold of the last measurement) and the VRU's roll."""

    rudder_rad: float | None = None
    rps: float | None = None
    pitch_ratio: float | None = None
    torque_nm: float | None = None
    roll_lf_rad: float = 0.0
    wave_variance_scale: float = 1.0  # adapted wave-yaw variance / the nominal (from the ROT innovations)
    t_rudder_s: float = -math.inf
    t_propulsion_s: float = -math.inf
    # true wind over ground from the anemometer (wind_input): NED air velocity (toward), m/s, held
    wind_n_mps: float = 0.0
    wind_e_mps: float = 0.0
    t_wind_s: float = -math.inf
    wind_active: bool = False  # its load is in the model (the navigator switches this)
    wind_folded: bool = False  # its last load went into the force states when it went stale

    def complete(self, ship: ShipParams, t_s: float, max_age_s: float) -> bool:
        fresh = t_s - self.t_rudder_s <= max_age_s and t_s - self.t_propulsion_s <= max_age_s
        if ship.propulsion.model == "I":
            return fresh and self.rudder_rad is not None and self.rps is not None
        return fresh and self.rudder_rad is not None and self.pitch_ratio is not None and self.torque_nm is not None
