"""Bursts of badly timed lines into a fed daemon (issue 18, reproductions 2 and 3), in both clock modes.

Two daemons (``navfilter run``, each its own loopback router on a free 127.0.0.1 port, scouting and shm off)
get the same first seconds of the zig-zag trial from this process, line by line at its pace; one of them
also gets, from the gyrocompass's source (which the filter uses) and from a source it does not use:
20 lines each timed +1 h, then 20 each timed +30 years (in a row), then 160 each timed -1 h (one after
every good line). Reference: the daemon without the burst. The burst must reject no good line (every
source's accepted count is the reference's), the states must keep coming on the trial's clock (the
horizon never ahead of the good lines by more than the configured clock window), the daemon's RSS may grow
by < 20 MB more than the reference's (its warm-up), and SIGTERM ends it with exit 0 and its ``stopped`` line within 1 s.

Arrival clock: the good lines are re-timed onto this machine's clock as they are sent (that mode rejects
times far from the arrival), so the trial plays in real time; measurement clock: the trial's own TAG times.
"""

import json
import signal
import time
from pathlib import Path

import pytest
import zenoh

from navfilter.adapters.nmea0183 import encode
from navfilter.adapters.nmea0183.decode import split_tag
from navfilter.adapters.zenoh.keys import nmea_key
from navfilter.service_config import load_service_config
from test_service import ZIGZAG_NMEA, Daemon, Listener, end, wait_until, write_configs

TRIAL_S = 11.0  # seconds of the trial played
RATE = {"arrival": 1.0, "measurement": 2.5}  # the arrival clock is the wall clock: real time
USED, UNUSED = "HE01", "ZZ01"  # the gyrocompass's source; one no sensor of the suite has
YEAR_S = 365.25 * 86400.0
BURSTS = ((2.0, 3600.0, 20), (4.0, 30 * YEAR_S, 20))  # (trial time, offset, lines per source, in a row)
PAST_FROM_S, PAST_OFFSET_S, PAST_LINES = 5.0, -3600.0, 160  # one past line per source after every good line
RSS_GROWTH_MB = 20.0
STOP_S = 1.0


def trial_lines() -> list[tuple[float, str, str]]:
    """(TAG time, source, sentence) of the trial's first TRIAL_S seconds."""
    lines = []
    for text in ZIGZAG_NMEA.read_text().splitlines():
        tagged = split_tag(text)
        if lines and tagged.t_meas_s - lines[0][0] > TRIAL_S:
            break
        lines.append((tagged.t_meas_s, tagged.source, tagged.sentence))
    return lines


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS")


class Fed:
    """One daemon and its client: a listener, and publishers for the trial's sources and the unused one."""

    def __init__(self, tmp_path: Path, vessel: str, clock: str):
        tmp_path.mkdir()
        self.toml, client, self.port = write_configs(tmp_path, vessel, clock)
        self.prefix = f"nav/{vessel}"
        self.daemon = Daemon(self.toml)
        self.listener = Listener(self.port, self.prefix)
        self.session = self.listener.session
        self.pubs: dict[str, zenoh.Publisher] = {}
        self.sent = 0

    def declare(self, sources) -> None:
        for source in sources:
            self.pubs[source] = self.session.declare_publisher(nmea_key(self.prefix, source),
                                                               congestion_control=zenoh.CongestionControl.BLOCK)
        wait_until(lambda: all(p.matching_status.matching for p in self.pubs.values()), 10, "daemon subscriptions")

    def put(self, source: str, t_s: float, sentence: str) -> None:
        self.pubs[source].put(encode.with_tag(source, t_s, sentence) + "\r\n")
        self.sent += 1

    def close(self) -> None:
        end(self.daemon.proc, signal.SIGKILL)
        self.session.close()


