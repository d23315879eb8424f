"""NMEA 0183 decoding for replay of simulator and real logs: TAG blocks, sentences, TSS1.

Every public function raises only :class:`NmeaError` (a ValueError, with a :class:`Reason`)
for a line it cannot use, whatever the input. A ``Reading`` holds SI values and radians;
angles that devices send as 0-360 degrees (headings, COG, wind angle) are wrapped to
(-pi, pi]. A field sent empty is left out of ``Reading.values``: it never reads as zero.

Signs are those of :mod:`navfilter.adapters.nmea0183.encode`: heave + down (PASHR and TSS1
send + up), roll + starboard down, pitch + bow up, rudder and ROT + to starboard, VBW
transverse + starboard, magnetic deviation and variation + east.
"""

import datetime
import math
import re
from dataclasses import dataclass
from enum import Enum

import pynmea2

from navfilter.adapters.nmea0183.encode import KNOT_MPS, checksum
from navfilter.core.angles import wrap_pi

MAX_LINE_CHARS = 512
"""Longer lines are MALFORMED (NMEA's own limit is 82 characters; some devices exceed it)."""

TAG_MS_THRESHOLD = 1e11
"""TAG ``c:`` above this is milliseconds (1e11 ms is 1973), else seconds: gpsd documents "UNIX
time in seconds or milliseconds"; its example is in seconds, GFW ais-tools write ms."""

_DEG = math.radians(1.0)
_KMH_MPS = 1.0 / 3.6
_MAX_KN = 100.0
_MAX_WIND_MPS = 200.0 * KNOT_MPS
_MAX_ROT_DEG_MIN = 3600.0
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)", re.ASCII)
_INTEGER = re.compile(r"[+-]?[0-9]{1,9}", re.ASCII)
_HHMMSS = re.compile(r"([0-9]{2})([0-9]{2})([0-9]{2}(?:\.[0-9]+)?)", re.ASCII)
_DDMMYY = re.compile(r"([0-9]{2})([0-9]{2})([0-9]{2})", re.ASCII)
_DEG_MIN = re.compile(r"([0-9]{1,3})([0-9]{2}(?:\.[0-9]*)?)", re.ASCII)
_TALKER_ADDRESS = re.compile(r"[A-Z][A-Z0-9][A-Z]{3}", re.ASCII)
_PROPRIETARY_ADDRESS = re.compile(r"P[A-Z0-9]{3,}", re.ASCII)
_TAG_PARAMETER = re.compile(r"([A-Za-z][A-Za-z0-9]*):([^*]*)", re.ASCII)
_TSS1 = re.compile(r":([0-9A-F]{2})([0-9A-F]{4}) ([ -][0-9]{4})([A-Z])([ -][0-9]{4}) ([ -][0-9]{4})",
                   re.ASCII | re.IGNORECASE)
_TORQUE_NAME = re.compile(r"SHAFT_TORQUE_([0-9]{1,2})", re.ASCII)
_TAG_STAMP = re.compile(r"[0-9]{1,16}", re.ASCII)
_SOURCE_AND_STAMP = re.compile(r"s:([^,*]+),c:([0-9]{1,16})", re.ASCII)
"""The TAG block our devices and most others send, checked in one match (same result as the general loop)."""
_HEX_PAIR = re.compile(r"[0-9A-Fa-f]{2}", re.ASCII)


class Reason(str, Enum):
    """Why a line was rejected. NO_FIX: the device flags its data not valid (GGA quality 0, status V, mode N)."""

    BAD_CHECKSUM = "bad_checksum"
    MISSING_CHECKSUM = "missing_checksum"
    MALFORMED = "malformed"
    BAD_TAG = "bad_tag"
    UNKNOWN_TYPE = "unknown_type"
    EMPTY = "empty"
    NO_FIX = "no_fix"
    OUT_OF_RANGE = "out_of_range"


class NmeaError(ValueError):
    """A line that cannot be used; ``reason`` says why."""

    def __init__(self, reason: Reason, detail: str):
        super().__init__(f"{reason.value}: {detail}")
        self.reason = reason


