"""The estimate as NMEA 0183 (estimate_out) and its UDP/TCP transports (nmea_out).

Every sentence is read back by independent parsers (pynmeagps, and pynmea2 for the types it
knows) from estimates the Navigator really made: a bundled trial replayed with GPS and the
gyrocompass withheld in turn, so aided, dead-reckoning and model-only estimates all occur.
"""

import math
import socket
import threading
import time
from datetime import datetime, timezone

import numpy as np
import pynmea2
import pytest
from pynmeagps import VALCKSUM, NMEAReader

from navfilter.adapters.nmea0183 import encode
from navfilter.adapters.nmea0183.decode import parse_tss1, split_tag
from navfilter.adapters.nmea0183.estimate_out import (EstimateNmea, NmeaOutOptions, NmeaSchedule, SENTENCES,
                                                      estimate_sentences, frame)
from navfilter.adapters.nmea_out import (MAX_DATAGRAM_BYTES, NmeaTransports, TcpNmeaServer, UdpNmeaSender,
                                        parse_endpoint)
from navfilter.adapters.replay import Withhold, run_replay
from navfilter.config import load_sensor_suite, load_ship

TRIAL = "replay/zeefakkel-zigzag10.nmea"
KNOT = 1852.0 / 3600.0
FIX = {"quality": 2.0, "n_sats": 9.0, "hdop": 1.2}
ALL = NmeaOutOptions(vru_format="PASHR")
PYNMEA2_UNKNOWN = {"THS"}  # pynmea2 1.19 has no THS class; its framing and checksum are still checked


@pytest.fixture(scope="module")
def states():
    withhold = [Withhold("gps", 60, 120), Withhold("gyrocompass", 90, 130)]
    outputs, _, _ = run_replay(TRIAL, load_ship("zeefakkel"), load_sensor_suite("full"), withhold=withhold)
    found = [(o.t_s, o.values) for o in outputs if o.kind == "state"]
    assert {v["mode"] for _, v in found} == {"full", "no_heading", "dead_reckoning", "model_only"}
    return found


def parsed(lines):
    return [NMEAReader.parse(line, validate=VALCKSUM) for line in lines]


def by_id(lines):
    return {msg.msgID: msg for msg in parsed(lines)}


def test_every_sentence_of_real_estimates_parses_with_pynmeagps_and_pynmea2(states):
    counts = {}
    for t, values in states[::7]:
        lines = estimate_sentences(t, values, FIX, ALL)
        for line, msg in zip(lines, parsed(lines)):
            assert msg is not None and line.startswith("$" + msg.identity)
            counts[msg.msgID] = counts.get(msg.msgID, 0) + 1
            if msg.msgID in PYNMEA2_UNKNOWN:
                with pytest.raises(pynmea2.SentenceTypeError):  # raised only after the checksum passed
                    pynmea2.parse(line, check=True)
            else:
                pynmea2.parse(line, check=True)
    assert set(counts) == {"GGA", "RMC", "VTG", "GNS", "GST", "GBS", "SRFEPE", "ZDA", "HDT", "THS",
                           "ROT", "VDR", "MWD", "ASHR"}


def test_aided_estimates_carry_the_receivers_fix_and_dead_reckoning_claims_no_satellites(states):
    seen = set()
    for t, values in states[::3]:
        mode = values["mode"]
        msgs = by_id(estimate_sentences(t, values, FIX, ALL))
        gga, rmc, vtg, gns = msgs["GGA"], msgs["RMC"], msgs["VTG"], msgs["GNS"]
        assert gga.talker == "IN" and rmc.status == "A"
        assert gga.lat == pytest.approx(math.degrees(values["lat_rad"]), abs=2e-7)
        assert gga.lon == pytest.approx(math.degrees(values["lon_rad"]), abs=2e-7)
        if mode in ("full", "no_heading"):
            assert (gga.quality, gga.numSV, gga.HDOP) == (2, 9, 1.2)
            assert (rmc.posMode, vtg.posMode, gns.posMode, gns.navStatus, rmc.navStatus) == ("D", "D", "D", "S", "S")
        else:
            assert (gga.quality, gga.numSV, gga.HDOP, gns.numSV, gns.HDOP) == (6, "", "", "", "")
            assert (rmc.posMode, vtg.posMode, gns.posMode, gns.navStatus, rmc.navStatus) == ("E", "E", "E", "C", "C")
        assert rmc.spd == pytest.approx(values["sog_mps"] / KNOT, abs=0.006)
        seen.add(mode)
    assert seen == {"full", "no_heading", "dead_reckoning", "model_only"}


