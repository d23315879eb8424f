"""The navfilter daemon on Eclipse Zenoh (``navfilter run --config config/navfilter.toml``).

Wiring only: samples of ``nav/<vessel>/nmea/*`` and ``json/*`` go, in arrival order, through the
same ``LiveStream`` as replay (navfilter.adapters.replay.make_stream); its outputs are published:

* ``state``: JSON ``navfilter.State`` of every estimate, on the filter's measurement-time grid at
  ``state_rate_hz``; also a queryable answering the latest state;
* ``health``: JSON ``navfilter.Health`` every 1/``health_rate_hz`` s of wall time and whenever the
  mode or a source's status changes, and a last one at shutdown;
* ``nmea/out``: GGA (quality 6 while dead reckoning), RMC, VTG, HDT, ROT of the integrated solution
  (talker IN, TAG-blocked with its time) at ``nmea_rate_hz``;
* ``config``: a queryable answering the running configuration; ``alive/navfilter``: liveliness token.

Clock (``[filter] clock``): ``arrival`` uses the wall-clock time at which zenoh delivered a
sample (live sensors) and advances the horizon on that clock while no sample comes; lines more
than ``max_clock_offset_s`` from it are rejected. ``measurement`` uses the samples' own (TAG)
times as the clock, exactly as a replay of a text log: for playing recorded logs at any rate.
Bad input is counted (health ``decode_rejections`` and per input key) and logged, never fatal.
Logs are JSON lines on stderr. SIGTERM/SIGINT: inputs closed, the pending measurements fused, outputs
and a last health published, session closed, exit 0.

Threads (``[daemon] idle``): with ``sleep`` (the default) the zenoh callback only time-stamps a sample and
puts it on an unbounded queue; it runs in zenoh's receiving thread (``indirect=False``), because the
default hand-over to a Python thread can drop samples when that thread lags, and the main loop blocks on
the queue. With ``spin`` zenoh keeps the samples in bounded FIFO channels and the main loop polls them
without sleeping: one core busy all the time, for a lower latency (_SpinningReceiver). Either way the
main loop fuses the samples; each
state is published from the Navigator's ``on_state`` hook the moment it is made, before the
rest of the step (the measurement that carried the filter past the grid time is fused after it).
(Fusing inside the callback saves one thread wake-up, ~0.05 ms, but a slow step then
back-pressures the link, and under load samples were lost: measured, so not done.)
"""

from __future__ import annotations

import json
import math
import queue
import sys
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Callable, TextIO

import zenoh

from navfilter.adapters.nmea0183 import encode
from navfilter.adapters.replay import make_stream
from navfilter.adapters.zenoh.keys import (KeyKind, alive_key, check_part, config_key, health_key,
                                           nmea_out_key, source_of, state_key, vessel_prefix)
from navfilter.adapters.zenoh.session import load_config, open_session
from navfilter.config import load_sensor_suite, load_ship, read_toml
from navfilter.core.filter.navigator import FilterOptions, Output
from navfilter.core.filter.stream import JSON, NMEA
from navfilter.core.geodesy import Datum
from navfilter.core.measurement import Kind

CLOCKS = ("arrival", "measurement")
IDLE_STRATEGIES = ("sleep", "spin")
_SPIN_CAPACITY = 100_000  # samples zenoh may hold for a spinning daemon before it back-pressures the link
_SPIN_SWITCH_S = 0.0005  # interpreter switch interval while spinning: how long a query callback waits for the GIL
NODE = "navfilter"
NMEA_TALKER = "IN"  # NMEA 0183 talker of integrated navigation
_DEFAULTS = {
    "vessel": {"name": None, "ship": "zeefakkel", "sensors": "full"},
    "zenoh": {"config": "zenoh.json5"},
    "filter": {"model": "auto", "clock": "arrival", "fusion_delay_s": 0.5, "datum_deg": None,
               "max_clock_offset_s": 60.0},
    "output": {"state_rate_hz": 10.0, "health_rate_hz": 1.0, "nmea_rate_hz": 1.0},
    "daemon": {"idle": "sleep"},
    "timeouts_s": dict(FilterOptions().timeouts_s),
}
_LINGER_S = 0.5  # BLOCK puts drain before the session closes
_LOG_EVERY_S = 1.0  # at most one log line per rejection reason per second