@dataclass(frozen=True)
class TaggedLine:
    """A line split into its optional NMEA 4.10 TAG block (source ``s:``, time ``c:``) and sentence."""

    source: str | None
    t_meas_s: float | None
    sentence: str


@dataclass(frozen=True)
class Transducer:
    """One XDR quadruple: type, value (None when sent empty), units, name."""

    kind: str
    value: float | None
    units: str
    name: str


@dataclass(frozen=True)
class Reading:
    """One decoded sentence in SI and radians; values holds ``t_utc_s`` where date and time are both sent."""

    talker: str
    kind: str
    values: dict[str, float | int | str]
    time_of_day_s: float | None = None
    date: datetime.date | None = None
    transducers: tuple[Transducer, ...] = ()


def split_tag(line: str) -> TaggedLine:
    """NMEA 0183 v4.10 TAG block ``\\s:src,c:time*hh\\`` split off and checked (gpsd AIVDM, "NMEA Tag Blocks").

    The TAG checksum (XOR of the text between the backslashes before ``*``) must match.
    ``c:`` is milliseconds above TAG_MS_THRESHOLD, else seconds. Other parameters (``n:``,
    ``g:``, ``d:``, vendor keys) are checked for form and ignored. Without a TAG block,
    source and time are None."""
    text = _clean(line)
    if not text.startswith("\\"):
        return TaggedLine(None, None, text)
    end = text.find("\\", 1)
    if end < 0 or "*" not in text[1:end]:
        raise NmeaError(Reason.BAD_TAG, "TAG block without closing backslash or checksum")
    body, given = text[1:end].rsplit("*", 1)
    if given.upper() != checksum(body):
        raise NmeaError(Reason.BAD_TAG, f"TAG checksum {given!r} != {checksum(body)}")
    common = _SOURCE_AND_STAMP.fullmatch(body)
    source, stamp = (common[1], common[2]) if common is not None else _tag_parameters(body)
    t_meas_s = None if stamp is None else _tag_time_s(int(stamp))
    sentence = text[end + 1 :].strip()
    if not sentence:
        raise NmeaError(Reason.EMPTY, "TAG block without a sentence")
    return TaggedLine(source, t_meas_s, sentence)


def _tag_parameters(body: str) -> tuple[str | None, str | None]:
    """(source, stamp) of a TAG body: every parameter checked for form and repetition, s: non-empty, c: digits."""
    parameters: dict[str, str] = {}
    for parameter in body.split(","):
        match = _TAG_PARAMETER.fullmatch(parameter)
        if match is None or match[1] in parameters:
            raise NmeaError(Reason.BAD_TAG, f"TAG parameter {parameter!r} malformed or repeated")
        parameters[match[1]] = match[2]
    source, stamp = parameters.get("s"), parameters.get("c")
    if source == "" or (stamp is not None and _TAG_STAMP.fullmatch(stamp) is None):
        raise NmeaError(Reason.BAD_TAG, "TAG s: must be non-empty and c: an unsigned integer")
    return source, stamp


def _tag_time_s(stamp: int) -> float:
    """TAG ``c:`` in seconds: milliseconds above TAG_MS_THRESHOLD, else seconds."""
    return stamp / 1000.0 if stamp > TAG_MS_THRESHOLD else float(stamp)


def parse_sentence(sentence: str) -> Reading:
    """NMEA 0183 v4.10 sentence decoded to SI with ``pynmea2.parse(s, check=True)``.

    Framing and checksum are checked first: without ``*hh`` it is MISSING_CHECKSUM, so a
    truncated ``$HEHDT,27`` is never heading 27. Fields are then read as text at pynmea2's
    field positions and cast strictly (pynmea2 returns the raw string when its own cast
    fails). THS, absent from pynmea2 1.19, is read from the checked fields directly."""
    return _sentence(_clean(sentence))


