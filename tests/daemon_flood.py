"""Bench (not a test): a daemon process fed a trial at 1x while a flood of distinct TAG sources hits it.

    PYTHONPATH=. python tests/daemon_flood.py [SECONDS [FLOOD_HZ [SOURCES]]]   (defaults 25 400 40000)

Issue 18's acceptance figure, measured on loopback for a short time: the trial's good lines in real time
(the 10-minute survey), and beside them ``FLOOD_HZ`` HDT lines a second, each TAG-blocked with a source
never seen before (up to ``SOURCES``, then round again) and the trial's current time. Prints JSON: latency
of the good data (sample sent -> its state received, service_bench's measure), the largest health message,
the daemon's RSS at the flood's start and end, and its intake counters. Speed figures live here, never in
asserts.
"""

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import zenoh

from navfilter.adapters.nmea0183 import encode
from navfilter.adapters.nmea0183.decode import split_tag
from navfilter.adapters.zenoh.keys import nmea_key
from navfilter.adapters.zenoh.player import read_events
from navfilter.adapters.zenoh.session import loopback_config, open_session
from navfilter.cli_args import free_port
from navfilter.bench.service import SOAK_TRIAL, _bench_figures, _rss_mb


def flood(seconds: float = 25.0, flood_hz: float = 400.0, sources: int = 40_000) -> dict:
    events, _ = read_events(SOAK_TRIAL)
    prefix, port = "nav/flood", free_port()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "zenoh.json5").write_text(json.dumps(loopback_config("router", listen_port=port)))
        (tmp / "navfilter.toml").write_text('[vessel]\nname = "flood"\n[zenoh]\nconfig = "zenoh.json5"\n'
                                            '[filter]\nclock = "measurement"\n')
        daemon = subprocess.Popen([sys.executable, "-m", "navfilter", "run", "--config", str(tmp / "navfilter.toml")],
                                  stderr=subprocess.PIPE, text=True)
        try:
            for line in daemon.stderr:
                if '"event": "ready"' in line:
                    break
            threading.Thread(target=lambda: [None for _ in daemon.stderr], daemon=True).start()
            return _drive(daemon, port, prefix, events, seconds, flood_hz, sources)
        finally:
            if daemon.poll() is None:
                os.kill(daemon.pid, signal.SIGTERM)
            daemon.wait(20)


def _drive(daemon, port, prefix, events, seconds, flood_hz, sources) -> dict:
    received, health_sizes, last_health = [], [], {}
    with open_session(loopback_config("client", connect_port=port)) as session:
        session.declare_subscriber(f"{prefix}/state", zenoh.handlers.Callback(lambda s: received.append(
            (time.monotonic(), json.loads(s.payload.to_bytes())["t"])), indirect=False))

        def on_health(sample):
            data = sample.payload.to_bytes()
            health_sizes.append(len(data))
            last_health.update(json.loads(data))
        session.declare_subscriber(f"{prefix}/health", on_health)
        block = dict(congestion_control=zenoh.CongestionControl.BLOCK)
        pubs = {src: session.declare_publisher(nmea_key(prefix, src), **block) for src in {e.source for e in events}}
        flood_pub = session.declare_publisher(nmea_key(prefix, "flood"), **block)
        deadline = time.monotonic() + 10.0
        while not all(p.matching_status.matching for p in [*pubs.values(), flood_pub]) and time.monotonic() < deadline:
            time.sleep(0.01)
        t_first, sent, flooded = events[0].t_s, [], 0
        t_first_tag = split_tag(events[0].line).t_meas_s
        start = time.monotonic()
        rss = [_rss_mb(daemon.pid)]
        for event in events:
            offset = event.t_s - t_first
            if offset > seconds:
                break
            while True:  # the flood, paced on the wall clock, between the trial's lines
                now = time.monotonic()
                if now >= start + offset:
                    break
                if flooded < (now - start) * flood_hz:
                    t_tag = t_first_tag + (now - start)
                    flood_pub.put(encode.with_tag(f"F{flooded % sources}", t_tag, encode.hdt(0.5)) + "\r\n")
                    flooded += 1
                else:
                    time.sleep(min(1.0 / flood_hz, max(0.0, start + offset - now)))
            sent.append((time.monotonic(), split_tag(event.line).t_meas_s, True))
            pubs[event.source].put(event.line + "\r\n")
        rss.append(_rss_mb(daemon.pid))
        time.sleep(1.5)
        t_sig = time.monotonic()
        os.kill(daemon.pid, signal.SIGTERM)
        daemon.wait(20)
        exit_s = time.monotonic() - t_sig
    figures = _bench_figures(sent, received, rss, 0.0, seconds)  # rate 0: its "latency_1x" is the one phase
    d = last_health.get("daemon", {})
    return {"seconds": seconds, "flood_hz": flood_hz, "flood_lines": flooded, "distinct_sources": min(flooded, sources),
            "good_latency_ms": figures["latency_1x"], "states_received": figures["states_received"],
            "health_messages": len(health_sizes), "health_max_bytes": max(health_sizes, default=None),
            "rss_mb_start": rss[0], "rss_mb_end": rss[-1], "rss_growth_mb": rss[-1] - rss[0],
            "decode_rejections": last_health.get("decode_rejections"), "sources_seen": d.get("sources_seen"),
            "dropped_backlog": d.get("dropped_backlog"), "sigterm_to_exit_s": exit_s,
            "daemon_exit_code": daemon.returncode}


if __name__ == "__main__":
    args = [float(a) for a in sys.argv[1:]]
    print(json.dumps(flood(*args[:2], *(int(a) for a in args[2:3])), indent=1))