class ConfigError(ValueError):
    """The daemon's TOML configuration is unusable; the message names the file, section and key."""


@dataclass(frozen=True)
class ServiceConfig:
    """The validated daemon configuration (config/navfilter.toml documents every key)."""

    vessel: str
    ship_name: str
    sensors_name: str
    ship: object
    suite: object
    zenoh_config: Path | dict
    model: str = "auto"
    clock: str = "arrival"
    fusion_delay_s: float = 0.5
    datum: Datum | None = None
    max_clock_offset_s: float = 60.0
    state_rate_hz: float = 10.0
    health_rate_hz: float = 1.0
    nmea_rate_hz: float = 1.0
    timeouts_s: dict | None = None
    idle: str = "sleep"
    source: str = "<built in code>"

    @property
    def prefix(self) -> str:
        return vessel_prefix(self.vessel)

    def filter_options(self) -> FilterOptions:
        """The Navigator's options: output period 1/state_rate_hz, the model and the timeouts."""
        return FilterOptions(model=self.model, output_period_s=1.0 / self.state_rate_hz,
                             timeouts_s=dict(self.timeouts_s or FilterOptions().timeouts_s))

    def as_dict(self) -> dict:
        """JSON of the running configuration (the ``config`` queryable): every setting, SI and degrees."""
        settings = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("ship", "suite", "datum")}
        datum = None if self.datum is None else [math.degrees(self.datum.lat_rad), math.degrees(self.datum.lon_rad)]
        zenoh_config = str(self.zenoh_config) if isinstance(self.zenoh_config, Path) else self.zenoh_config
        return settings | {"prefix": self.prefix, "datum_deg": datum, "zenoh_config": zenoh_config,
                           "timeouts_s": dict(self.filter_options().timeouts_s)}