def _sentence(text: str) -> Reading:
    """:func:`parse_sentence` of a line that already passed ``_clean``."""
    if text[0] != "$":
        reason = Reason.UNKNOWN_TYPE if text[0] == "!" else Reason.MALFORMED
        raise NmeaError(reason, "sentence must start with '$' ('!' AIS encapsulation is not decoded)")
    star = text.rfind("*")
    if star < 0 or star == len(text) - 1:
        raise NmeaError(Reason.MISSING_CHECKSUM, "no '*hh' checksum")
    body, given = text[1:star], text[star + 1 :]
    if _HEX_PAIR.fullmatch(given) is None or "$" in body or "!" in body or "*" in body or "\\" in body:
        raise NmeaError(Reason.MALFORMED, "checksum must be two hex digits, fields without reserved characters")
    if given.upper() != checksum(body):
        raise NmeaError(Reason.BAD_CHECKSUM, f"checksum {given!r} != {checksum(body)}")
    address, *fields = body.split(",")
    if address == "PASHR":
        talker, kind = "", "PASHR"
    elif _TALKER_ADDRESS.fullmatch(address) is not None:
        talker, kind = address[:2], address[2:]
    else:
        proprietary = _PROPRIETARY_ADDRESS.fullmatch(address) is not None
        raise NmeaError(Reason.UNKNOWN_TYPE if proprietary else Reason.MALFORMED, f"address {address!r}")
    if kind not in _DECODERS:
        raise NmeaError(Reason.UNKNOWN_TYPE, f"sentence type {kind!r} is not decoded")
    msg = _Fields(fields, {"heading": 0, "mode": 1}) if kind == "THS" else _pynmea2_fields(text, address, fields)
    transducers = _transducers(msg) if kind == "XDR" else ()
    values = _xdr(transducers) if kind == "XDR" else _DECODERS[kind](msg)
    time_of_day_s = _time_of_day(msg.text("timestamp")) if msg.has("timestamp") else None
    day = _date(msg, kind)
    if day is not None and time_of_day_s is not None:
        values["t_utc_s"] = (day - datetime.date(1970, 1, 1)).days * 86400.0 + time_of_day_s
    return Reading(talker, kind, values, time_of_day_s, day, transducers)


def parse_tss1(text: str) -> Reading:
    """TSS1 motion record ``:XXAAAA SHHHHQSRRRR SPPPP`` (TSS/Teledyne; NovAtel SPAN TSS1 log).

    XX horizontal acceleration, unsigned, 3.83 cm/s^2 per bit; AAAA vertical acceleration,
    two's complement, 0.0625 cm/s^2 per bit, + up; heave cm + up; roll (+ port up) and pitch
    (+ bow up) in 0.01 degree. Heave and vertical acceleration are returned + down."""
    match = _TSS1.fullmatch(_clean(text))
    if match is None:
        raise NmeaError(Reason.MALFORMED, "not a 25-character TSS1 record")
    acc_v_bits = int(match[2], 16) - (0x10000 if int(match[2], 16) >= 0x8000 else 0)
    heave_up_m, roll_deg, pitch_deg = (int(match[group].replace(" ", "")) / 100.0 for group in (3, 5, 6))
    if max(abs(roll_deg), abs(pitch_deg)) > 90.0:
        raise NmeaError(Reason.OUT_OF_RANGE, "TSS1 roll or pitch beyond 90 degrees")
    values = {"heave_m": -heave_up_m, "roll_rad": math.radians(roll_deg), "pitch_rad": math.radians(pitch_deg),
              "acc_h_mps2": int(match[1], 16) * 0.0383, "acc_v_mps2": -acc_v_bits * 0.000625, "status": match[4]}
    return Reading("", "TSS1", values)


def parse_line(line: str) -> tuple[TaggedLine, Reading]:
    """One log line: optional TAG block (split_tag), then a TSS1 record (leading ``:``) or a sentence."""
    tagged = split_tag(line)
    return tagged, parse_tagged(tagged)


