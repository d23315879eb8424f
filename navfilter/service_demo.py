"""``navfilter demo``: the daemon, a player and a live table in one process, over loopback.

The trial (an MCAP with a /truth channel) is played at ``rate`` x into a daemon on a router on
tcp/127.0.0.1; the states it publishes are shown as a table, one row per 10 s of trial time, and the run
ends with the accuracy of the estimates against the trial's low-frequency truth.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from pathlib import Path

from navfilter import resources
from navfilter.cli_args import free_port, trial_truth
from navfilter.errors import UserError

DEMO_TRIAL = resources.trial()
SETTLE_S = 30.0  # accuracy is reported after the filter has settled


def _demo_config(trial: Path, port: int):
    from navfilter.adapters.mcap.trial_log import read_metadata
    from navfilter.adapters.replay import metadata_datum
    from navfilter.adapters.zenoh.session import loopback_config
    from navfilter.config import load_sensor_suite, load_ship
    from navfilter.service_config import ServiceConfig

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
    from navfilter.adapters.nmea0183.encode import KNOT_MPS

    return (f"{s['t'] - t0:7.1f}  {math.degrees(s['lat_rad']):10.6f}  {math.degrees(s['lon_rad']):10.6f}  "
            f"{math.degrees(s['heading_rad']) % 360:7.2f}  {s['sog_mps'] / KNOT_MPS:6.2f}  {s['mode']:15s}"
            f"{math.hypot(s['sigma_north_m'], s['sigma_east_m']):7.2f}  {math.degrees(s['sigma_heading_rad']):6.3f}")


def run_demo(trial: Path, rate: float) -> int:
    """Play ``trial`` at ``rate`` x into a daemon in this process, print the table and the accuracy; exit code."""
    import io

    from navfilter.adapters.zenoh.player import play
    from navfilter.adapters.zenoh.session import loopback_config, open_session
    from navfilter.service import Daemon
    from navfilter.service_messages import JsonLog

    trial_truth(trial, "--trial", "demo")  # the accuracy at the end needs it: checked before the run
    port = free_port()
    config = _demo_config(trial, port)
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
                client, config.prefix, trial, rate=rate, wait_matching_s=5.0)), daemon=True)
            wall = time.monotonic()
            player.start()
            deadline = wall + 600.0
            print(f"navfilter demo: {trial.name} at {rate:g}x into the daemon on tcp/127.0.0.1:{port} "
                  f"(prefix {config.prefix}, ship {config.ship_name}, sensors {config.sensors_name})")
            print("   t [s]   lat [deg]   lon [deg]  hdg [deg]  SOG [kn]  mode          sigma pos [m]  hdg [deg]")
            _live_table(states, lambda: time.monotonic() < deadline and (player.is_alive() or (
                "stats" in played and daemon.counters["samples"] < played["stats"].published)))
            stop.set()
            server.join(15)
            time.sleep(0.2)
    wall = time.monotonic() - wall
    if len(states) < 2:
        raise UserError(f"no estimates from the daemon in {wall:.0f} s: does {trial} hold GPS and gyrocompass "
                        "lines? (navfilter replay shows what the filter makes of it)")
    acc = accuracy(states, trial)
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
