"""An estimate as NMEA 0183 sentences, with honest integrity (IEC 61162-1 / NMEA 0183 v4.10).

``estimate_sentences`` is pure: one estimate (the Navigator's state values) and the GNSS
receiver's last fix in, sentence strings out. ``NmeaSchedule`` says which sentences are due at
an estimate's time, from per-sentence rates; ``EstimateNmea`` ties the two together for the daemon.

What the output claims, and why:

* **Position usable** while the estimate has a finite position whose 1-sigma error-ellipse
  semi-major axis is at most ``max_position_sigma_m``. Beyond that a navigator should not
  steer by it: RMC status V, GGA quality 0, GNS/RMC/VTG mode N, position fields empty (what a
  receiver without a fix sends), so chart plotters raise their "no fix" alarm.
* **GPS aided** (mode ``full`` or ``no_heading``): GGA quality is the receiver's own (1, 2, 3,
  4 or 5; otherwise 1), satellites and HDOP are the receiver's last fix, RMC/VTG/GNS mode the
  matching FAA letter (A, D, P, R, F).
* **Dead reckoning** (``dead_reckoning`` or ``model_only``): GGA quality 6 with the satellite
  and HDOP fields EMPTY (there is no satellite geometry to report; ``0.00`` would claim a
  perfect one), RMC/VTG/GNS mode E, RMC status A while usable (the u-blox convention for a
  sensor-aided DR fix; an ECDIS shows it as estimated), RMC/GNS navigational status C (caution;
  S safe while aided, V not valid).
* **GST** carries the filter's own position sigmas (lat = north, lon = east, ellipse from the
  2x2 position covariance when ``cov_north_east_m2`` is in the estimate, else the axes);
  its RMS field is the horizontal RMS sqrt(sigma_n^2 + sigma_e^2), altitude sigma empty.
  GBS (standard since NMEA 3.0) repeats the north/east sigmas as the expected latitude/longitude
  errors: gpsd reads them as TPV ``epy``/``epx``; gpsd does not fold GST into TPV.
* **EPE**: ``$PSRFEPE`` with the horizontal RMS as EHPE and HDOP empty, the one sentence gpsd
  reads into TPV ``eph`` without an HDOP; without it gpsd's ``eph`` is HDOP x UERE of the last
  fix that had an HDOP (stale while dead reckoning). Consumers ignore proprietary sentences they
  do not know; a rate of 0 leaves it out.
* **Heading**: THS mode A while a gyrocompass aids the heading (``full``, ``dead_reckoning``),
  E while the heading is itself dead reckoned (``no_heading``, ``model_only``), V when its
  sigma exceeds ``max_heading_sigma_rad``. HDT cannot say "estimated", so it is sent only
  while THS would say A; ROT is status V when the heading is not valid.
* **VDR**: set = the direction the estimated current flows toward, drift its speed.
* **MWD**: the true wind, only while an anemometer's true wind is in use (``wind_input``).
* **VRU**: roll/pitch/heave as ``$PASHR`` or TSS1 when ``vru_format`` names one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from navfilter.adapters.nmea0183 import encode
from navfilter.core.sensors.vru import VRU_SENTENCES

AIDED_MODES = ("full", "no_heading")
"""Navigator modes in which GPS aids the position."""
GYRO_MODES = ("full", "dead_reckoning")
"""Navigator modes in which a gyrocompass aids the heading."""

DEFAULT_RATES_HZ: Mapping[str, float] = {
    "GGA": 1.0, "RMC": 1.0, "VTG": 1.0, "GNS": 1.0, "GST": 1.0, "GBS": 1.0, "EPE": 1.0, "ZDA": 1.0,
    "HDT": 10.0, "THS": 10.0, "ROT": 10.0, "VDR": 1.0, "MWD": 1.0, "VRU": 10.0,
}
"""Sentence -> output rate in Hz, in the order they are sent within an estimate. ``VRU`` is the
configured motion-sensor sentence, ``EPE`` the $PSRFEPE error estimate. GBS and EPE come after
GGA/RMC because gpsd ties them to the fix of the same time."""
SENTENCES = tuple(DEFAULT_RATES_HZ)
_FAA_MODE_OF_QUALITY = {1: "A", 2: "D", 3: "P", 4: "R", 5: "F"}
_FIX_QUALITIES = tuple(_FAA_MODE_OF_QUALITY)
_TSS1_STATUS = {"full": "F", "no_heading": "G", "dead_reckoning": "H", "model_only": "U"}


@dataclass(frozen=True)
class NmeaOutOptions:
    """What the NMEA output sends: talker, sentences with their rates, TAG blocks, limits."""

    talker: str = "IN"
    rates_hz: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_RATES_HZ))
    tag_blocks: bool = False
    tag_source: str = "navfilter"
    vru_format: str | None = None
    max_position_sigma_m: float = 100.0
    max_heading_sigma_rad: float = math.radians(10.0)

    def __post_init__(self):
        if len(self.talker) != 2 or not self.talker.isascii() or not self.talker.isalpha() \
                or not self.talker.isupper():
            raise ValueError(f"NMEA talker must be two upper-case letters, got {self.talker!r}")
        unknown = sorted(set(self.rates_hz) - set(SENTENCES))
        if unknown:
            raise ValueError(f"unknown NMEA output sentences {unknown}; known: {', '.join(SENTENCES)}")
        if any(not math.isfinite(rate) or rate < 0.0 for rate in self.rates_hz.values()):
            raise ValueError("NMEA output rates must be finite and >= 0 Hz")
        if self.vru_format is not None and self.vru_format not in VRU_SENTENCES:
            raise ValueError(f"VRU format must be one of {VRU_SENTENCES} or None, got {self.vru_format!r}")
        if not self.max_position_sigma_m > 0.0 or not self.max_heading_sigma_rad > 0.0:
            raise ValueError("validity limits must be > 0")


@dataclass(frozen=True)
class PositionErrors:
    """1-sigma horizontal errors in m and the ellipse's major-axis orientation (rad, from north)."""

    north_m: float
    east_m: float
    major_m: float
    minor_m: float
    orientation_rad: float

    @property
    def horizontal_rms_m(self) -> float:
        return math.hypot(self.north_m, self.east_m)


