"""``navfilter bench-service``: latency and soak of a daemon process over loopback.

A daemon (``navfilter run`` in a child process, clock ``measurement``) is driven with a trial's lines,
first in real time for the latency, then at ``rate`` x for the soak; printed: end-to-end latency
percentiles, loss on the must-deliver keys and the daemon's RSS growth. Speed figures live here, in this
output, never in timing asserts.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from navfilter.adapters.zenoh.receivers import IDLE_STRATEGIES
from navfilter.cli_args import REPO, free_port

SOAK_TRIAL = REPO / "replay" / "zeefakkel-survey-10min.mcap"


def bench_service(minutes: float = 1.0, rate: float = 10.0, latency_s: float = 20.0, idle: str = IDLE_STRATEGIES[0],
                  out=print) -> dict:
    """Daemon process over loopback: end-to-end latency (sensor sample published -> its state received)
    p50/p99 during ``latency_s`` s of trial at 1x, then a soak of ``minutes`` at ``rate`` x: daemon RSS
    growth, and loss on the must-deliver keys (inputs counted by the daemon, states on the grid)."""
    from navfilter.adapters.zenoh.player import read_events
    from navfilter.adapters.zenoh.session import loopback_config

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        trial = _soak_trial(latency_s + minutes * 60.0 * rate, tmp)
        events, _ = read_events(trial)
        port = free_port()
        (tmp / "zenoh.json5").write_text(json.dumps(loopback_config("router", listen_port=port)))
        (tmp / "navfilter.toml").write_text('[vessel]\nname = "bench"\n[zenoh]\nconfig = "zenoh.json5"\n'
                                            '[filter]\nclock = "measurement"\n'
                                            f'[daemon]\nidle = "{idle}"\n')
        daemon = subprocess.Popen([sys.executable, "-m", "navfilter", "run", "--config",
                                   str(tmp / "navfilter.toml")], stderr=subprocess.PIPE, text=True)
        try:
            result = _drive(daemon, port, events, latency_s, rate, minutes * 60.0)
        finally:
            if daemon.poll() is None:
                os.kill(daemon.pid, signal.SIGTERM)
            daemon.wait(20)
    result["daemon_exit_code"] = daemon.returncode
    out(json.dumps(result, indent=1))
    return result


def _soak_trial(duration_s: float, tmp: Path) -> Path:
    """The bundled 10-minute survey, or a simulated survey long enough (same settings as replay/README.md)."""
    if duration_s <= 600.0 and SOAK_TRIAL.is_file():
        return SOAK_TRIAL
    path = tmp / "soak.mcap"  # a child process, as the daemon: this module needs not the command line's
    subprocess.run([sys.executable, "-m", "navfilter", "simulate", "--ship", "zeefakkel", "--trial", "survey",
                    "--duration", f"{math.ceil(duration_s)}", "--sea-state", "4", "--wind", "10@240",
                    "--current", "0.5@45", "--seed", "12", "--out", str(path)], check=True)
    return path


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024.0


def _drive(daemon, port: int, events, latency_s: float, rate: float, soak_s: float) -> dict:
    """Publish the events line by line (real time for ``latency_s``, then ``rate`` x), collect, stop the daemon."""
    import zenoh

    from navfilter.adapters.nmea0183.decode import split_tag
    from navfilter.adapters.zenoh.keys import nmea_key
    from navfilter.adapters.zenoh.session import loopback_config, open_session
    from navfilter.adapters.nmea0183.estimate_out import NmeaSchedule
    from navfilter.service_nmea import NmeaOutConfig

    prefix = "nav/bench"
    for line in daemon.stderr:  # wait for the daemon's "ready" log line
        if '"event": "ready"' in line:
            break
    threading.Thread(target=lambda: [None for _ in daemon.stderr], daemon=True).start()
    received, health, nmea_out = [], {}, []
    with open_session(loopback_config("client", connect_port=port)) as session:
        # the arrival time is taken in zenoh's receiving thread (indirect=False), not after a hand-over
        session.declare_subscriber(f"{prefix}/state", zenoh.handlers.Callback(lambda s: received.append(
            (time.monotonic(), json.loads(s.payload.to_bytes())["t"])), indirect=False))
        session.declare_subscriber(f"{prefix}/health", lambda s: health.update(json.loads(s.payload.to_bytes())))
        session.declare_subscriber(f"{prefix}/nmea/out", nmea_out.append)
        pubs = {src: session.declare_publisher(nmea_key(prefix, src), congestion_control=zenoh.CongestionControl.BLOCK)
                for src in {e.source for e in events}}
        deadline = time.monotonic() + 10.0
        while not all(p.matching_status.matching for p in pubs.values()) and time.monotonic() < deadline:
            time.sleep(0.01)
        t_first, sent, rss = events[0].t_s, [], []
        start = time.monotonic()
        for event in events:
            offset = event.t_s - t_first
            if offset > latency_s + soak_s * rate:
                break
            due = start + (offset if offset <= latency_s else latency_s + (offset - latency_s) / rate)
            time.sleep(max(0.0, due - time.monotonic()))
            sent.append((time.monotonic(), split_tag(event.line).t_meas_s, offset <= latency_s))
            pubs[event.source].put(event.line + "\r\n")
            if offset > latency_s and (not rss or time.monotonic() - rss[-1][0] >= 1.0):
                rss.append((time.monotonic(), _rss_mb(daemon.pid)))
        deadline = time.monotonic() + 30.0
        while health.get("counters", {}).get("samples", 0) < len(sent) and time.monotonic() < deadline:
            time.sleep(0.1)
        inputs_counted = health.get("counters", {}).get("samples", 0)
        os.kill(daemon.pid, signal.SIGTERM)
        daemon.wait(20)
        time.sleep(0.3)
    figures = _bench_figures(sent, received, [mb for _, mb in rss], rate, soak_s)
    schedule = NmeaSchedule(NmeaOutConfig().rates_hz)  # the daemon's default [output.nmea.rates_hz]
    return figures | {"inputs_counted_by_daemon": inputs_counted, "nmea_out_received": len(nmea_out),
                      "nmea_out_expected": sum(bool(schedule.due(t_s)) for _, t_s in received)}


def _bench_figures(sent, received, rss_mb: list[float], rate: float, soak_s: float) -> dict:
    """Latency per state: its arrival minus the sending of the first line whose horizon (measurement time
    minus the daemon's fusion delay) reaches it; grid gaps and duplicates of the states; RSS during the soak.
    The first state is left out of the latency: it is emitted at initialisation, when the filter first has a
    position and a heading, not when the horizon reaches it."""
    import numpy as np

    from navfilter.service_config import ServiceConfig  # the bench daemon's TOML keeps its defaults

    delay_s, grid_s = ServiceConfig.fusion_delay_s, 1.0 / ServiceConfig.state_rate_hz
    horizon = np.maximum.accumulate(np.array([t for _, t, _ in sent]) - delay_s)
    wall = np.array([w for w, _, _ in sent])
    phase = np.array([p for _, _, p in sent])
    t_states = np.array([t for _, t in received])
    trigger = np.searchsorted(horizon, t_states - 1e-6)  # first sample whose horizon reaches the state
    ok = trigger < len(sent)
    ok[:1] = False  # the initialisation (docstring)
    latency = {}
    for name, mask in (("latency_1x", phase[np.minimum(trigger, len(sent) - 1)] & ok),
                       (f"latency_{rate:g}x", ~phase[np.minimum(trigger, len(sent) - 1)] & ok)):
        lat = (np.array([w for w, _ in received])[mask] - wall[trigger[mask]]) * 1e3
        latency[name] = {"states": int(mask.sum()), "p50_ms": float(np.percentile(lat, 50)) if lat.size else None,
                         "p99_ms": float(np.percentile(lat, 99)) if lat.size else None,
                         "max_ms": float(lat.max()) if lat.size else None}
    grid = np.round(np.diff(np.unique(t_states)) / grid_s)
    return {**latency, "inputs_sent": len(sent), "states_received": len(received),
            "state_grid_gaps": int(np.sum(grid > 1)), "state_duplicates": int(len(t_states) - len(np.unique(t_states))),
            "soak_s": soak_s, "rate": rate, "rss_mb_soak_start": rss_mb[0] if rss_mb else None,
            "rss_mb_soak_end": rss_mb[-1] if rss_mb else None,
            "rss_growth_mb": rss_mb[-1] - rss_mb[0] if rss_mb else None,
            "rss_mb_at_soak_quarters": [rss_mb[round(q * (len(rss_mb) - 1))] for q in (0, 0.25, 0.5, 0.75, 1)]
            if rss_mb else None}
