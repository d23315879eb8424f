"""What the daemon writes, encoded: its JSON log lines, ``navfilter.State`` messages and NMEA 0183 out.

Strict JSON everywhere (non-finite floats as null); NMEA 0183 of an estimate under the talker ``IN``
(integrated navigation), TAG-blocked with the estimate's time and this node's name.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from typing import Callable, TextIO

from navfilter.adapters.nmea0183 import encode
from navfilter.core.filter.navigator import Output

NODE = "navfilter"
NMEA_TALKER = "IN"  # NMEA 0183 talker of integrated navigation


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


def nmea_lines(t_s: float, values: dict, fix_values: dict) -> list[str]:
    """NMEA 0183 GGA, RMC, VTG, HDT, ROT of an estimate (IEC 61162-1), TAG-blocked with its time.

    GGA quality 6 (estimated, dead reckoning) unless GPS aids the solution (mode full or no_heading),
    then 1 with the receiver's satellites and HDOP (``fix_values`` of its last position)."""
    aided = values["mode"] in ("full", "no_heading")
    n_sats = int(min(max(fix_values.get("n_sats", 0), 0), 99)) if aided else 0
    hdop = float(max(fix_values.get("hdop", 0.0), 0.0)) if aided else 0.0
    lat, lon, sog, cog = values["lat_rad"], values["lon_rad"], values["sog_mps"], values["cog_rad"]
    sentences = [encode.gga(t_s, lat, lon, 1 if aided else 6, n_sats, hdop, 0.0, talker=NMEA_TALKER),
                 encode.rmc(t_s, lat, lon, sog, cog, talker=NMEA_TALKER), encode.vtg(sog, cog, talker=NMEA_TALKER),
                 encode.hdt(values["heading_rad"], talker=NMEA_TALKER),
                 encode.rot(values["r_radps"], talker=NMEA_TALKER)]
    return [encode.with_tag(NODE, t_s, s) for s in sentences]


def percentiles_ms(samples_s) -> dict:
    """Nearest-rank p50, p99 and max of durations in s, as ms."""
    ordered = sorted(samples_s)
    if not ordered:
        return {"count": 0, "p50": None, "p99": None, "max": None}
    rank = [ordered[min(len(ordered) - 1, math.ceil(q * len(ordered)) - 1)] * 1e3 for q in (0.5, 0.99)]
    return {"count": len(ordered), "p50": rank[0], "p99": rank[1], "max": ordered[-1] * 1e3}
