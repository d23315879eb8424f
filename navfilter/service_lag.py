"""Live sensors or a playback: the health's ``input_clock`` (docs/daemon.md, "Live input or playback").

Pure: it is given the (wall time, measurement time) pair of each measurement the daemon fuses and the wall
time of each report; it reads no clock. It publishes

* ``lag_s``: report wall time minus the newest measurement time (how far behind real time the solution is;
  it grows while the input pauses);
* ``rate``: d(t_meas)/d(t_wall) over the last ``WINDOW_S`` of wall time, null until the window spans
  ``MIN_SPAN_S``;
* ``input``: ``live`` when the rate is 1 within ``LIVE_RATE_TOLERANCE`` and ``|lag_s|`` is within the
  ``[filter] max_clock_offset_s``; ``playback`` when the measurement time runs at another rate
  (``navfilter play --rate 30``) or is offset from the wall clock by more (a recorded trial at 1x);
  ``unknown`` while the window has too little data (at start, or after a pause longer than the window).

The pairs are kept per ``BIN_S`` of wall time (the newest measurement time in each bin) for ``WINDOW_S``, so the
memory and the work per report are bounded whatever the sample rate and the report rate. The rate is the median of the slopes between
bins half a window apart: sensors' own latencies, a burst of samples queued together, or one bad time move
a few slopes, not the median.
"""

from __future__ import annotations

import math
from collections import deque
from statistics import median

WINDOW_S = 10.0  # wall time over which the rate is measured
BIN_S = 0.1  # wall time per kept point (at most WINDOW_S / BIN_S points)
MIN_SPAN_S = 2.0  # wall time the window must span before the rate is told
LIVE_RATE_TOLERANCE = 0.05  # |rate - 1| of live sensor data (their clock is the wall clock)
LIVE = "live"
PLAYBACK = "playback"
UNKNOWN = "unknown"


class InputClock:
    """The input's clock against the wall clock (module docstring): ``add`` each fused pair, ``report(now)``."""

    def __init__(self, max_offset_s: float, window_s: float = WINDOW_S, bin_s: float = BIN_S,
                 min_span_s: float = MIN_SPAN_S, tolerance: float = LIVE_RATE_TOLERANCE):
        self.max_offset_s, self.window_s, self.bin_s = max_offset_s, window_s, bin_s
        self.min_span_s, self.tolerance = min_span_s, tolerance
        self._bins: deque[list[float]] = deque()  # [first wall time of the bin, last wall time, newest t_meas]
        self._newest: float | None = None  # newest measurement time of the last bin that left the window

    def add(self, t_wall_s: float, t_meas_s: float) -> None:
        """One fused measurement: its arrival (wall) time and its measurement time. Non-finite ones are skipped."""
        if not (math.isfinite(t_wall_s) and math.isfinite(t_meas_s)):
            return
        bins = self._bins
        if bins and t_wall_s < bins[-1][0] + self.bin_s:
            last = bins[-1]
            last[1], last[2] = max(last[1], t_wall_s), max(last[2], t_meas_s)
        else:
            bins.append([t_wall_s, t_wall_s, t_meas_s])
            self._expire(t_wall_s)  # bounded between reports too

    def _expire(self, now_s: float) -> None:
        while self._bins and self._bins[0][1] < now_s - self.window_s:
            self._newest = self._bins.popleft()[2]

    def rate(self) -> float | None:
        """d(t_meas)/d(t_wall) over the window: the median slope between bins half the window apart."""
        bins = self._bins
        if len(bins) < 3 or bins[-1][1] - bins[0][1] < self.min_span_s:
            return None
        points = list(bins)
        half = len(points) // 2
        slopes = [(b[2] - a[2]) / (b[1] - a[1]) for a, b in zip(points, points[half:]) if b[1] > a[1]]
        return median(slopes) if slopes else None

    def report(self, now_s: float) -> dict:
        """``{"input", "rate", "lag_s", "span_s"}`` at wall time ``now_s``; lag_s null before any measurement."""
        self._expire(now_s)
        bins = self._bins
        newest = max(b[2] for b in bins) if bins else self._newest
        lag_s = None if newest is None else now_s - newest
        rate = self.rate()
        if rate is None or lag_s is None:
            verdict = UNKNOWN
        elif abs(rate - 1.0) <= self.tolerance and abs(lag_s) <= self.max_offset_s:
            verdict = LIVE
        else:
            verdict = PLAYBACK
        span_s = bins[-1][1] - bins[0][1] if bins else 0.0
        return {"input": verdict, "rate": rate, "lag_s": lag_s, "span_s": span_s}
