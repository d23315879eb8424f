"""What every navfilter command line shares: argument types with units, repository paths, zenoh tool options
and stopping on signals (imported by navfilter.cli and navfilter.cli_service, which import not each other
but this).

Units at this edge: speeds in m/s or with a ``kn`` suffix, angles in degrees, durations in seconds (or with
``s``/``min``/``h``). Directions: ``SPEED@DEGREES``, clockwise from north.
"""

from __future__ import annotations

import argparse
import math
import signal
import socket
import threading
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CLIENT_CONFIG = "config/zenoh-client.json5"
VESSEL = "zeefakkel"  # the key prefix nav/<vessel> of the zenoh tools


def parse_speed(text: str) -> float:
    """'10kn' -> 5.144 m/s; '5' or '5mps' -> 5 m/s."""
    from navfilter.adapters.nmea0183.encode import KNOT_MPS  # here: the command line starts without numpy

    value = text.strip().lower()
    if value.endswith("kn") or value.endswith("kt"):
        return float(value[:-2]) * KNOT_MPS
    return float(value.removesuffix("m/s").removesuffix("mps"))


def parse_duration(text: str) -> float:
    value = text.strip().lower()
    for suffix, scale in (("min", 60.0), ("h", 3600.0), ("s", 1.0)):
        if value.endswith(suffix):
            return float(value[: -len(suffix)]) * scale
    return float(value)


def parse_vector(text: str) -> tuple[float, float]:
    """'SPEED@DIRECTION' -> (speed m/s, direction rad)."""
    try:
        speed, direction = text.split("@")
        return parse_speed(speed), math.radians(float(direction))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected SPEED@DEGREES, got {text!r}") from exc


def parse_datum(text: str):
    from navfilter.core.geodesy import Datum

    lat, lon = (float(x) for x in text.split(","))
    if not (-90 < lat < 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"datum out of range: {text}")
    return Datum(math.radians(lat), math.radians(lon))


def repo_path(text: str) -> Path:
    """A path as given if it exists, else relative to the repository (defaults work from any directory)."""
    path = Path(text)
    return path if path.exists() or path.is_absolute() else REPO / path


def add_tool_args(p) -> None:
    """``--zenoh`` (client config) and ``--vessel`` (key prefix) of a command that talks to the router."""
    p.add_argument("--zenoh", type=repo_path, default=CLIENT_CONFIG, help="zenoh client config (JSON5)")
    p.add_argument("--vessel", default=VESSEL, help="key prefix nav/<vessel>")


def given(args, **parameters: str) -> dict:
    """``{parameter: value}`` of the options (``option=parameter``) given on the command line: an option left
    out (None) is not passed, so the called function's own default applies, its one home."""
    return {parameter: getattr(args, option) for option, parameter in parameters.items()
            if getattr(args, option) is not None}


def stop_on_signals(duration_s: float | None = None) -> threading.Event:
    """An event set on SIGTERM or SIGINT (or after ``duration_s``): the command stops cleanly, exit 0."""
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