def parse_tagged(tagged: TaggedLine) -> Reading:
    """The sentence behind a split TAG block: a TSS1 record (leading ``:``) or an NMEA sentence."""
    sentence = tagged.sentence  # cleaned text: parsed without a second _clean
    return parse_tss1(sentence) if sentence.startswith(":") else _sentence(sentence)


class _Fields:
    """Raw text fields of one sentence, addressed by pynmea2 field name (or index), cast strictly."""

    def __init__(self, data: list[str], names: dict[str, int]):
        self._data, self._names = data, names

    def has(self, name: str) -> bool:
        return name in self._names

    def count(self) -> int:
        return len(self._data)

    def text(self, name: str | int) -> str:
        index = name if isinstance(name, int) else self._names[name]
        return self._data[index] if index < len(self._data) else ""

    def number(self, name: str | int, low: float = -math.inf, high: float = math.inf, scale: float = 1.0):
        """Decimal field within [low, high] in device units, times scale; None when sent empty."""
        index = name if isinstance(name, int) else self._names[name]  # text(name), inlined: the hottest call
        text = self._data[index] if index < len(self._data) else ""
        if text == "":
            return None
        if _NUMBER.fullmatch(text) is None:
            non_finite = text.lower().lstrip("+-") in ("nan", "inf", "infinity")
            raise NmeaError(Reason.OUT_OF_RANGE if non_finite else Reason.MALFORMED, f"{name}={text!r}")
        value = float(text)
        if not (math.isfinite(value) and low <= value <= high):
            raise NmeaError(Reason.OUT_OF_RANGE, f"{name}={text!r} outside [{low}, {high}]")
        return value * scale

    def integer(self, name: str, low: int, high: int) -> int | None:
        """Integer field (at most 9 digits) within [low, high]; None when sent empty."""
        text = self.text(name)
        if text == "":
            return None
        if _INTEGER.fullmatch(text) is None:
            raise NmeaError(Reason.MALFORMED, f"{name}={text!r} is not an integer")
        value = int(text)
        if not low <= value <= high:
            raise NmeaError(Reason.OUT_OF_RANGE, f"{name}={text!r} outside [{low}, {high}]")
        return value

    def bearing(self, name: str) -> float | None:
        """0-360 degrees (heading, course, wind angle) -> radians in (-pi, pi]."""
        value = self.number(name, 0.0, 360.0, _DEG)
        return None if value is None else wrap_pi(value)

    def east_west(self, name: str, direction: str) -> float | None:
        """Deviation/variation of 0-180 degrees with E (+) / W (-) -> radians."""
        value = self.number(name, 0.0, 180.0, _DEG)
        if value is not None and self.text(direction) not in ("E", "W"):
            raise NmeaError(Reason.MALFORMED, f"{direction}={self.text(direction)!r}, expected E or W")
        return value if value is None or self.text(direction) == "E" else -value

    def position(self) -> dict[str, float]:
        if self.text("lat") == "" or self.text("lon") == "":
            raise NmeaError(Reason.NO_FIX, "empty latitude or longitude")
        return {"lat_rad": _deg_min(self.text("lat"), self.text("lat_dir"), "NS", 90.0),
                "lon_rad": _deg_min(self.text("lon"), self.text("lon_dir"), "EW", 180.0)}

    def require_valid(self, status: str | None = "status", mode: str | None = None) -> None:
        """Status field must be A; an NMEA 2.3 mode indicator N (data not valid) is NO_FIX too."""
        if (status is not None and self.text(status) != "A") or (mode is not None and self.text(mode) == "N"):
            raise NmeaError(Reason.NO_FIX, "data flagged not valid (status V or mode N)")


def _clean(line) -> str:
    if not isinstance(line, str):
        raise NmeaError(Reason.MALFORMED, f"expected str, got {type(line).__name__}")
    text = line.strip()
    if not text:
        raise NmeaError(Reason.EMPTY, "empty line")
    if len(text) > MAX_LINE_CHARS or not text.isascii() or not text.isprintable():
        raise NmeaError(Reason.MALFORMED, "line too long or not printable ASCII")
    return text