@pytest.mark.parametrize("fix", [{}, {"quality": 1.0, "n_sats": 0.0, "hdop": 0.0}, {"quality": 6.0, "hdop": 0.0}])
def test_no_output_line_claims_hdop_0(states, fix):
    for t, values in states[::11]:
        msgs = by_id(estimate_sentences(t, values, fix, ALL))
        for kind in ("GGA", "GNS"):
            assert msgs[kind].HDOP == ""  # the receiver gave none, or a 0 that means none
        assert msgs["GGA"].quality in (1, 6)  # a receiver's own DR quality 6 is not passed on as "aided"


def test_a_position_beyond_the_sigma_limit_is_sent_as_no_fix():
    values = {"lat_rad": 0.9, "lon_rad": 0.1, "heading_rad": 1.0, "sog_mps": 3.0, "cog_rad": 1.1, "r_radps": 0.0,
              "mode": "model_only", "sigma_north_m": 150.0, "sigma_east_m": 20.0, "sigma_heading_rad": 0.05,
              "current_n_mps": 0.0, "current_e_mps": 0.0}
    msgs = by_id(estimate_sentences(1.75e9, values, FIX, ALL))
    assert (msgs["RMC"].status, msgs["RMC"].posMode, msgs["RMC"].lat, msgs["RMC"].navStatus) == ("V", "N", "", "V")
    assert (msgs["GGA"].quality, msgs["GGA"].lat, msgs["GGA"].HDOP) == (0, "", "")
    assert (msgs["GNS"].posMode, msgs["GNS"].navStatus, msgs["VTG"].posMode, msgs["VTG"].sogn) == ("N", "V", "N", "")
    assert msgs["GST"].stdLat == 150.0 and msgs["GBS"].errLat == 150.0  # the statistics still say how bad
    assert msgs["SRFEPE"].field_02 == "V"
    assert "RMC" in by_id(estimate_sentences(1.75e9, values | {"sigma_north_m": 99.0}, FIX, ALL)) and \
        by_id(estimate_sentences(1.75e9, values | {"sigma_north_m": 99.0}, FIX, ALL))["RMC"].status == "A"


def test_gst_carries_the_filter_sigmas_and_the_covariance_ellipse(states):
    for t, values in states[::13]:
        gst = by_id(estimate_sentences(t, values, FIX, ALL, ["GST"]))["GST"]
        assert gst.stdLat == pytest.approx(values["sigma_north_m"], abs=5e-4)
        assert gst.stdLong == pytest.approx(values["sigma_east_m"], abs=5e-4)
        assert gst.rangeRms == pytest.approx(math.hypot(values["sigma_north_m"], values["sigma_east_m"]), abs=5e-4)
        assert gst.stdMajor == pytest.approx(max(values["sigma_north_m"], values["sigma_east_m"]), abs=5e-4)
        assert gst.stdAlt == ""
        msgs = by_id(estimate_sentences(t, values, FIX, ALL, ["GGA", "GBS", "EPE"]))
        gbs, epe = msgs["GBS"], msgs["SRFEPE"]
        assert (gbs.errLat, gbs.errLon, gbs.errAlt, gbs.svid) == pytest.approx(
            (values["sigma_north_m"], values["sigma_east_m"], "", ""), abs=5e-4)
        assert gbs.time == msgs["GGA"].time  # gpsd takes GBS errors only for the fix of the same time
        assert (epe.field_02, epe.field_03) == ("A", "")  # valid, no HDOP claimed
        assert float(epe.field_04) == pytest.approx(math.hypot(values["sigma_north_m"], values["sigma_east_m"]),
                                                    abs=5e-3)
    rng = np.random.default_rng(7)
    for _ in range(50):  # the ellipse against numpy's eigen-decomposition of the north/east covariance
        a = rng.normal(size=(2, 2)) * rng.uniform(0.5, 20.0)
        cov = a @ a.T
        values = dict(states[0][1], sigma_north_m=math.sqrt(cov[0, 0]), sigma_east_m=math.sqrt(cov[1, 1]),
                      cov_north_east_m2=cov[0, 1])
        gst = by_id(estimate_sentences(states[0][0], values, FIX, ALL, ["GST"]))["GST"]
        eigenvalues, vectors = np.linalg.eigh(cov)
        assert (gst.stdMajor, gst.stdMinor) == pytest.approx(np.sqrt(eigenvalues[::-1]), abs=5e-4)
        axis_deg = math.degrees(math.atan2(vectors[1, 1], vectors[0, 1])) % 180.0
        assert min(abs(gst.orient % 180.0 - axis_deg), 180.0 - abs(gst.orient % 180.0 - axis_deg)) < 0.051


