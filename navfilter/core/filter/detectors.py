"""Failure detectors of a sensor that is alive but wrong: a frozen (stuck) value.

A gyrocompass that repeats one heading while the ship turns passes every check of a single measurement
(finite, in range, new time) and, through its own gate, pulls the estimate to a stale value; a covariance
reset of the lock-out would even re-accept it. It is caught against the filter's own rate of turn (driven by
the ROT and the model): identical values for ``min_s`` while the filter turns by ``turn_rad``, or identical
values for ``still_s`` while the ship moves (a live compass on a moving ship shows at least its wave yaw).
The run is kept in the filter state (a rewind repeats it); the verdict goes to health as a typed alert.

A frozen heading condemns the device, not only the one sentence: a gyrocompass's ROT comes from the same
sensing element and follow-up, and a stuck unit typically holds ROT at its last value (often 0). Left in,
that false rate holds the filter's turn at zero. So a ROT of the same source that also repeats one value
(``repeating``) is refused while the heading stays frozen (``device_frozen``), and the heading is
dead-reckoned from the ship model and GPS; a ROT that stays alive (its values move) is still fused.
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
    device_age_s: float = 2.0  # a frozen heading this recent condemns the same source's ROT (the heading timeout)


def frozen(runs: dict, stream: tuple, value: float, t_s: float, rate_rad_s: float, speed_mps: float,
           options: FrozenOptions) -> bool:
    """Update the stream's run of identical values (in ``runs``: value, run start, last time, turn since)
    and say whether it is frozen."""
    run = runs.get(stream)
    if run is None or run[0] != value:
        runs[stream] = (value, t_s, t_s, 0.0, False)
        return False
    _, t0, t_prev, turn, _ = run
    turn += rate_rad_s * (t_s - t_prev)
    duration = t_s - t0
    verdict = (duration >= options.min_s and abs(turn) >= options.turn_rad) or \
        (duration >= options.still_s and speed_mps >= options.moving_mps)
    runs[stream] = (value, t0, t_s, turn, verdict)
    return verdict


def repeating(runs: dict, stream: tuple, value: float, t_s: float) -> float:
    """Seconds the stream has repeated ``value`` (0 at a new value); the run is kept in ``runs``."""
    run = runs.get(stream)
    if run is None or run[0] != value:
        runs[stream] = (value, t_s, t_s, 0.0, False)
        return 0.0
    runs[stream] = (value, run[1], t_s, 0.0, False)
    return t_s - run[1]


def device_frozen(runs: dict, stream: tuple, t_s: float, max_age_s: float) -> bool:
    """Whether ``stream`` (the device's heading) was judged frozen at its latest reading, at most
    ``max_age_s`` before ``t_s`` (a compass that went silent after freezing is the time-out's case)."""
    run = runs.get(stream)
    return run is not None and run[4] and 0.0 <= t_s - run[2] <= max_age_s
