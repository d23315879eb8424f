"""Failure detectors of a sensor that is alive but wrong: a frozen (stuck) value.

A gyrocompass that repeats one heading while the ship turns passes every check of a single measurement
(finite, in range, new time) and, through its own gate, pulls the estimate to a stale value; a covariance
reset of the lock-out would even re-accept it. It is caught against the filter's own rate of turn (driven by
the ROT and the model): identical values for ``min_s`` while the filter turns by ``turn_rad``, or identical
values for ``still_s`` while the ship moves (a live compass on a moving ship shows at least its wave yaw).
The run is kept in the filter state (a rewind repeats it); the verdict goes to health as a typed alert.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class FrozenOptions:
    min_s: float = 5.0  # a run of identical values at least this long (a slow compass repeats its value ~2 s) ...
    turn_rad: float = math.radians(2.0)  # ... while the filter turned this far (20 quanta of a 0.1 deg HDT)
    still_s: float = 30.0  # or identical this long ...
    moving_mps: float = 1.0  # ... while the ship moves at least this fast


def frozen(runs: dict, stream: tuple, value: float, t_s: float, rate_rad_s: float, speed_mps: float,
           options: FrozenOptions) -> bool:
    """Update the stream's run of identical values (in ``runs``: value, run start, last time, turn since)
    and say whether it is frozen."""
    run = runs.get(stream)
    if run is None or run[0] != value:
        runs[stream] = (value, t_s, t_s, 0.0)
        return False
    _, t0, t_prev, turn = run
    turn += rate_rad_s * (t_s - t_prev)
    runs[stream] = (value, t0, t_s, turn)
    duration = t_s - t0
    return (duration >= options.min_s and abs(turn) >= options.turn_rad) or \
        (duration >= options.still_s and speed_mps >= options.moving_mps)