def test_vdr_is_the_estimated_current_and_mwd_the_fused_true_wind(states):
    winds = 0
    for t, values in states[::17]:
        msgs = by_id(estimate_sentences(t, values, FIX, ALL))
        vdr = msgs["VDR"]
        set_rad, drift = math.radians(vdr.dirT), vdr.spd * KNOT  # flows toward
        assert drift * math.cos(set_rad) == pytest.approx(values["current_n_mps"], abs=0.003)
        assert drift * math.sin(set_rad) == pytest.approx(values["current_e_mps"], abs=0.003)
        assert vdr.dirM == ""
        assert ("MWD" in msgs) == bool(values["wind_input"])
        if "MWD" in msgs:
            mwd = msgs["MWD"]
            off_deg = (mwd.dirT - math.degrees(values["wind_from_rad"]) + 180.0) % 360.0 - 180.0  # comes from
            assert abs(off_deg) <= 0.051 and mwd.dirM == ""
            speed = values["wind_speed_mps"]
            assert (mwd.speedM, mwd.speedN) == pytest.approx((speed, speed / KNOT), abs=0.051)
            winds += 1
    assert winds > 10
    t, values = states[-1]
    assert "MWD" not in by_id(estimate_sentences(t, values | {"wind_input": 0.0}, FIX, ALL))
    no_wind = {k: v for k, v in values.items() if not k.startswith("wind")}
    assert "MWD" not in by_id(estimate_sentences(t, no_wind, FIX, ALL))


def test_zda_is_the_estimates_utc_time_and_date(states):
    for t, values in states[::97]:
        zda = by_id(estimate_sentences(t, values, FIX, ALL, ["ZDA"]))["ZDA"]
        sent = datetime(zda.year, zda.month, zda.day, zda.time.hour, zda.time.minute, zda.time.second,
                        zda.time.microsecond, tzinfo=timezone.utc)
        assert sent.timestamp() == pytest.approx(t, abs=0.0051)


@pytest.mark.parametrize("mode, ths_mode", [("full", "A"), ("dead_reckoning", "A"), ("no_heading", "E"),
                                            ("model_only", "E")])
def test_ths_says_whether_the_heading_is_gyro_aided_and_hdt_goes_out_only_then(states, mode, ths_mode):
    t, values = states[100]
    values = values | {"mode": mode}
    msgs = by_id(estimate_sentences(t, values, FIX, ALL))
    assert msgs["THS"].mi == ths_mode
    assert msgs["THS"].headt == pytest.approx(math.degrees(values["heading_rad"]) % 360.0, abs=0.051)
    assert ("HDT" in msgs) == (ths_mode == "A") and msgs["ROT"].valid == "A"
    lost = by_id(estimate_sentences(t, values | {"sigma_heading_rad": math.radians(11.0)}, FIX, ALL))
    assert (lost["THS"].mi, lost["THS"].headt, lost["ROT"].valid, "HDT" in lost) == ("V", "", "V", False)


def test_vru_sentence_of_the_configured_format(states):
    t, values = states[100]
    ashr = by_id(estimate_sentences(t, values, FIX, ALL, ["VRU"]))["ASHR"]
    assert ashr.roll == pytest.approx(math.degrees(values["roll_rad"]), abs=0.006)
    assert ashr.pitch == pytest.approx(math.degrees(values["pitch_rad"]), abs=0.006)
    assert float(ashr.reserved) == pytest.approx(-values["heave_m"], abs=0.006)  # PASHR heave field, + up
    tss1 = estimate_sentences(t, values, FIX, NmeaOutOptions(vru_format="TSS1"), ["VRU"])
    reading = parse_tss1(tss1[0])
    assert reading.values["roll_rad"] == pytest.approx(values["roll_rad"], abs=1e-4)
    assert reading.values["heave_m"] == pytest.approx(values["heave_m"], abs=0.006)
    assert estimate_sentences(t, values, FIX, NmeaOutOptions(), ["VRU"]) == []  # no VRU format: nothing


