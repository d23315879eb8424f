"""CLI commands of the shipboard service (zenoh daemon and its tools); wired into navfilter.cli.

``run`` the daemon, ``record``/``play``/``bridge`` the zenoh tools, ``demo`` (daemon, player and a
live table in one process, ending with the accuracy against the trial's truth) and
``bench-service`` (latency and soak of a daemon process over loopback). Tools talk to the router
of ``--zenoh`` (default config/zenoh-client.json5) under ``nav/<--vessel>``; SIGTERM/SIGINT stop
them cleanly (exit 0).
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CLIENT_CONFIG = "config/zenoh-client.json5"
DEMO_TRIAL = REPO / "replay" / "zeefakkel-zigzag10.mcap"
SOAK_TRIAL = REPO / "replay" / "zeefakkel-survey-10min.mcap"
SETTLE_S = 30.0  # accuracy is reported after the filter has settled


def _repo_path(text: str) -> Path:
    """A path as given if it exists, else relative to the repository (defaults work from any directory)."""
    path = Path(text)
    return path if path.exists() or path.is_absolute() else REPO / path


def _stop_on_signals(duration_s: float | None = None) -> threading.Event:
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    if duration_s is not None:
        timer = threading.Timer(duration_s, stop.set)
        timer.daemon = True
        timer.start()
    return stop


def free_port() -> int:
    """A free TCP port on 127.0.0.1 (bound and released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _tool_args(p) -> None:
    p.add_argument("--zenoh", type=_repo_path, default=CLIENT_CONFIG, help="zenoh client config (JSON5)")
    p.add_argument("--vessel", default="zeefakkel", help="key prefix nav/<vessel>")


def add_commands(sub) -> None:
    """Register the service sub-commands on the main parser's sub-parsers."""
    p = sub.add_parser("run", help="the navfilter daemon on zenoh (inputs nav/<vessel>/nmea/*, json/*)")
    p.add_argument("--config", type=_repo_path, default="config/navfilter.toml", help="daemon TOML")
    p = sub.add_parser("record", help="record everything under nav/<vessel>/ into an MCAP trial log")
    _tool_args(p)
    p.add_argument("--out", type=Path, required=True, help="MCAP to write")
    p.add_argument("--recover", type=Path, metavar="DAMAGED", help="rewrite a damaged log as --out instead")
    p.add_argument("--flush-every", type=float, default=1.0, help="s between chunk flushes (crash loss bound)")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p = sub.add_parser("play", help="publish a trial log (MCAP) or NMEA text log on zenoh as the sensors sent it")
    _tool_args(p)
    p.add_argument("log", type=Path)
    p.add_argument("--rate", type=float, default=1.0, help="speed-up of real time (0: as fast as possible)")
    p.add_argument("--wait", type=float, default=5.0, help="s to wait for subscribers before the first line")
    p = sub.add_parser("bridge", help="forward NMEA 0183 from UDP or a serial port to zenoh")
    kinds = p.add_subparsers(dest="link", required=True)
    udp = kinds.add_parser("udp", help="IEC 61162-450 style UDP datagrams")
    udp.add_argument("--listen", default="127.0.0.1:10110", help="HOST:PORT to receive on")
    serial = kinds.add_parser("serial", help="a serial port (needs pyserial)")
    serial.add_argument("--device", required=True)
    serial.add_argument("--baud", type=int, default=4800)
    for q in (udp, serial):
        _tool_args(q)
        q.add_argument("--source", help="source name of untagged lines (default: udp / serial)")
    p = sub.add_parser("demo", help="daemon + player + live table in one process; accuracy against the truth")
    p.add_argument("--trial", type=_repo_path, default=DEMO_TRIAL, help="trial MCAP with a /truth channel")
    p.add_argument("--rate", type=float, default=20.0, help="speed-up of the playback")
    p = sub.add_parser("bench-service", help="daemon latency (sample -> state) and soak at 10x rate")
    p.add_argument("--minutes", type=float, default=1.0, help="length of the soak")
    p.add_argument("--rate", type=float, default=10.0, help="speed-up of the soak (nominal rate multiple)")
    p.add_argument("--idle", choices=("sleep", "spin", "both"), default="both",
                   help="the daemon's idle strategy ([daemon] idle in its TOML); both: one run each")


def cmd_run(args) -> int:
    from navfilter.service import ConfigError, JsonLog, load_service_config, serve

    try:
        config = load_service_config(args.config)
    except ConfigError as err:
        print(f"navfilter run: {err}", file=sys.stderr)
        return 2
    log = JsonLog()
    try:
        serve(config, _stop_on_signals(), log=log)
    except Exception as err:  # zenoh cannot open (port taken, ...): say so in the structured log
        log("error", "failed", error=repr(err))
        return 1
    return 0


def cmd_record(args) -> int:
    from navfilter.adapters.zenoh.recorder import record, recover
    from navfilter.adapters.zenoh.session import open_session

    if args.recover:
        counts = recover(args.recover, args.out)
        print(json.dumps({"recovered": str(args.out), **counts.__dict__}))
        return 0
    stop = _stop_on_signals(args.duration)
    with open_session(args.zenoh) as session:
        stats = record(session, f"nav/{args.vessel}", args.out, stop, flush_every_s=args.flush_every)
    print(json.dumps({"recorded": str(args.out), **stats.__dict__}))
    return 0


def cmd_play(args) -> int:
    from navfilter.adapters.zenoh.player import play
    from navfilter.adapters.zenoh.session import open_session

    with open_session(args.zenoh) as session:
        stats = play(session, f"nav/{args.vessel}", args.log, rate=args.rate, wait_matching_s=args.wait)
        time.sleep(0.5)  # BLOCK puts drain before the session closes
    print(json.dumps({"published": stats.published, "skipped": stats.skipped, "sources": sorted(stats.sources),
                      "max_lag_s": stats.max_lag_s}))
    return 0


def cmd_bridge(args) -> int:
    from navfilter.adapters.zenoh.bridge import bridge_serial, bridge_udp
    from navfilter.adapters.zenoh.session import open_session

    stop = _stop_on_signals()
    with open_session(args.zenoh) as session:
        if args.link == "udp":
            host, _, port = args.listen.rpartition(":")
            stats = bridge_udp(session, f"nav/{args.vessel}", (host, int(port)), args.source or "udp", stop)
        else:
            stats = bridge_serial(session, f"nav/{args.vessel}", args.device, args.baud, args.source or "serial", stop)
    print(json.dumps(stats.__dict__))
    return 0


def _demo_config(trial: Path, port: int):
    from navfilter.adapters.mcap.trial_log import read_metadata
    from navfilter.adapters.replay import metadata_datum
    from navfilter.adapters.zenoh.session import loopback_config
    from navfilter.config import load_sensor_suite, load_ship
    from navfilter.service import ServiceConfig

    meta = read_metadata(trial)
    ship_name, sensors = meta.get("ship_file", "zeefakkel"), meta.get("sensor_suite", "full")
    return ServiceConfig("demo", ship_name, sensors, load_ship(ship_name), load_sensor_suite(sensors),
                         loopback_config("router", listen_port=port), clock="measurement",
                         datum=metadata_datum(trial), source="navfilter demo")


def accuracy(states: list[dict], trial: Path, settle_s: float = SETTLE_S) -> dict:
    """RMS and max of the position (m) and heading (deg) errors against the trial's low-frequency truth."""
    import numpy as np

    from navfilter.adapters.mcap.trial_log import read_truth

    truth = read_truth(trial)
    t = np.array([s["t"] for s in states])
    keep = t - t[0] > settle_s
    north = np.array([s["north_m"] for s in states]) - np.interp(t, truth["t"], truth["lf_north_m"])
    east = np.array([s["east_m"] for s in states]) - np.interp(t, truth["t"], truth["lf_east_m"])
    psi = np.interp(t, truth["t"], np.unwrap(truth["lf_heading_rad"]))
    heading = np.degrees(np.remainder(np.array([s["heading_rad"] for s in states]) - psi + math.pi, 2 * math.pi)
                         - math.pi)
    pos = np.hypot(north, east)[keep]
    return {"states": int(keep.sum()), "position_rms_m": float(np.sqrt(np.mean(pos**2))),
            "position_max_m": float(pos.max()), "heading_rms_deg": float(np.sqrt(np.mean(heading[keep] ** 2))),
            "heading_max_deg": float(np.abs(heading[keep]).max())}


def _table_row(s: dict, t0: float) -> str:
    return (f"{s['t'] - t0:7.1f}  {math.degrees(s['lat_rad']):10.6f}  {math.degrees(s['lon_rad']):10.6f}  "
            f"{math.degrees(s['heading_rad']) % 360:7.2f}  {s['sog_mps'] * 3600 / 1852:6.2f}  {s['mode']:15s}"
            f"{math.hypot(s['sigma_north_m'], s['sigma_east_m']):7.2f}  {math.degrees(s['sigma_heading_rad']):6.3f}")


def cmd_demo(args) -> int:
    import io

    from navfilter.adapters.zenoh.player import play
    from navfilter.adapters.zenoh.session import loopback_config, open_session
    from navfilter.service import Daemon, JsonLog

    port = free_port()
    config = _demo_config(args.trial, port)
    stop, ready, states, played = threading.Event(), threading.Event(), [], {}
    with open_session(config.zenoh_config) as router:
        daemon = Daemon(config, router, log=JsonLog(io.StringIO()))
        server = threading.Thread(target=daemon.run, args=(stop, ready.set), daemon=True)
        server.start()
        ready.wait(10)
        with open_session(loopback_config("client", connect_port=port)) as client:
            client.declare_subscriber(f"{config.prefix}/state",
                                      lambda sample: states.append(json.loads(sample.payload.to_bytes())))
            player = threading.Thread(target=lambda: played.update(stats=play(
                client, config.prefix, args.trial, rate=args.rate, wait_matching_s=5.0)), daemon=True)
            wall = time.monotonic()
            player.start()
            deadline = wall + 600.0
            print(f"navfilter demo: {args.trial.name} at {args.rate:g}x into the daemon on tcp/127.0.0.1:{port} "
                  f"(prefix {config.prefix}, ship {config.ship_name}, sensors {config.sensors_name})")
            print("   t [s]   lat [deg]   lon [deg]  hdg [deg]  SOG [kn]  mode          sigma pos [m]  hdg [deg]")
            _live_table(states, lambda: time.monotonic() < deadline and (player.is_alive() or (
                "stats" in played and daemon.counters["samples"] < played["stats"].published)))
            stop.set()
            server.join(15)
            time.sleep(0.2)
    wall = time.monotonic() - wall
    if len(states) < 2:
        print("no estimates received", file=sys.stderr)
        return 1
    acc = accuracy(states, args.trial)
    health = daemon.health_message()
    print(f"{len(states)} estimates over {states[-1]['t'] - states[0]['t']:.0f} s of trial in {wall:.1f} s; "
          f"{health['counters']['lines']} lines, decode rejections {health['decode_rejections']}, "
          f"latency p50 {health['latency_ms']['p50']:.1f} ms p99 {health['latency_ms']['p99']:.1f} ms")
    print(f"accuracy against the truth (low-frequency motion, after {SETTLE_S:.0f} s, {acc['states']} estimates): "
          f"position RMS {acc['position_rms_m']:.2f} m, max {acc['position_max_m']:.2f} m; "
          f"heading RMS {acc['heading_rms_deg']:.3f} deg, max {acc['heading_max_deg']:.3f} deg")
    return 0


def _live_table(states: list[dict], running, rows: int = 8, refresh_s: float = 0.25) -> None:
    """One row per 10 s of trial time while ``running()``; on a terminal the block is redrawn in place with
    the newest estimate as its last row, elsewhere rows are appended and the newest printed at the end."""
    tty, shown, t_next, drawn = sys.stdout.isatty(), [], None, False
    while True:
        active = running()
        time.sleep(refresh_s)
        if states:
            t0, newest = states[0]["t"], states[-1]
            t_next = t0 if t_next is None else t_next
            while newest["t"] >= t_next - 1e-6:
                shown.append(next(s for s in reversed(states) if s["t"] <= t_next + 1e-6))
                t_next += 10.0
                if not tty:
                    print(_table_row(shown[-1], t0), flush=True)
            if tty:
                block = [_table_row(s, t0) for s in shown[-rows:]] + [_table_row(newest, t0) + "  <- newest"]
                if drawn:
                    sys.stdout.write(f"\x1b[{rows + 1}F")
                sys.stdout.write("".join(f"{line}\x1b[K\n" for line in block + [""] * (rows + 1 - len(block))))
                sys.stdout.flush()
                drawn = True
            elif not active:
                print(_table_row(newest, t0) + "  <- last", flush=True)
        if not active:
            return


def cmd_bench_service(args) -> int:
    from navfilter.service import IDLE_STRATEGIES

    for idle in IDLE_STRATEGIES if args.idle == "both" else (args.idle,):
        print(f"== daemon with [daemon] idle = \"{idle}\"")
        bench_service(args.minutes, args.rate, idle=idle)
    return 0


def bench_service(minutes: float = 1.0, rate: float = 10.0, latency_s: float = 20.0, idle: str = "sleep",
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
        daemon = subprocess.Popen([sys.executable, "-m", "navfilter.cli", "run", "--config",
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
    if duration_s <= 600.0:
        return SOAK_TRIAL
    from navfilter.cli import main

    path = tmp / "soak.mcap"
    main(["simulate", "--ship", "zeefakkel", "--trial", "survey", "--duration", f"{math.ceil(duration_s)}",
          "--sea-state", "4", "--wind", "10@240", "--current", "0.5@45", "--seed", "12", "--out", str(path)])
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
    return figures | {"inputs_counted_by_daemon": inputs_counted, "nmea_out_received": len(nmea_out),
                      "nmea_out_expected": math.ceil(len(received) / 10)}


def _bench_figures(sent, received, rss_mb: list[float], rate: float, soak_s: float) -> dict:
    """Latency per state: its arrival minus the sending of the first line whose horizon (measurement time
    minus the 0.5 s fusion delay) reaches it; grid gaps and duplicates of the states; RSS during the soak.
    The first state is left out of the latency: it is emitted at initialisation, when the filter first has a
    position and a heading, not when the horizon reaches it."""
    import numpy as np

    delay_s = 0.5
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
    grid = np.round(np.diff(np.unique(t_states)) / 0.1)
    return {**latency, "inputs_sent": len(sent), "states_received": len(received),
            "state_grid_gaps": int(np.sum(grid > 1)), "state_duplicates": int(len(t_states) - len(np.unique(t_states))),
            "soak_s": soak_s, "rate": rate, "rss_mb_soak_start": rss_mb[0] if rss_mb else None,
            "rss_mb_soak_end": rss_mb[-1] if rss_mb else None,
            "rss_growth_mb": rss_mb[-1] - rss_mb[0] if rss_mb else None,
            "rss_mb_at_soak_quarters": [rss_mb[round(q * (len(rss_mb) - 1))] for q in (0, 0.25, 0.5, 0.75, 1)]
            if rss_mb else None}


HANDLERS: dict = {"run": cmd_run, "record": cmd_record, "play": cmd_play, "bridge": cmd_bridge, "demo": cmd_demo,
                  "bench-service": cmd_bench_service}