def _number(where: str, value, low: float, high: float = math.inf, low_open: bool = True) -> float:
    """A finite number in (low, high] (or [low, high]), else ConfigError naming the key."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where} must be a number, got {value!r}")
    if value < low or (low_open and value == low) or value > high:
        bound = f"{'>' if low_open else '>='} {low}" + (f" and <= {high}" if high < math.inf else "")
        raise ConfigError(f"{where} must be {bound}, got {value!r}")
    return float(value)


def _file(base: Path, ref: str) -> str | Path:
    """A ship or sensor reference: a name stays a name (config/<kind>/), a path is relative to the TOML file."""
    return base / ref if ref.endswith(".toml") or "/" in ref else ref


def load_service_config(path: str | Path) -> ServiceConfig:
    """``[vessel] [zenoh] [filter] [output] [timeouts_s] [daemon]`` of a daemon TOML, checked (ConfigError says
    what)."""
    path = Path(path)
    try:
        data = read_toml(path)
    except OSError as err:
        raise ConfigError(f"{path}: cannot be read: {err}") from None
    except ValueError as err:  # tomllib.TOMLDecodeError
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    try:
        return _build_config(path, data)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


def _build_config(path: Path, data: dict) -> ServiceConfig:
    unknown = set(data) - set(_DEFAULTS)
    if unknown:
        raise ConfigError(f"unknown sections {sorted(unknown)}; known: {sorted(_DEFAULTS)}")
    merged = {}
    for section, defaults in _DEFAULTS.items():
        given = data.get(section, {})
        if not isinstance(given, dict):
            raise ConfigError(f"[{section}] must be a table")
        extra = set(given) - set(defaults)
        if extra:
            raise ConfigError(f"[{section}] unknown keys {sorted(extra)}; known: {sorted(defaults)}")
        merged[section] = {**defaults, **given}
    vessel, filt, out = merged["vessel"], merged["filter"], merged["output"]
    if merged["daemon"]["idle"] not in IDLE_STRATEGIES:
        raise ConfigError(f"[daemon] idle must be one of {IDLE_STRATEGIES}, got {merged['daemon']['idle']!r}")
    if vessel["name"] is None:
        raise ConfigError("[vessel] name is required (the zenoh prefix is nav/<name>)")
    for key in ("name", "ship", "sensors"):
        if not isinstance(vessel[key], str):
            raise ConfigError(f"[vessel] {key} must be a string, got {vessel[key]!r}")
    try:
        check_part(vessel["name"], "[vessel] name")
    except ValueError as err:
        raise ConfigError(str(err)) from None
    if filt["clock"] not in CLOCKS:
        raise ConfigError(f"[filter] clock must be one of {CLOCKS}, got {filt['clock']!r}")
    if filt["model"] not in ("auto", "kinematic"):
        raise ConfigError(f"[filter] model must be 'auto' or 'kinematic', got {filt['model']!r}")
    datum = filt["datum_deg"]
    if datum is not None:
        if not (isinstance(datum, list) and len(datum) == 2):
            raise ConfigError(f"[filter] datum_deg must be [lat, lon] in degrees, got {datum!r}")
        datum = Datum(math.radians(_number("[filter] datum_deg latitude", datum[0], -90.0, 90.0)),
                      math.radians(_number("[filter] datum_deg longitude", datum[1], -180.0, 180.0, low_open=False)))
    rates = {key: _number(f"[output] {key}", out[key], 0.0, 1000.0) for key in _DEFAULTS["output"]}
    for key in ("health_rate_hz", "nmea_rate_hz"):
        if rates[key] > rates["state_rate_hz"]:
            raise ConfigError(f"[output] {key} must not exceed state_rate_hz ({rates['state_rate_hz']})")
    ratio = rates["state_rate_hz"] / rates["nmea_rate_hz"]
    if abs(ratio - round(ratio)) > 1e-9:
        raise ConfigError(f"[output] state_rate_hz / nmea_rate_hz must be a whole number, is {ratio:g}")
    timeouts = {k: _number(f"[timeouts_s] {k}", v, 0.0) for k, v in merged["timeouts_s"].items()}
    base = path.resolve().parent
    if not isinstance(merged["zenoh"]["config"], str):
        raise ConfigError(f"[zenoh] config must be a path string, got {merged['zenoh']['config']!r}")
    zenoh_path = base / merged["zenoh"]["config"]
    try:
        ship, suite = load_ship(_file(base, vessel["ship"])), load_sensor_suite(_file(base, vessel["sensors"]))
        load_config(zenoh_path)
    except (FileNotFoundError, ValueError) as err:
        raise ConfigError(str(err)) from None
    return ServiceConfig(vessel["name"], vessel["ship"], vessel["sensors"], ship, suite, zenoh_path, filt["model"],
                         filt["clock"], _number("[filter] fusion_delay_s", filt["fusion_delay_s"], 0.0, 60.0, False),
                         datum, _number("[filter] max_clock_offset_s", filt["max_clock_offset_s"], 0.0),
                         rates["state_rate_hz"], rates["health_rate_hz"], rates["nmea_rate_hz"], timeouts,
                         merged["daemon"]["idle"], str(path))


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


def _percentiles_ms(samples_s) -> dict:
    """Nearest-rank p50, p99 and max of durations in s, as ms."""
    ordered = sorted(samples_s)
    if not ordered:
        return {"count": 0, "p50": None, "p99": None, "max": None}
    rank = [ordered[min(len(ordered) - 1, math.ceil(q * len(ordered)) - 1)] * 1e3 for q in (0.5, 0.99)]
    return {"count": len(ordered), "p50": rank[0], "p99": rank[1], "max": ordered[-1] * 1e3}


class Daemon:
    """One daemon on an open session: ``run(stop_event)`` until the event is set (module docstring)."""

    def __init__(self, config: ServiceConfig, session: zenoh.Session, clock: Callable[[], float] = time.time,
                 log: JsonLog | None = None):
        self.config, self.session, self.clock, self.log = config, session, clock, log or JsonLog(clock=clock)
        self.stream = make_stream(config.ship, config.suite, config.filter_options(), config.fusion_delay_s,
                                  config.datum, on_state=self._publish_state,
                                  max_clock_offset_s=config.max_clock_offset_s, max_pending=20_000)
        self._pubs: dict = {}
        self._live = config.clock == "arrival"
        self._samples = (_SpinningReceiver if config.idle == "spin" else _SleepingReceiver)(clock)
        self._latest_state: bytes | None = None
        self._config_json = json.dumps(finite_json(config.as_dict())).encode()
        self.counters = Counter()
        self.inputs: dict[str, Counter] = {}
        self._last_arrival: dict[str, float] = {}
        self._latency_s: deque = deque(maxlen=5000)
        self._log_next: dict[str, float] = {}
        self._suppressed = Counter()
        self._nmea_every = round(config.state_rate_hz / config.nmea_rate_hz)
        self._signature = None
        self._fix_values: dict = {}
        self._started = clock()

    # ----------------------------------------------------------------------------------- zenoh
    def _on_query(self, payload: Callable[[], bytes | None], key: str):
        def reply(query: zenoh.Query) -> None:
            data = payload()
            if data is None:
                query.reply_err(b'{"error": "no state yet"}')
            else:
                query.reply(key, data, encoding=zenoh.Encoding.APPLICATION_JSON)
        return reply

    def run(self, stop: threading.Event, on_ready: Callable[[], None] | None = None) -> Counter:
        """Serve until ``stop`` is set; returns the counters. Closes nothing it did not open."""
        prefix, s = self.config.prefix, self.session
        # REMOTE: the daemon's own subscription nmea/* does not receive its nmea/out
        block = dict(congestion_control=zenoh.CongestionControl.BLOCK, allowed_destination=zenoh.Locality.REMOTE)
        pubs = {"state": s.declare_publisher(state_key(prefix), encoding=zenoh.Encoding.APPLICATION_JSON, **block),
                "health": s.declare_publisher(health_key(prefix), encoding=zenoh.Encoding.APPLICATION_JSON, **block),
                "nmea": s.declare_publisher(nmea_out_key(prefix), encoding=zenoh.Encoding.TEXT_PLAIN, **block)}
        self._pubs = pubs
        queryables = [s.declare_queryable(state_key(prefix), self._on_query(lambda: self._latest_state,
                                                                            state_key(prefix))),
                      s.declare_queryable(config_key(prefix), self._on_query(lambda: self._config_json,
                                                                             config_key(prefix)))]
        subscribers = [s.declare_subscriber(f"{prefix}/{channel}/*", self._samples.handler())
                       for channel in (NMEA, JSON)]
        self._samples.attach(subscribers)
        token = s.liveliness().declare_token(alive_key(prefix, NODE))
        self.log("info", "ready", prefix=prefix, clock=self.config.clock, config=self.config.source)
        if on_ready is not None:
            on_ready()
        tick_s = 1.0 / self.config.state_rate_hz
        next_health = self.clock()
        try:
            while not stop.is_set():
                item = self._samples.next(tick_s)
                if item is not None:
                    self._process(item)
                elif self._live:
                    self._log_events(self.stream.tick(self.clock()))
                changed = self._changed()  # always evaluated: it keeps the last signature
                if changed or self.clock() >= next_health:
                    self._publish_health(pubs["health"])
                    next_health = self.clock() + 1.0 / self.config.health_rate_hz
        finally:
            for subscriber in subscribers:
                subscriber.undeclare()
            for item in self._samples.drain():
                self._process(item)
            self._samples.detach()
            self._log_events(self.stream.flush())
            self._publish_health(pubs["health"], final=True)
            time.sleep(_LINGER_S)
            token.undeclare()
            for declared in (*queryables, *pubs.values()):
                declared.undeclare()
            self.log("info", "stopped", **{k: v for k, v in self.counters.items()})
        return self.counters

    # ----------------------------------------------------------------------------------- samples
    def _process(self, item: tuple[float, str, bytes]) -> None:
        t_arrival_s, key, payload = item
        try:
            kind, source = source_of(key, self.config.prefix)
        except ValueError:
            kind, source = None, None
        if kind not in (KeyKind.NMEA, KeyKind.JSON):
            return  # nmea/out is this daemon's own output
        self.counters["samples"] += 1
        counts = self.inputs.setdefault(key, Counter())
        counts["samples"] += 1
        self._last_arrival[key] = t_arrival_s
        try:
            fed = self.stream.feed(NMEA if kind is KeyKind.NMEA else JSON, source, payload,
                                   t_arrival_s if self._live else None)
        except Exception as err:  # a decoder bug must not stop the daemon: count it, log it, go on
            counts["rejected"] += 1
            self.stream.counts.rejected["internal_error"] += 1
            self.log("error", "internal_error", key=key, error=repr(err))
            return
        counts["measurements"] += len(fed.measurements)
        for m in fed.measurements:
            if m.kind is Kind.POSITION and "n_sats" in m.values:  # GGA's (RMC carries no satellites)
                self._fix_values = dict(m.values)
        for reason, detail in fed.rejections:
            counts["rejected"] += 1
            self._log_rejection(key, reason, detail)
        self._log_events(fed.outputs)
        self._latency_s.append(self.clock() - t_arrival_s)

    def _log_rejection(self, key: str, reason: str, detail: str) -> None:
        now = self.clock()
        if now < self._log_next.get(reason, -math.inf):
            self._suppressed[reason] += 1
            return
        self._log_next[reason] = now + _LOG_EVERY_S
        self.log("warning", "rejected", key=key, reason=reason, detail=detail[:200],
                 suppressed_since_last=self._suppressed.pop(reason, 0))

    def _log_events(self, outputs: list[Output]) -> None:
        """Log the events among a step's outputs (its states went out through ``_publish_state``)."""
        for out in outputs:
            if out.kind != "state":
                self.log("info", out.values.get("event", "event"), t_meas=out.t_s,
                         **finite_json({k: v for k, v in out.values.items() if k != "event"}))

    def _publish_state(self, out: Output) -> None:
        """The Navigator's ``on_state``: publish an estimate the moment it is made (and NMEA at its rate)."""
        pubs = self._pubs
        data = json.dumps(state_message(self.config.vessel, out)).encode()
        pubs["state"].put(data)
        self._latest_state = data
        if self.counters["states"] % self._nmea_every == 0:
            try:
                text = "".join(line + "\r\n" for line in nmea_lines(out.t_s, out.values, self._fix_values))
            except ValueError as err:  # a value NMEA cannot carry: skip this output, never stop
                self.log("error", "nmea_out_failed", t_meas=out.t_s, error=str(err))
            else:
                pubs["nmea"].put(text)
                self.counters["nmea_out"] += 1
        self.counters["states"] += 1

    # ----------------------------------------------------------------------------------- health
    def _changed(self) -> bool:
        nav = self.stream.navigator
        if nav is None:
            return False
        statuses = tuple(sorted((name, h.status.value) for name, h in nav.health.sources.items()))
        signature = (nav.mode(nav.t_s or 0.0)[0], statuses)
        changed, self._signature = signature != self._signature, signature
        return changed

    def health_message(self, final: bool = False) -> dict:
        """``navfilter.Health``: the filter's report (per-source status, NIS, rejections, mode, time since the
        last fix) and the daemon's counters (inputs, decode rejections, latency sample -> publication)."""
        now, nav, counts = self.clock(), self.stream.navigator, self.stream.counts
        report = nav.health_report() if nav is not None else {"t": None, "mode": "not_initialised",
                                                               "time_since_fix_s": None, "rejections": {},
                                                               "sources": {}}
        inputs = {key: {**c, "age_s": now - self._last_arrival[key]} for key, c in self.inputs.items()}
        return finite_json({
            "t": report["t"], "t_wall": now, "vessel": self.config.vessel, "final": final,
            "initialised": nav is not None and nav.t_s is not None, "mode": report["mode"],
            "time_since_fix_s": report["time_since_fix_s"], "sources": report["sources"],
            "filter_rejections": report["rejections"], "decode_rejections": dict(counts.rejected),
            "ignored": dict(counts.ignored), "measurements": dict(counts.measurements), "inputs": inputs,
            "counters": {"samples": self.counters["samples"], "lines": counts.lines,
                         "json_messages": counts.json_messages, "states": self.counters["states"],
                         "nmea_out": self.counters["nmea_out"], "health": self.counters["health"],
                         "queue": self._samples.waiting()},
            "latency_ms": _percentiles_ms(self._latency_s), "uptime_s": now - self._started})

    def _publish_health(self, publisher: zenoh.Publisher, final: bool = False) -> None:
        self.counters["health"] += 1
        publisher.put(json.dumps(self.health_message(final)).encode())