def test_schedule_sends_each_sentence_at_its_rate_aligned_to_whole_seconds(states):
    out = EstimateNmea(NmeaOutOptions(talker="II"))
    window = [(t, v) for t, v in states if states[0][0] + 1 <= t < states[0][0] + 11]
    emitted = [(t, parsed(out.lines(t, v, FIX))) for t, v in window]
    per_kind = {}
    for t, msgs in emitted:
        for msg in msgs:
            assert msg.talker == ("P" if msg.msgID == "SRFEPE" else "II")
            per_kind.setdefault(msg.msgID, []).append(t)
    assert len(per_kind["GGA"]) == len(per_kind["ZDA"]) == 10 and len(per_kind["THS"]) == len(window)
    assert len({math.floor(t) for t in per_kind["ZDA"]}) == 10
    schedule = NmeaSchedule({"GGA": 1.0, "ROT": 0.0})
    assert schedule.due(100.0) == ["GGA"] and schedule.due(100.9) == [] and schedule.due(50.0) == ["GGA"]


def test_tag_blocks_only_when_asked_and_then_with_the_estimate_time(states):
    t, values = states[5]
    lines = estimate_sentences(t, values, FIX, ALL)
    assert frame(lines, t).decode().split("\r\n")[:-1] == lines
    assert EstimateNmea(NmeaOutOptions()).payload(lines, t) == frame(lines, t)
    assert EstimateNmea(NmeaOutOptions(tag_blocks=True)).payload(lines, t) == frame(lines, t, "navfilter")
    tagged = frame(lines, t, "navfilter").decode().split("\r\n")[:-1]
    assert [split_tag(line).sentence for line in tagged] == lines
    assert all(split_tag(line).t_meas_s == pytest.approx(t, abs=5e-4) for line in tagged)


@pytest.mark.parametrize("bad", [dict(talker="in"), dict(talker="GPS"), dict(rates_hz={"XYZ": 1.0}),
                                 dict(rates_hz={"GGA": -1.0}), dict(vru_format="KVH"), dict(max_position_sigma_m=0.0)])
def test_bad_options_are_refused(bad):
    with pytest.raises(ValueError):
        NmeaOutOptions(**bad)


def test_new_encoders_reject_what_nmea_cannot_say():
    with pytest.raises(ValueError):
        encode.ths(1.0, "X")
    with pytest.raises(ValueError):
        encode.gns(1.75e9, 0.1, 0.1, "Z", None, None, 0.0)
    with pytest.raises(ValueError):
        encode.rmc(1.75e9, 0.1, 0.1, 1.0, 1.0, mode="Q")
    with pytest.raises(ValueError):
        encode.mwd(1.0, -1.0)
    assert SENTENCES == tuple(NmeaOutOptions().rates_hz)


# ---------------------------------------------------------------------------------- transports

def test_endpoints_parse_with_the_10110_convention():
    assert parse_endpoint("0.0.0.0:10110") == ("0.0.0.0", 10110)
    assert parse_endpoint("127.0.0.1") == ("127.0.0.1", 10110)
    for bad in ("", ":10110", "host:port", "h:70000"):
        with pytest.raises(ValueError):
            parse_endpoint(bad)


def test_udp_sender_delivers_datagrams_split_at_line_ends_and_can_be_broadcast_capable(states):
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.bind(("127.0.0.1", 0))
    receiver.settimeout(5.0)
    one = [frame(estimate_sentences(t, v, FIX, ALL), t) for t, v in states[:30]]
    payloads = [b"".join(one[i:i + 5]) for i in range(0, 30, 5)]  # > 1472 bytes each
    assert min(map(len, payloads)) > MAX_DATAGRAM_BYTES
    with UdpNmeaSender(*receiver.getsockname()) as sender:
        for payload in payloads:
            sender.send(payload)
        got = []
        while len(b"".join(got)) < sum(map(len, payloads)):
            got.append(receiver.recv(65536))
        assert all(len(d) <= MAX_DATAGRAM_BYTES and d.endswith(b"\r\n") for d in got)
        assert b"".join(got) == b"".join(payloads) and len(got) > len(payloads)  # each payload > 1 datagram
        assert sender.stats.dropped_datagrams == 0 and sender.stats.payloads == len(payloads)
        assert sender._sock.getsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST) == 0
    with UdpNmeaSender("127.0.0.1", receiver.getsockname()[1], broadcast=True) as sender:
        assert sender._sock.getsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST) == 1
    receiver.close()