def position_errors(values: Mapping) -> PositionErrors:
    """The error ellipse of the 2x2 north/east covariance (eigen-decomposition in closed form)."""
    var_n, var_e = values["sigma_north_m"] ** 2, values["sigma_east_m"] ** 2
    cov = float(values.get("cov_north_east_m2", 0.0))
    half_diff = 0.5 * (var_n - var_e)
    radius = math.hypot(half_diff, cov)
    mean = 0.5 * (var_n + var_e)
    orientation = 0.5 * math.atan2(2.0 * cov, var_n - var_e)  # clockwise from north, toward east
    return PositionErrors(values["sigma_north_m"], values["sigma_east_m"], math.sqrt(mean + radius),
                          math.sqrt(max(mean - radius, 0.0)), orientation)


def estimate_sentences(t_s: float, values: Mapping, fix_values: Mapping, options: NmeaOutOptions,
                       kinds=None) -> list[str]:
    """The sentences ``kinds`` (default: every one with a rate > 0) of the estimate at ``t_s``.

    ``values``: the Navigator's state values; ``fix_values``: the values of the receiver's
    last GGA position (``quality``, ``n_sats``, ``hdop``), empty when none. Sentences without
    the data they need (no wind in use, no VRU format) are left out. Raises ValueError for a
    value NMEA cannot carry (non-finite, out of range)."""
    kinds = [k for k, rate in options.rates_hz.items() if rate > 0.0] if kinds is None else list(kinds)
    talker, mode = options.talker, values["mode"]
    errors = position_errors(values)
    lat, lon = values["lat_rad"], values["lon_rad"]
    usable = math.isfinite(lat) and math.isfinite(lon) and errors.major_m <= options.max_position_sigma_m
    aided = mode in AIDED_MODES
    quality, n_sats, hdop = _fix_integrity(usable, aided, fix_values)
    faa = {0: "N", 6: "E"}.get(quality) or _FAA_MODE_OF_QUALITY[quality]
    heading_mode = _heading_mode(values, options)
    sog, cog, heading = values["sog_mps"], values["cog_rad"], values["heading_rad"]
    nav_status = "V" if not usable else ("S" if aided else "C")
    out = []
    for kind in kinds:
        if kind == "GGA":
            out.append(encode.gga(t_s, lat, lon, quality, n_sats, hdop, 0.0, talker=talker))
        elif kind == "RMC":
            out.append(encode.rmc(t_s, lat, lon, sog, cog, valid=usable, talker=talker, mode=faa,
                                  nav_status=nav_status))
        elif kind == "VTG":
            out.append(encode.vtg(sog, cog, talker=talker, mode=faa))
        elif kind == "GNS":
            out.append(encode.gns(t_s, lat, lon, faa, n_sats, hdop, 0.0, nav_status=nav_status, talker=talker))
        elif kind == "GST":
            out.append(encode.gst(t_s, errors.horizontal_rms_m, errors.major_m, errors.minor_m, errors.orientation_rad,
                                  errors.north_m, errors.east_m, None, talker=talker))
        elif kind == "GBS":
            out.append(encode.gbs(t_s, errors.north_m, errors.east_m, None, talker=talker))
        elif kind == "EPE":
            out.append(encode.psrfepe(t_s, errors.horizontal_rms_m, valid=usable))
        elif kind == "ZDA":
            out.append(encode.zda(t_s, talker=talker))
        elif kind == "HDT":
            if heading_mode == "A":
                out.append(encode.hdt(heading, talker=talker))
        elif kind == "THS":
            out.append(encode.ths(heading, heading_mode, talker=talker))
        elif kind == "ROT":
            out.append(encode.rot(values["r_radps"], valid=heading_mode != "V", talker=talker))
        elif kind == "VDR":
            current_n, current_e = values["current_n_mps"], values["current_e_mps"]
            out.append(encode.vdr(math.atan2(current_e, current_n), math.hypot(current_n, current_e), talker=talker))
        elif kind == "MWD":
            if "wind_speed_mps" in values and values.get("wind_input", 1.0):
                out.append(encode.mwd(values["wind_from_rad"], values["wind_speed_mps"], talker=talker))
        elif kind == "VRU":
            out.extend(_vru(t_s, values, options, aided))
        else:
            raise ValueError(f"unknown NMEA output sentence {kind!r}")
    return out


