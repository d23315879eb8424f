"""What the daemon writes, encoded: its JSON log lines and ``navfilter.State`` messages.

Strict JSON everywhere (non-finite floats as null). Its NMEA 0183 output is navfilter.service_nmea's.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from typing import Callable, TextIO

from navfilter.core.filter.navigator import Output

NODE = "navfilter"  # this node's name: its liveliness token and the TAG source of its NMEA output


class JsonLog:
    """Structured log: one JSON object per line (``t`` wall time, ``level``, ``event``, fields)."""

    def __init__(self, stream: TextIO | None = None, clock: Callable[[], float] = time.time):
        self._stream, self._clock = stream if stream is not None else sys.stderr, clock
        self._lock = threading.Lock()

    def __call__(self, level: str, event: str, **fields) -> None:
        line = json.dumps(finite_json({"t": round(self._clock(), 6), "level": level, "event": event, **fields}),
                          default=str)
        with self._lock:
            self._stream.write(line + "\n")
            self._stream.flush()


def finite_json(obj):
    """The object made strict JSON (RFC 8259 has no NaN or Infinity): every non-finite float as None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    return obj


def state_message(vessel: str, out: Output) -> dict:
    """``navfilter.State``: the estimate's values (SI, radians) with its time of validity ``t``."""
    return finite_json({"t": out.t_s, "vessel": vessel, **out.values})


def percentiles_ms(samples_s) -> dict:
    """Nearest-rank p50, p99 and max of durations in s, as ms."""
    ordered = sorted(samples_s)
    if not ordered:
        return {"count": 0, "p50": None, "p99": None, "max": None}
    rank = [ordered[min(len(ordered) - 1, math.ceil(q * len(ordered)) - 1)] * 1e3 for q in (0.5, 0.99)]
    return {"count": len(ordered), "p50": rank[0], "p99": rank[1], "max": ordered[-1] * 1e3}