class Reader(threading.Thread):
    def __init__(self, address):
        super().__init__(daemon=True)
        self.sock = socket.create_connection(address, timeout=10.0)
        self.data = bytearray()

    def run(self):
        try:
            while chunk := self.sock.recv(65536):
                self.data += chunk
        except OSError:  # reset by the server (a dropped client)
            pass

    def close(self):
        try:
            self.sock.shutdown(socket.SHUT_RDWR)  # ends the blocked recv before the socket goes
        except OSError:
            pass
        self.join(10.0)
        self.sock.close()


def wait_for(predicate, what, timeout_s=10.0):
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def test_tcp_server_serves_clients_that_come_and_go(states):
    payloads = [frame(estimate_sentences(t, v, FIX, ALL), t) for t, v in states[:20]]
    with TcpNmeaServer("127.0.0.1", 0) as server:
        first, second = Reader(server.address), Reader(server.address)
        first.start(), second.start()
        wait_for(lambda: (server.poll(), server.clients)[1] == 2, "two clients")
        for payload in payloads[:10]:
            server.send(payload)
        wait_for(lambda: len(first.data) == len(second.data) == len(b"".join(payloads[:10])), "ten payloads")
        second.close()
        third = Reader(server.address)
        third.start()
        wait_for(lambda: (server.poll(), server.clients, server.stats.clients_closed)[1:] == (2, 1), "client swap")
        for payload in payloads[10:]:
            server.send(payload)
        wait_for(lambda: len(first.data) == len(b"".join(payloads)), "all payloads")
        wait_for(lambda: bytes(third.data) == b"".join(payloads[10:]), "the newcomer's payloads")
        assert bytes(first.data) == b"".join(payloads)
        lines = bytes(first.data).decode().split("\r\n")[:-1]
        assert all(pynmea2.parse(line, check=True) for line in lines if not line.startswith("$INTHS"))
        assert server.stats.clients_accepted == 3 and server.stats.clients_dropped_slow == 0
        first.close(), third.close()


def test_a_client_that_stops_reading_is_dropped_and_never_blocks_the_sender(states):
    payload = frame(estimate_sentences(states[0][0], states[0][1], FIX, ALL), states[0][0])
    with TcpNmeaServer("127.0.0.1", 0, max_backlog_bytes=32 * 1024) as server:
        stalled = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stalled.connect(server.address)
        reader = Reader(server.address)
        reader.start()
        wait_for(lambda: (server.poll(), server.clients)[1] == 2, "two clients")
        sent = 0
        while server.stats.clients_dropped_slow == 0:  # each send returns: the stalled peer cannot hold it
            server.send(payload)
            sent += 1
            if sent % 50 == 0:
                time.sleep(0.01)  # let the reading client keep up
            assert sent < 100_000, "the stalled client was never dropped"
        assert server.clients == 1 and server.stats.clients_closed == 0
        for _ in range(5):
            server.send(payload)
        sent += 5
        wait_for(lambda: (server.poll(), len(reader.data))[1] == sent * len(payload), "the reader's data")
        assert bytes(reader.data) == payload * sent
        stalled.close(), reader.close()


def test_transports_of_the_daemon_config_send_to_udp_and_tcp_at_once(states):
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.bind(("127.0.0.1", 0))
    receiver.settimeout(5.0)
    payload = frame(estimate_sentences(states[0][0], states[0][1], FIX, NmeaOutOptions()), states[0][0])
    assert not NmeaTransports()
    with NmeaTransports(udp="127.0.0.1:%d" % receiver.getsockname()[1], tcp="127.0.0.1:0") as out:
        client = Reader(out.tcp.address)
        client.start()
        wait_for(lambda: (out.poll(), out.tcp.clients)[1] == 1, "a TCP client")
        out.send(payload)
        assert receiver.recv(65536) == payload
        wait_for(lambda: bytes(client.data) == payload, "the TCP payload")
        stats = out.stats()
        assert stats["udp"]["payloads"] == stats["tcp"]["payloads"] == 1 and stats["tcp"]["clients"] == 1
        client.close()
    receiver.close()
