"""The daemon's intake limits, as pure functions: which samples it refuses before decoding, and what health
lists of its many sources.

A hostile or broken ship network must not make the daemon's memory, latency or health messages grow
without bound. Before a sample reaches the decoders it is refused, counted under one of these reasons
(health ``decode_rejections``) and logged at most once a second per reason:

* ``payload_too_large``: longer than ``[daemon] max_payload_bytes``, decided on its length (never copied);
* ``json_too_deep``: a JSON payload nesting arrays and objects deeper than ``[daemon] max_json_depth``
  (keys.json_too_deep, a scan without recursion);
* ``too_many_sources``: it names a source (its key's, or a TAG ``s:``) beyond the first
  ``[daemon] max_sources`` distinct ones the daemon has seen. Sources already seen keep working, and the
  sensor suite's own devices are always admitted (uncounted): a flood of names cannot lock them out.

Health lists at most ``HEALTH_LIST_MAX`` entries per table (per-source filter health, per-key inputs): the
ones not ``ok`` first, then the most recently heard, with a count of the rest.
"""

from __future__ import annotations

import heapq
import math
from typing import Iterable

from navfilter.core.filter.alerts import AlertState

PAYLOAD_TOO_LARGE = "payload_too_large"
JSON_TOO_DEEP = "json_too_deep"
TOO_MANY_SOURCES = "too_many_sources"
MAX_SOURCES = 256  # distinct source names: a ship has tens of sensor streams
HEALTH_LIST_MAX = 48  # entries of a per-source table in one health message (~240 B each: ~12 KB in all, < 16 KB)


def tag_sources(payload: bytes) -> list[str]:
    """The TAG-block ``s:`` names of a sample's lines (IEC 61162-450), in order, without checking the blocks
    (the decoder does): what the stream would take as each line's source."""
    names = []
    for line in payload.split(b"\n"):
        line = line.lstrip(b"\r")
        if not line.startswith(b"\\"):
            continue
        end = line.find(b"\\", 1)
        block = line[1:end] if end > 0 else line[1:]
        for field in block.split(b","):
            if field.startswith(b"s:"):
                names.append(field[2:].split(b"*", 1)[0].decode("ascii", "replace"))
    return names


def new_sources(known: set[str] | frozenset[str], names: Iterable[str], max_sources: int,
                reserved: frozenset[str] = frozenset()) -> set[str] | None:
    """The names of ``names`` neither ``known`` nor ``reserved`` (always admitted, never counted) when
    admitting them keeps at most ``max_sources`` known (possibly none); None when a sample with these names
    must be refused (``too_many_sources``)."""
    new = {name for name in names if name not in known and name not in reserved}
    return new if len(known) + len(new) <= max_sources else None


def _relevance(item: tuple[str, dict]) -> tuple[bool, float, str]:
    name, entry = item
    age = entry.get("age_s")
    return (entry.get("status", "ok") == "ok", age if isinstance(age, (int, float)) and math.isfinite(age)
            else math.inf, name)


def most_relevant(entries: dict[str, dict], limit: int = HEALTH_LIST_MAX) -> tuple[dict[str, dict], int]:
    """(at most ``limit`` entries: those whose ``status`` is not ``ok`` first, then the smallest ``age_s``,
    by name; how many were left out). O(n log limit)."""
    if len(entries) <= limit:
        return entries, 0
    kept = heapq.nsmallest(limit, entries.items(), key=_relevance)
    return dict(sorted(kept)), len(entries) - limit


_ALERT_ORDER = {state.value: rank for rank, state in enumerate(AlertState)}


def standing_alerts(alerts: list[dict], limit: int = HEALTH_LIST_MAX) -> list[dict]:
    """The filter's alerts for health: active, then acknowledged, then cleared, newest first; at most ``limit``,
    so a flood of failing sources cannot grow the message."""
    return sorted(alerts, key=lambda a: (_ALERT_ORDER.get(a["state"], len(_ALERT_ORDER)), -a["changed_s"]))[:limit]
