"""`navfilter healthcheck`: exit 0 when the vessel's one daemon reports, fresh, a usable navigation solution.

For container health checks (Dockerfile HEALTHCHECK) and monitoring scripts. Docker's contract is exit 0
(healthy) or 1 (unhealthy); it reserves 2. So every unhealthy finding exits 1 with one line saying which:

* no daemon: no liveliness token ``nav/<vessel>/daemon/<zid>`` (or more than one: two daemons on a prefix);
* no report from that daemon's own session: the health queryable's reply must come from the session whose
  zenoh id the token names (the reply's replier id, set by zenoh, not by the payload) and carry that id in
  ``daemon.zid``; a report published or answered by any other client is ignored;
* stale: the report is older than ``stale_periods`` of the daemon's health period (its main loop is stuck);
* ``not_initialised`` for longer than ``grace_s`` after the daemon's start (``daemon.started_s``);
* degraded: mode ``model_only``, or with ``require_full`` any mode other than ``full``.

Only the zenoh access control (docs/zenoh.md) keeps another client from declaring a daemon token itself;
then there are two tokens, or the real daemon is gone: unhealthy either way.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

HEALTHY, UNHEALTHY = 0, 1
GRACE_S = 120.0  # start-up time in which not_initialised is healthy: a first fix and heading, a slow router
STALE_PERIODS = 3.0  # health periods a report may be old


def _zid_of(replier_id) -> str | None:
    """The zenoh id of a reply's replier (an EntityGlobalId), None when zenoh gives none."""
    return None if replier_id is None else str(replier_id.zid)


def verdict(report: dict, now_s: float, grace_s: float = GRACE_S, stale_periods: float = STALE_PERIODS,
            require_full: bool = False) -> tuple[int, str]:
    """(exit code, line) for a report already known to come from the daemon's own session."""
    daemon = report.get("daemon") if isinstance(report.get("daemon"), dict) else {}
    period_s, started_s, t_wall = daemon.get("period_s"), daemon.get("started_s"), report.get("t_wall")
    if not all(isinstance(v, (int, float)) for v in (period_s, started_s, t_wall)):
        return UNHEALTHY, "unhealthy: the report lacks daemon.period_s, daemon.started_s or t_wall"
    age_s = now_s - t_wall
    if age_s > stale_periods * period_s:
        return UNHEALTHY, f"unhealthy: stale health, {age_s:.1f} s old (period {period_s:g} s)"
    mode = report.get("mode", "?")
    if mode == "not_initialised":
        waited_s = now_s - started_s
        if waited_s > grace_s:
            return UNHEALTHY, f"unhealthy: not_initialised {waited_s:.0f} s after start (grace {grace_s:g} s)"
        return HEALTHY, f"healthy: not_initialised, {waited_s:.0f} s into the {grace_s:g} s start-up grace"
    if mode == "model_only" or (require_full and mode != "full"):
        return UNHEALTHY, f"unhealthy: degraded, mode {mode}"
    return HEALTHY, f"healthy: mode {mode}"


def healthcheck(zenoh_config: Path, vessel: str, timeout_s: float = 5.0, require_full: bool = False,
                grace_s: float = GRACE_S, stale_periods: float = STALE_PERIODS) -> int:
    """0 healthy, 1 unhealthy (module docstring); prints one line saying which and why."""
    from navfilter.adapters.zenoh import keys
    from navfilter.adapters.zenoh.session import open_session

    prefix = keys.vessel_prefix(vessel)
    try:
        session = open_session(zenoh_config)
    except Exception as err:  # zenoh cannot open (no router reachable, bad config): unhealthy, said in one line
        from navfilter.errors import describe

        print(f"navfilter healthcheck: unhealthy: {describe(err, zenoh_config)[0]}", file=sys.stderr)
        return UNHEALTHY
    try:
        tokens = sorted({str(r.ok.key_expr).rsplit("/", 1)[-1] for r in
                         session.liveliness().get(keys.daemon_selector(prefix), timeout=timeout_s)
                         if r.ok is not None})
        if len(tokens) != 1:
            print(f"unhealthy: {len(tokens)} daemons alive on {prefix}" + (f" ({', '.join(tokens)})" if tokens
                                                                            else ""))
            return UNHEALTHY
        zid, report = tokens[0], None
        for reply in session.get(keys.health_key(prefix), timeout=timeout_s):
            if reply.ok is None or _zid_of(reply.replier_id) != zid:
                continue  # an error (no report yet) or another session answering
            try:
                candidate = json.loads(reply.ok.payload.to_bytes())
            except ValueError:
                continue
            own = candidate.get("daemon") if isinstance(candidate, dict) else None
            if isinstance(own, dict) and own.get("zid") == zid:
                report = candidate
    finally:
        session.close()
    if report is None:
        print(f"unhealthy: no health report from the daemon's session {zid} in {timeout_s} s")
        return UNHEALTHY
    code, line = verdict(report, time.time(), grace_s, stale_periods, require_full)
    print(line)
    return code