_TALKER_INIT = pynmea2.TalkerSentence.__init__
_ASH, _ASHRATT = pynmea2.types.proprietary.ash.ASH, pynmea2.types.proprietary.ash.ASHRATT


def _pynmea2_fields(text: str, address: str, fields: list[str]) -> _Fields:
    """The sentence's fields, addressed by the names of pynmea2's class for its type.

    ``text`` has passed the checks of :func:`_sentence`: ``$``, the address (a talker address
    not starting with P, or PASHR) before the first comma, fields without ``$!*\\``, one ``*``
    and a matching two-digit checksum. For such text ``pynmea2.parse(text, check=True)``
    is known to reach its class dispatch with exactly these fields (its regex framing and its
    second checksum cannot fail), so that dispatch is done directly: the talker class for the
    type (its fields as they are when it keeps pynmea2's plain constructor, which only stores
    them), or for PASHR the class the ``ASH`` constructor picks (``ASHRATT`` for an attitude, when no
    ``ASHR<type>`` class claims the first field and ``ASHRATT.match`` accepts it: its constructor only
    stores ``["R", *fields]``; any other choice is constructed and rejected). Anything else
    (no comma, a talker address starting with P, a type pynmea2 lacks) goes through
    ``pynmea2.parse`` itself.
    ``tests/test_nmea_decode.py`` checks both routes agree on mutated and random lines."""
    kind = "PASHR" if address == "PASHR" else address[2:]
    talker_class = pynmea2.TalkerSentence.sentence_types.get(kind)
    if fields and address[0] != "P" and talker_class is not None:
        if talker_class.__init__ is _TALKER_INIT and talker_class.__new__ is object.__new__:
            return _Fields(list(fields), talker_class.name_to_idx)  # its constructor only keeps list(fields)
        return _typed_fields(lambda: talker_class(address[:2], kind, fields), kind)
    if fields and address == "PASHR":
        ash = pynmea2.ProprietarySentence.sentence_types.get("ASH", pynmea2.ProprietarySentence)
        data = ["R", *fields]
        if ash is _ASH and "ASHR" + fields[0] not in ash.sentence_types and _ASHRATT.match(data):
            return _Fields(data, _ASHRATT.name_to_idx)
        return _typed_fields(lambda: ash("ASH", data), kind)
    return _pynmea2_parse_fields(text, kind)


def _pynmea2_parse_fields(text: str, kind: str) -> _Fields:
    """The fields as ``pynmea2.parse(text, check=True)`` finds them (any layout)."""
    return _typed_fields(lambda: pynmea2.parse(text, check=True), kind)


def _typed_fields(make, kind: str) -> _Fields:
    try:
        msg = make()
    except Exception as error:  # ParseError, but also IndexError etc. on odd layouts
        raise NmeaError(Reason.MALFORMED, f"pynmea2: {error}") from error
    if type(msg).__name__ != ("ASHRATT" if kind == "PASHR" else kind):
        raise NmeaError(Reason.UNKNOWN_TYPE, f"{type(msg).__name__} is not decoded")
    return _Fields(msg.data, type(msg).name_to_idx)


def _deg_min(text: str, hemisphere: str, letters: str, limit_deg: float) -> float:
    match = _DEG_MIN.fullmatch(text)
    if match is None or hemisphere not in letters:
        raise NmeaError(Reason.MALFORMED, f"position {text!r},{hemisphere!r}")
    degrees = int(match[1]) + float(match[2]) / 60.0
    if float(match[2]) >= 60.0 or degrees > limit_deg:
        raise NmeaError(Reason.OUT_OF_RANGE, f"position {text!r} beyond {limit_deg} degrees")
    return -math.radians(degrees) if hemisphere == letters[1] else math.radians(degrees)


