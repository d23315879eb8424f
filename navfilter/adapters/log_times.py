"""Times of the lines of an NMEA 0183 log from its time anchors (used by navfilter.adapters.logs).

NMEA 0183 lines get a line time, then t_arrival_s = line time and t_meas_s = the sentence's own UTC
(GNSS fix time) when it has one, else the line time. Line times come from anchors:

1. If any line has a TAG ``c:`` time, the anchors are those TAG times (and t_meas_s is the
   TAG time or the line time: the TAG clock is the only clock).
2. Otherwise the anchors are the GNSS UTC fields: RMC (date and time) and ZDA (date, time)
   are dated; GGA, GLL, GST and PASHR (time of day) take the date of the last dated sentence
   before them, or the first date in the file for those before it, moved by a day when their
   time of day is more than 12 h from that dated sentence's (midnight). Without any date in
   the file there is no anchor.
3. Anchors are taken in line order and kept only when later than the last kept one: each
   kept anchor is the first line of a new GNSS epoch, later sentences of the same epoch do
   not hold the clock back and a time going backwards is dropped.
4. A line i between kept anchors (i0, t0) and (i1, t1) gets t0 + (t1 - t0)(i - i0)/(i1 - i0):
   lines are assumed evenly spaced in time between two epochs. Before the first and after
   the last anchor, the median seconds per line between kept anchors extrapolates.

So line times never decrease, and in GNSS-timed logs t_meas_s <= t_arrival_s.

``time_info`` maps a line index to (TAG time or None, UTC time of day s or None, date or None).
"""

from __future__ import annotations

import datetime
import statistics

import numpy as np

_HALF_DAY_S = 43200.0


def line_and_fix_times(n_lines: int, time_info: dict[int, tuple]) -> tuple[list[float] | None, dict[int, float]]:
    """(time of every line or None without anchors, fix time per line index that has one): steps 1-4."""
    tag_anchors = [(index, info[0]) for index, info in time_info.items() if info[0] is not None]
    fixes = dict(tag_anchors) if tag_anchors else _gnss_fix_times(time_info)
    return interpolate_line_times(n_lines, list(fixes.items())), fixes


def interpolate_line_times(n_lines: int, anchors: list[tuple[int, float]]) -> list[float] | None:
    """Line times from time anchors (line index, UNIX s): steps 3-4 of the module docstring.

    Returns None without anchors; with a single anchor every line gets its time."""
    kept: list[tuple[int, float]] = []
    for index, t_s in sorted(anchors, key=lambda anchor: anchor[0]):
        if not kept or (t_s > kept[-1][1] and index > kept[-1][0]):
            kept.append((index, t_s))
    if not kept:
        return None
    indices, times = np.array([k[0] for k in kept], float), np.array([k[1] for k in kept], float)
    rate = statistics.median(np.diff(times) / np.diff(indices)) if len(kept) > 1 else 0.0
    lines = np.arange(n_lines, dtype=float)
    line_times = np.interp(lines, indices, times)
    line_times = np.where(lines < indices[0], times[0] - (indices[0] - lines) * rate, line_times)
    line_times = np.where(lines > indices[-1], times[-1] + (lines - indices[-1]) * rate, line_times)
    return line_times.tolist()


def _gnss_fix_times(time_info: dict[int, tuple]) -> dict[int, float]:
    """UNIX time of every sentence with a UTC time of day, dated as in step 2 of the module docstring."""
    dated = [(index, info[2], info[1]) for index, info in sorted(time_info.items())
             if info[2] is not None and info[1] is not None]
    if not dated:
        return {}
    epoch = datetime.date(1970, 1, 1)
    reference = (dated[0][1] - epoch).days * 86400.0 + dated[0][2]
    fixes = {}
    for index, (_, time_of_day_s, date) in sorted(time_info.items()):
        if time_of_day_s is None:
            continue
        if date is not None:
            reference = fixes[index] = (date - epoch).days * 86400.0 + time_of_day_s
            continue
        t_s = reference - (reference % 86400.0) + time_of_day_s
        t_s += -86400.0 if t_s - reference > _HALF_DAY_S else 86400.0 if reference - t_s > _HALF_DAY_S else 0.0
        fixes[index] = t_s
    return fixes
