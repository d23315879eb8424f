"""The daemon's NMEA 0183 output (``[output.nmea]`` of navfilter.toml): its settings and its wiring.

``NmeaOutConfig`` is the validated ``[output.nmea]`` table; its defaults are those of
``NmeaOutOptions`` / ``DEFAULT_RATES_HZ`` (navfilter.adapters.nmea0183.estimate_out) and of the
transports (navfilter.adapters.nmea_out): one home each. ``DaemonNmea`` makes the due sentences
of each estimate and sends them on zenoh ``nmea/out`` (always TAG-blocked with the estimate's time:
zenoh subscribers, the recorder and ``navfilter play`` rely on it) and on the UDP/TCP transports
(TAG blocks only with ``tag_blocks = true``: chart plotters and gpsd read plain sentences).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Callable, Mapping

from navfilter.adapters.nmea0183.estimate_out import DEFAULT_RATES_HZ, SENTENCES, EstimateNmea, NmeaOutOptions, frame
from navfilter.adapters.nmea_out import DEFAULT_MAX_BACKLOG_BYTES, NmeaTransports, parse_endpoint
from navfilter.core.validate import ConfigError

SECTION = "[output.nmea]"


@dataclass(frozen=True)
class NmeaOutConfig:
    """``[output.nmea]``: transports ("" = off) and what is sent (config/navfilter.toml documents each key)."""

    udp: str = ""
    udp_broadcast: bool = False
    tcp: str = ""
    tcp_max_backlog_bytes: int = DEFAULT_MAX_BACKLOG_BYTES
    tag_blocks: bool = NmeaOutOptions.tag_blocks
    talker: str = NmeaOutOptions.talker
    max_position_sigma_m: float = NmeaOutOptions.max_position_sigma_m
    max_heading_sigma_deg: float = math.degrees(NmeaOutOptions.max_heading_sigma_rad)
    rates_hz: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_RATES_HZ))

    def options(self, tag_source: str, vru_format: str | None) -> NmeaOutOptions:
        return NmeaOutOptions(talker=self.talker, rates_hz=dict(self.rates_hz), tag_blocks=self.tag_blocks,
                              tag_source=tag_source, vru_format=vru_format,
                              max_position_sigma_m=self.max_position_sigma_m,
                              max_heading_sigma_rad=math.radians(self.max_heading_sigma_deg))

    def as_dict(self) -> dict:
        return asdict(self) | {"rates_hz": dict(self.rates_hz)}


def nmea_defaults() -> dict:
    """The ``[output.nmea]`` table of defaults as the TOML states it (``rates_hz`` a sub-table)."""
    return NmeaOutConfig().as_dict()


def parse_nmea_section(given) -> NmeaOutConfig:
    """``[output.nmea]`` (with ``[output.nmea.rates_hz]`` merged over DEFAULT_RATES_HZ) checked; ConfigError
    names the key."""
    if not isinstance(given, dict):
        raise ConfigError(f"{SECTION} must be a table")
    defaults = nmea_defaults()
    extra = set(given) - set(defaults)
    if extra:
        raise ConfigError(f"{SECTION} unknown keys {sorted(extra)}; known: {sorted(defaults)}")
    merged = {**defaults, **given}
    for key in ("udp", "tcp", "talker"):
        if not isinstance(merged[key], str):
            raise ConfigError(f"{SECTION} {key} must be a string, got {merged[key]!r}")
    for key in ("udp", "tcp"):
        if merged[key]:
            try:
                parse_endpoint(merged[key])
            except ValueError as err:
                raise ConfigError(f"{SECTION} {key}: {err}") from None
    for key in ("udp_broadcast", "tag_blocks"):
        if not isinstance(merged[key], bool):
            raise ConfigError(f"{SECTION} {key} must be true or false, got {merged[key]!r}")
    backlog = merged["tcp_max_backlog_bytes"]
    if isinstance(backlog, bool) or not isinstance(backlog, int) or backlog < 1:
        raise ConfigError(f"{SECTION} tcp_max_backlog_bytes must be a whole number >= 1, got {backlog!r}")
    for key in ("max_position_sigma_m", "max_heading_sigma_deg"):
        value = merged[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ConfigError(f"{SECTION} {key} must be a number > 0, got {value!r}")
        merged[key] = float(value)
    rates = given.get("rates_hz", {})
    if not isinstance(rates, dict):
        raise ConfigError(f"{SECTION} rates_hz must be a table of sentence = Hz")
    unknown = sorted(set(rates) - set(SENTENCES))
    if unknown:
        raise ConfigError(f"[output.nmea.rates_hz] unknown sentences {unknown}; known: {', '.join(SENTENCES)}")
    for kind, rate in rates.items():
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) or rate < 0:
            raise ConfigError(f"[output.nmea.rates_hz] {kind} must be a number >= 0 (0: not sent), got {rate!r}")
    merged["rates_hz"] = {kind: float(rates.get(kind, rate)) for kind, rate in DEFAULT_RATES_HZ.items()}
    config = NmeaOutConfig(**{f.name: merged[f.name] for f in fields(NmeaOutConfig)})
    try:
        config.options("navfilter", None)
    except ValueError as err:  # e.g. a talker that is not two upper-case letters
        raise ConfigError(f"{SECTION}: {err}") from None
    return config


class DaemonNmea:
    """The NMEA output of one daemon: the builder and the open transports (``close()`` them)."""

    def __init__(self, config: NmeaOutConfig, tag_source: str, vru_format: str | None):
        self.tag_source = tag_source
        self.builder = EstimateNmea(config.options(tag_source, vru_format))
        try:
            self.transports = NmeaTransports(config.udp or None, config.tcp or None, config.udp_broadcast,
                                             config.tcp_max_backlog_bytes)
        except OSError as err:  # a port in use, an address not on this host: the one-line failure names the key
            key = "tcp" if config.tcp else "udp"
            raise OSError(err.errno, err.strerror or str(err), f"{SECTION} {key} = {getattr(config, key)!r}") from None

    def publish(self, t_s: float, values: Mapping, fix_values: Mapping, zenoh_put: Callable[[bytes], None]) -> bool:
        """Send the sentences due at ``t_s``; False when none was due. ValueError: a value NMEA cannot carry."""
        lines = self.builder.lines(t_s, values, fix_values)
        if not lines:
            return False
        zenoh_put(frame(lines, t_s, self.tag_source))
        if self.transports:
            self.transports.send(self.builder.payload(lines, t_s))
        return True

    def poll(self) -> None:
        self.transports.poll()

    def stats(self) -> dict:
        return self.transports.stats()

    def close(self) -> None:
        self.transports.close()