def _time_of_day(text: str) -> float | None:
    if text == "":
        return None
    match = _HHMMSS.fullmatch(text)
    if match is None:
        raise NmeaError(Reason.MALFORMED, f"time {text!r} is not hhmmss.ss")
    hours, minutes, seconds = int(match[1]), int(match[2]), float(match[3])
    if hours > 23 or minutes > 59 or seconds >= 61.0:
        raise NmeaError(Reason.OUT_OF_RANGE, f"time {text!r}")
    return hours * 3600.0 + minutes * 60.0 + seconds


def _date(msg: _Fields, kind: str) -> datetime.date | None:
    """RMC ddmmyy (yy < 80 -> 20yy: the GPS era) or ZDA day, month, year."""
    if kind == "RMC" and msg.text("datestamp") != "":
        match = _DDMMYY.fullmatch(msg.text("datestamp"))
        if match is None:
            raise NmeaError(Reason.MALFORMED, f"date {msg.text('datestamp')!r} is not ddmmyy")
        day, month, year = int(match[1]), int(match[2]), int(match[3]) + (2000 if int(match[3]) < 80 else 1900)
    elif kind == "ZDA":
        day, month, year = msg.integer("day", 1, 31), msg.integer("month", 1, 12), msg.integer("year", 1980, 9999)
    else:
        return None
    if None in (day, month, year):
        return None
    try:
        return datetime.date(year, month, day)
    except ValueError as error:
        raise NmeaError(Reason.OUT_OF_RANGE, f"date {day}.{month}.{year}") from error


def _present(values: dict, invalid_seen: bool = False) -> dict:
    """Fields sent empty dropped; none left is EMPTY, or NO_FIX when the device flagged values invalid."""
    present = {key: value for key, value in values.items() if value is not None}
    if not present:
        raise NmeaError(Reason.NO_FIX if invalid_seen else Reason.EMPTY, "no value in sentence")
    return present


def _gga(msg: _Fields) -> dict:
    """GGA: quality 0 or an empty position is NO_FIX; n_sats -1 (sent by some RTK receivers) is left out."""
    quality = msg.integer("gps_qual", 0, 8)
    if not quality:
        raise NmeaError(Reason.NO_FIX, "GGA quality 0 (no fix)")
    n_sats = msg.integer("num_sats", -1, 99)
    return _present({**msg.position(), "quality": quality, "n_sats": None if n_sats == -1 else n_sats,
                     "hdop": msg.number("horizontal_dil", 0.0), "alt_m": msg.number("altitude"),
                     "geoid_sep_m": msg.number("geo_sep")})


def _rmc(msg: _Fields) -> dict:
    msg.require_valid("status", "mode_indicator")
    return _present({**msg.position(), "sog_mps": msg.number("spd_over_grnd", 0.0, _MAX_KN, KNOT_MPS),
                     "cog_rad": msg.bearing("true_course"),
                     "magnetic_variation_rad": msg.east_west("mag_variation", "mag_var_dir")})


def _vtg(msg: _Fields) -> dict:
    msg.require_valid(None, "faa_mode")
    sog = msg.number("spd_over_grnd_kts", 0.0, _MAX_KN, KNOT_MPS)
    if sog is None:
        sog = msg.number("spd_over_grnd_kmph", 0.0, _MAX_KN * 1.852, _KMH_MPS)
    return _present({"cog_rad": msg.bearing("true_track"), "cog_magnetic_rad": msg.bearing("mag_track"),
                     "sog_mps": sog})


def _gst(msg: _Fields) -> dict:
    names = {"rms_m": "rms", "sigma_major_m": "std_dev_major", "sigma_minor_m": "std_dev_minor",
             "sigma_lat_m": "std_dev_latitude", "sigma_lon_m": "std_dev_longitude", "sigma_alt_m": "std_dev_altitude"}
    return _present({key: msg.number(name, 0.0) for key, name in names.items()}
                    | {"orientation_rad": msg.bearing("orientation")})


def _zda(msg: _Fields) -> dict:
    if msg.text("timestamp") == "":
        raise NmeaError(Reason.EMPTY, "ZDA without time")
    zone = {"local_zone_h": msg.integer("local_zone", -13, 13),
            "local_zone_min": msg.integer("local_zone_minutes", -59, 59)}
    return {key: value for key, value in zone.items() if value is not None}