def drive(clock: str, reference: Fed, burst: Fed) -> dict:
    """Play the trial into both daemons and the bursts into one; returns what the run measured."""
    lines, rate = trial_lines(), RATE[clock]
    t0 = lines[0][0]
    for fed in (reference, burst):  # every source declared and matched before the clock starts
        fed.declare({s for _, s, _ in lines} | {UNUSED})
    wall0 = time.time() + 0.2
    retime = (lambda t: wall0 + (t - t0) / rate) if clock == "arrival" else (lambda t: t)
    bursts, past_left, rss = list(BURSTS), PAST_LINES, {}
    last_heading = encode.hdt(0.0)
    for t, source, sentence in lines:
        time.sleep(max(0.0, wall0 + (t - t0) / rate - time.time()))
        for fed in (reference, burst):
            fed.put(source, retime(t), sentence)
        if "HDT" in sentence:
            last_heading = sentence
        if bursts and t - t0 >= bursts[0][0]:
            _, offset_s, count = bursts.pop(0)
            if not rss:  # both daemons at the same point, so the reference's growth is the warm-up's
                rss = {fed.prefix: rss_mb(fed.daemon.proc.pid) for fed in (reference, burst)}
            for bad_source in (USED, UNUSED):
                for _ in range(count):
                    burst.put(bad_source, retime(t) + offset_s, last_heading)
        elif not bursts and past_left and t - t0 >= PAST_FROM_S:
            past_left -= 1
            for bad_source in (USED, UNUSED):
                burst.put(bad_source, retime(t) + PAST_OFFSET_S, last_heading)
    assert not bursts and past_left == 0, "the trial is too short for the bursts"
    return {"t_last_good": retime(lines[-1][0]), "rss": rss}


def stop(fed: Fed) -> tuple[int, float]:
    """SIGTERM; (exit code, seconds from the signal to the daemon's ``stopped`` log line)."""
    t_signal = time.time()
    fed.daemon.proc.send_signal(signal.SIGTERM)
    code = fed.daemon.proc.wait(10)
    time.sleep(0.2)  # the log reader thread takes the last lines
    stopped = [e for e in fed.daemon.logs if e["event"] == "stopped"]
    return code, (stopped[0]["t"] - t_signal) if stopped else float("inf")


def rejections(health: dict) -> int:
    return sum(health["decode_rejections"].values()) + sum(health["filter_rejections"].values())


def accepted(health: dict) -> dict[str, int]:
    return {name: s["accepted"] for name, s in health["sources"].items() if not name.startswith(UNUSED)}


@pytest.mark.parametrize("clock", ["arrival", "measurement"])
def test_time_bursts_reject_no_good_line_and_leave_the_daemon_bounded(tmp_path, clock):
    reference = Fed(tmp_path / "reference", "refship", clock)
    burst = None
    try:
        burst = Fed(tmp_path / "burst", "burstship", clock)
        run = drive(clock, reference, burst)
        for fed in (reference, burst):  # every sample fused (or refused) before the stop
            try:
                wait_until(lambda: fed.listener.samples_counted() >= fed.sent, 15, f"{fed.prefix} to take every sample")
            except AssertionError:
                last = json.loads(fed.listener.health[-1][1]) if fed.listener.health else {}
                raise AssertionError(f"{fed.prefix}: {fed.sent} sent, health {last.get('counters')} "
                                     f"{last.get('daemon')}") from None
        growth = {fed.prefix: rss_mb(fed.daemon.proc.pid) - run["rss"][fed.prefix] for fed in (reference, burst)}
        codes = {fed.prefix: stop(fed) for fed in (reference, burst)}
    finally:
        reference.close()
        if burst is not None:
            burst.close()
    window_s = load_service_config(burst.toml).max_clock_offset_s
    want, got = (json.loads(fed.listener.health[-1][1]) for fed in (reference, burst))
    assert want["final"] and got["final"]
    assert accepted(got) == accepted(want), "good lines rejected because of the burst"
    bad_lines = 2 * (sum(count for _, _, count in BURSTS) + PAST_LINES)
    assert rejections(got) - rejections(want) == bad_lines, (got["decode_rejections"], got["filter_rejections"])
    good_states = [json.loads(s)["t"] for _, s in reference.listener.states]
    states = [json.loads(s)["t"] for _, s in burst.listener.states]
    assert max(states) <= run["t_last_good"] + window_s, "the burst moved the horizon beyond the clock window"
    assert states[-1] >= good_states[-1] - 1.0, "states stopped coming on the trial's clock"
    assert len(states) <= len(good_states) + window_s * load_service_config(burst.toml).state_rate_hz
    print(f"\n{clock}: RSS growth from the first burst on (MB) {growth}, stop (exit, s) {codes}")
    assert growth[burst.prefix] - growth[reference.prefix] < RSS_GROWTH_MB
    for code, stop_s in codes.values():
        assert code == 0 and stop_s < STOP_S
