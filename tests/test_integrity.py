"""Integrity: each measurement kind judged on its own, the mode following the solutions actually used, bounded
time, and failure detectors with their alerts (issue 18)."""

import math
from pathlib import Path

import pytest

from navfilter.adapters.nmea0183 import decode, encode
from navfilter.adapters.replay import make_stream, raw_samples
from navfilter.config import load_sensor_suite
from navfilter.core.geodesy import Datum

REPLAY = Path(__file__).resolve().parent.parent / "replay"
SURVEY = REPLAY / "zeefakkel-survey-10min.mcap"
DATUM = Datum(math.radians(52.0), math.radians(4.0))


def shift_gps(samples, shift_north_m, t0_s, t1_s=math.inf):
    """Every GGA and RMC position measured between t0 and t1 s after the first line moved north."""
    first = None
    out = []
    for channel, source, line, t_arrival in samples:
        tagged, reading = decode.parse_line(line)
        first = tagged.t_meas_s if first is None else first
        if reading.kind in ("GGA", "RMC") and t0_s <= tagged.t_meas_s - first <= t1_s:
            v = reading.values
            lat = v["lat_rad"] + shift_north_m / 6_371_000.0
            if reading.kind == "GGA":
                sentence = encode.gga(tagged.t_meas_s, lat, v["lon_rad"], v["quality"], v["n_sats"], v["hdop"],
                                      v["alt_m"])
            else:
                sentence = encode.rmc(tagged.t_meas_s, lat, v["lon_rad"], v["sog_mps"], v["cog_rad"])
            line = encode.with_tag(tagged.source, tagged.t_meas_s, sentence)
        out.append((channel, source, line, t_arrival))
    return out


def run(ships, samples, **limits):
    stream = make_stream(ships["zeefakkel"], load_sensor_suite("full"), datum=DATUM, **limits)
    outputs = []
    for sample in samples:
        outputs.extend(stream.feed(*sample).outputs)
    outputs.extend(stream.flush())
    return outputs, stream


@pytest.fixture(scope="module")
def survey():
    return list(raw_samples(SURVEY))


def test_a_persistent_300m_gps_offset_beside_rmc_goes_to_dead_reckoning_and_resets_at_the_designed_count(ships,
                                                                                                         survey):
    outputs, stream = run(ships, shift_gps(survey, 300.0, 300.0))
    nav = stream.navigator
    states = [o for o in outputs if o.kind == "state"]
    t0 = states[0].t_s
    t_shift = t0 + 300.0
    resets = [o for o in outputs if o.kind == "event" and o.values["event"] == "covariance_reset"
              and o.values["stream"] == "GP01:position"]
    assert len(resets) == 1
    limit = nav.options.lockout_after["position"]
    assert resets[0].values["rejections_in_row"] == limit
    assert resets[0].t_s - t_shift == pytest.approx(limit - 1, abs=1.5)  # one fix a second
    after = [s for s in states if t_shift < s.t_s < resets[0].t_s]
    dead = next(s.t_s for s in after if s.values["mode"] == "dead_reckoning")
    assert dead - t_shift <= 5.0  # within 5 fixes
    assert {s.values["mode"] for s in after if s.t_s > dead} == {"dead_reckoning"}
    assert {s.values["mode"] for s in states if s.t_s > resets[0].t_s + 5.0} == {"full"}
    h = nav.health.sources["GP01:position"]
    assert h.rejections["duplicate_fix"] >= 590 and h.rejections["gate"] == pytest.approx(limit, abs=2)


def test_a_200m_gps_jump_for_30s_is_dead_reckoning_until_fixes_are_accepted_again(ships, survey):
    outputs, stream = run(ships, shift_gps(survey, 200.0, 300.0, 330.0))
    states = [o for o in outputs if o.kind == "state"]
    t0 = states[0].t_s
    mode_at = {round(s.t_s - t0, 1): s.values["mode"] for s in states}
    assert mode_at[299.0] == "full"
    first_dead = min(t for t, m in mode_at.items() if t > 300.0 and m == "dead_reckoning")
    assert first_dead - 300.0 <= 5.0
    assert {m for t, m in mode_at.items() if first_dead <= t <= 330.0} == {"dead_reckoning"}
    assert {m for t, m in mode_at.items() if 336.0 <= t <= 400.0} == {"full"}
    assert not [o for o in outputs if o.kind == "event" and o.values["event"] == "covariance_reset"]