def _received(clock: Callable[[], float], sample: zenoh.Sample) -> tuple[float, str, bytes]:
    """(arrival time, key, payload) of a sample, time-stamped now: what the main loop processes."""
    return clock(), str(sample.key_expr), sample.payload.to_bytes()


class _SleepingReceiver:
    """Idle strategy ``sleep``: zenoh's receiving thread time-stamps each sample and puts it on an unbounded
    queue (a callback with ``indirect=False``); the main loop blocks on the queue until a sample or a tick."""

    def __init__(self, clock: Callable[[], float]):
        self._clock, self._queue = clock, queue.SimpleQueue()

    def handler(self) -> zenoh.handlers.Callback:
        return zenoh.handlers.Callback(self._on_sample, indirect=False)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._queue.put(_received(self._clock, sample))

    def attach(self, subscribers: list) -> None:
        """Nothing to keep: the callbacks fill the queue."""

    def detach(self) -> None:
        """Nothing to undo."""

    def next(self, timeout_s: float) -> tuple[float, str, bytes] | None:
        """(arrival time, key, payload) of the next sample, or None after ``timeout_s`` without one."""
        try:
            return self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def drain(self):
        """The samples still queued once the subscribers are undeclared."""
        while not self._queue.empty():
            yield self._queue.get_nowait()

    def waiting(self) -> int:
        return self._queue.qsize()