def _gll(msg: _Fields) -> dict:
    msg.require_valid("status", "faa_mode")
    return msg.position()


def _hdg(msg: _Fields) -> dict:
    """HDG: magnetic = sensor + deviation (E +); true = magnetic + variation, when variation is sent."""
    sensor = msg.number("heading", 0.0, 360.0, _DEG)
    if sensor is None:
        raise NmeaError(Reason.EMPTY, "HDG without heading")
    deviation, variation = msg.east_west("deviation", "dev_dir"), msg.east_west("variation", "var_dir")
    magnetic = sensor + (deviation or 0.0)
    return _present({"heading_sensor_rad": wrap_pi(sensor), "heading_magnetic_rad": wrap_pi(magnetic),
                     "deviation_rad": deviation, "variation_rad": variation,
                     "heading_true_rad": None if variation is None else wrap_pi(magnetic + variation)})


def _ths(msg: _Fields) -> dict:
    """THS: mode A autonomous, E estimated, M manual, S simulator; V (not valid) is NO_FIX."""
    mode = msg.text("mode")
    if mode not in ("A", "E", "M", "S", "V"):
        raise NmeaError(Reason.MALFORMED, f"THS mode {mode!r}")
    if mode == "V":
        raise NmeaError(Reason.NO_FIX, "THS mode V (not valid)")
    return _present({"heading_rad": msg.bearing("heading")}) | {"mode": mode}


def _rot(msg: _Fields) -> dict:
    msg.require_valid()
    return _present({"rate_rad_s": msg.number("rate_of_turn", -_MAX_ROT_DEG_MIN, _MAX_ROT_DEG_MIN, _DEG / 60.0)})


def _vhw(msg: _Fields) -> dict:
    speed = msg.number("water_speed_knots", -_MAX_KN, _MAX_KN, KNOT_MPS)
    if speed is None:
        speed = msg.number("water_speed_km", -_MAX_KN * 1.852, _MAX_KN * 1.852, _KMH_MPS)
    return _present({"speed_through_water_mps": speed, "heading_true_rad": msg.bearing("heading_true"),
                     "heading_magnetic_rad": msg.bearing("heading_magnetic")})


def _vbw(msg: _Fields) -> dict:
    """VBW: a pair flagged V is left out; all empty (as VD talkers send) is EMPTY, never zero speed."""
    values, invalid_seen = {}, False
    for medium, names in (("water", ("lon_water_spd", "trans_water_spd", "data_validity_water_spd")),
                          ("ground", ("lon_grnd_spd", "trans_grnd_spd", "data_validity_grnd_spd"))):
        pair = {f"{axis}_{medium}_mps": msg.number(name, -_MAX_KN, _MAX_KN, KNOT_MPS)
                for axis, name in zip(("long", "trans"), names)}
        if msg.text(names[2]) == "V":
            invalid_seen |= any(value is not None for value in pair.values())
        else:
            values |= pair
    return _present(values, invalid_seen)


def _pashr(msg: _Fields) -> dict:
    """$PASHR attitude: heave is sent + up and returned + down; accuracies are 1-sigma."""
    if msg.text("is_true_heading") not in ("T", ""):
        raise NmeaError(Reason.MALFORMED, "PASHR heading flag must be T")
    attitude = _present({"heading_rad": msg.bearing("true_heading"), "roll_rad": msg.number("roll", -90, 90, _DEG),
                         "pitch_rad": msg.number("pitch", -90, 90, _DEG),
                         "heave_m": msg.number("heave", -99.99, 99.99, -1.0)})
    quality = {key: msg.number(name, 0.0, math.inf, _DEG) for key, name in _PASHR_SIGMAS}
    quality |= {"aiding": msg.integer("aiding_status", 0, 99), "imu_status": msg.integer("imu_status", 0, 99)}
    return attitude | {key: value for key, value in quality.items() if value is not None}