def _fix_integrity(usable: bool, aided: bool, fix_values: Mapping) -> tuple[int, int | None, float | None]:
    """(GGA quality, satellites, HDOP): None for a field that must be sent empty."""
    if not usable:
        return 0, None, None
    if not aided:
        return 6, None, None
    receiver = fix_values.get("quality")
    quality = int(receiver) if receiver is not None and int(receiver) in _FIX_QUALITIES else 1
    n_sats, hdop = fix_values.get("n_sats"), fix_values.get("hdop")
    n_sats = None if n_sats is None or not math.isfinite(n_sats) else int(min(max(n_sats, 0), 99))
    hdop = None if hdop is None or not math.isfinite(hdop) or hdop <= 0.0 else float(hdop)
    return quality, n_sats, hdop


def _heading_mode(values: Mapping, options: NmeaOutOptions) -> str:
    sigma = values["sigma_heading_rad"]
    if not math.isfinite(values["heading_rad"]) or not sigma <= options.max_heading_sigma_rad:
        return "V"
    return "A" if values["mode"] in GYRO_MODES else "E"


def _vru(t_s: float, values: Mapping, options: NmeaOutOptions, aided: bool) -> list[str]:
    roll, pitch, heave = values.get("roll_rad"), values.get("pitch_rad"), values.get("heave_m")
    if options.vru_format is None or roll is None or pitch is None:
        return []
    heave = 0.0 if heave is None else heave
    if options.vru_format == "TSS1":
        return [encode.tss1(heave, roll, pitch, status=_TSS1_STATUS.get(values["mode"], "U"))]
    return [encode.pashr(t_s, values["heading_rad"], roll, pitch, heave, None, None, values["sigma_heading_rad"],
                         aiding=1 if aided else 0, imu_status=1)]


class NmeaSchedule:
    """Which sentences are due at an estimate's time: a sentence at rate R Hz goes out with the
    first estimate in each 1/R-second slot of the measurement clock (so 1 Hz sentences follow
    whole UTC seconds). A time that goes back (a new replay) starts new slots."""

    def __init__(self, rates_hz: Mapping[str, float]):
        self._rates = {kind: rate for kind, rate in rates_hz.items() if rate > 0.0}
        self._slot: dict[str, int] = {}

    def due(self, t_s: float) -> list[str]:
        due = []
        for kind, rate in self._rates.items():
            slot = math.floor(t_s * rate + 1e-9)
            if self._slot.get(kind) != slot:
                self._slot[kind] = slot
                due.append(kind)
        return due


class EstimateNmea:
    """The daemon's NMEA output: due sentences of each estimate, framed for one transport."""

    def __init__(self, options: NmeaOutOptions):
        self.options = options
        self._schedule = NmeaSchedule(options.rates_hz)

    def lines(self, t_s: float, values: Mapping, fix_values: Mapping) -> list[str]:
        """The sentences due at ``t_s`` (no CR/LF, untagged); empty when none is due."""
        kinds = self._schedule.due(t_s)
        return estimate_sentences(t_s, values, fix_values, self.options, kinds) if kinds else []

    def payload(self, lines, t_s: float) -> bytes:
        """The lines framed for a network transport: TAG-blocked only when ``tag_blocks``."""
        return frame(lines, t_s, self.options.tag_source if self.options.tag_blocks else None)


def frame(lines, t_s: float, tag_source: str | None = None) -> bytes:
    """Lines as one CR/LF-terminated payload, each TAG-blocked with ``t_s`` when ``tag_source``."""
    if tag_source is not None:
        lines = [encode.with_tag(tag_source, t_s, line) for line in lines]
    return "".join(line + "\r\n" for line in lines).encode("ascii")