class _SpinningReceiver:
    """Idle strategy ``spin``: zenoh holds the samples in one bounded FIFO channel per subscriber (filled
    without Python, back-pressuring the link when full) and the main loop polls them without ever sleeping.

    It keeps one core busy all the time and buys latency: on a virtual machine each sleep and wake-up
    (a system call) leaves the interpreter's caches and branch predictors cold, and the hand-over to a
    sleeping thread costs a wake-up (docs/zenoh.md, "Latency"). A sample is time-stamped when it is taken
    off its channel: at most one sample's processing after its arrival."""

    def __init__(self, clock: Callable[[], float]):
        self._clock, self._channels, self._switch_s = clock, [], None

    def handler(self) -> zenoh.handlers.FifoChannel:
        return zenoh.handlers.FifoChannel(_SPIN_CAPACITY)

    def attach(self, subscribers: list) -> None:
        """Poll these subscribers' channels; the interpreter hands the GIL to a waiting thread (a query's
        callback) after 0.5 ms instead of 5 ms, as the spinning loop never releases it by itself."""
        self._channels = [subscriber.handler for subscriber in subscribers]
        self._switch_s = sys.getswitchinterval()
        sys.setswitchinterval(_SPIN_SWITCH_S)

    def detach(self) -> None:
        if self._switch_s is not None:
            sys.setswitchinterval(self._switch_s)

    def next(self, timeout_s: float) -> tuple[float, str, bytes] | None:
        """As _SleepingReceiver.next, polling; the channel that gave a sample is polled last next time."""
        channels, deadline = self._channels, time.monotonic() + timeout_s
        while True:
            for i, channel in enumerate(channels):
                sample = channel.try_recv()
                if sample is not None:
                    channels.append(channels.pop(i))
                    return _received(self._clock, sample)
            if time.monotonic() >= deadline:
                return None

    def drain(self):
        """The samples still in the channels once the subscribers are undeclared (then a channel raises when
        empty)."""
        for channel in self._channels:
            while True:
                try:
                    sample = channel.try_recv()
                except zenoh.ZError:
                    break
                if sample is None:
                    break
                yield _received(self._clock, sample)

    def waiting(self) -> None:
        """Unknown: zenoh's channel does not tell its length."""
        return None


def serve(config: ServiceConfig, stop: threading.Event, on_ready: Callable[[], None] | None = None,
          log: JsonLog | None = None) -> Counter:
    """Open the configured zenoh session (loopback policy checked), run a Daemon until ``stop``, close."""
    with open_session(config.zenoh_config) as session:
        return Daemon(config, session, log=log).run(stop, on_ready)