_PASHR_SIGMAS = tuple((f"{axis}_sigma_rad", f"{axis}_accuracy") for axis in ("roll", "pitch", "heading"))


def _rsa(msg: _Fields) -> dict:
    values, invalid_seen = {}, False
    for side in ("starboard", "port"):
        angle = msg.number(f"rsa_{side}", -90.0, 90.0, _DEG)
        if msg.text(f"rsa_{side}_status") == "A":
            values[f"{side}_rudder_rad"] = angle
        else:
            invalid_seen |= angle is not None
    return _present(values, invalid_seen)


def _rpm(msg: _Fields) -> dict:
    """RPM: shaft/engine speed returned in rev/s (SI), propeller pitch in % of maximum ("-" = astern)."""
    msg.require_valid()
    source, number = msg.text("source"), msg.integer("engine_no", 0, 99)
    if source not in ("S", "E") or number is None:
        raise NmeaError(Reason.MALFORMED, f"RPM source {source!r} must be S or E, with a number")
    speeds = _present({"speed_rev_s": msg.number("speed", scale=1.0 / 60.0),
                       "pitch_percent": msg.number("pitch", -100.0, 100.0)})
    return speeds | {"source": source, "number": number}


def _transducers(msg: _Fields) -> tuple[Transducer, ...]:
    if msg.count() == 1 and msg.text(0) == "":
        raise NmeaError(Reason.EMPTY, "XDR without transducers")
    if msg.count() % 4 != 0:
        raise NmeaError(Reason.MALFORMED, "XDR needs type,value,units,name quadruples")
    return tuple(Transducer(msg.text(i), msg.number(i + 1), msg.text(i + 2), msg.text(i + 3))
                 for i in range(0, msg.count(), 4))


def _xdr(transducers: tuple[Transducer, ...]) -> dict:
    """XDR: project shaft torque (G, N·m, empty units, SHAFT_TORQUE_<n>) -> shaft_torque_<n>_nm;
    angle transducers (A, degrees D) -> <name>_rad; every quadruple is in Reading.transducers."""
    values = {}
    for transducer in (item for item in transducers if item.value is not None):
        torque = _TORQUE_NAME.fullmatch(transducer.name)
        if transducer.kind == "G" and transducer.units == "" and torque is not None:
            values[f"shaft_torque_{int(torque[1])}_nm"] = transducer.value
        elif transducer.kind == "A" and transducer.units == "D" and transducer.name:
            values[f"{transducer.name.lower()}_rad"] = transducer.value * _DEG
    return values


def _mwv(msg: _Fields) -> dict:
    """MWV: angle from the bow, + from starboard; reference R (relative, apparent) or T (true)."""
    msg.require_valid()
    scale = {"N": KNOT_MPS, "M": 1.0, "K": _KMH_MPS}.get(msg.text("wind_speed_units"))
    if msg.text("reference") not in ("R", "T") or (scale is None and msg.text("wind_speed") != ""):
        raise NmeaError(Reason.MALFORMED, "MWV reference must be R or T, speed units N, M or K")
    speed = None if scale is None else msg.number("wind_speed", 0.0, _MAX_WIND_MPS / scale, scale)
    return _present({"wind_angle_rad": msg.bearing("wind_angle"), "wind_speed_mps": speed}) | {
        "reference": msg.text("reference")}


def _heading(key: str):
    return lambda msg: _present({key: msg.bearing("heading")})


_DECODERS = {
    "GGA": _gga, "RMC": _rmc, "VTG": _vtg, "GST": _gst, "ZDA": _zda, "GLL": _gll, "HDT": _heading("heading_rad"),
    "HDG": _hdg, "HDM": _heading("heading_magnetic_rad"), "THS": _ths, "ROT": _rot, "VHW": _vhw, "VBW": _vbw,
    "PASHR": _pashr, "RSA": _rsa, "RPM": _rpm, "XDR": _xdr, "MWV": _mwv,
}
