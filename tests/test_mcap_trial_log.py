"""MCAP trial logs: round trip, damaged-file recovery, corruption detection (mcap reader as oracle)."""

import json
import math
import shutil
import warnings
from collections import Counter

import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader

from navfilter.adapters.mcap.trial_log import (
    CorruptTrialLogError,
    LogMessage,
    TrialLogError,
    TrialLogRecoveryWarning,
    TrialLogWriter,
    iter_messages,
    load_schema,
    read_metadata,
    read_truth,
)

T0 = 1_750_000_000.0
METADATA = {"ship": "tanker-A", "trial": "zigzag-10-10", "seed": "42", "sensor_suite": "bridge-basic"}
TRUTH_FIELDS = [name for name in load_schema("navfilter.Truth")["required"] if name != "t"]


def truth_state(rng, k):
    state = {name: float(rng.normal()) for name in TRUTH_FIELDS}
    state["north_m"] = float(k)
    return state


def gga_line(k):
    return f"\\s:gps1,c:{int(T0) + k}*00\\$GPGGA,120000.{k:02d},5900.000,N,01800.000,E,1,8,0.9,5.0,M,,M,,*47\r\n"


def write_sample_log(path, n_steps=60, flush_every=None, chunk_size=1 << 20, seed=3):
    """Two NMEA sources with latency jitter (arrivals out of order) and 1 Hz truth.

    Returns the expected messages as (topic, log_time_s, publish_time_s, data) in write order.
    """
    rng = np.random.default_rng(seed)
    expected = []
    with TrialLogWriter(path, METADATA, chunk_size=chunk_size) as writer:
        for k in range(n_steps):
            t = T0 + 0.1 * k
            for source in ("gps1", "gyro"):
                arrival = t + float(rng.uniform(0.0, 0.25))  # later sentences can arrive first
                writer.add_sentence(source, t, arrival, gga_line(k))
                expected.append((f"/nmea/{source}", arrival, t, {
                    "source": source, "t_meas": t, "t_arrival": arrival, "line": gga_line(k).rstrip()}))
            if k % 10 == 0:
                state = truth_state(rng, k)
                if k % 20 == 0:
                    state["wave_elevation_m"] = 0.5
                writer.add_truth(t, state)
                expected.append(("/truth", t, t, {"t": t, **state}))
            if flush_every and (k + 1) % flush_every == 0:
                writer.flush()
    return expected


def sorted_by_log_time(expected):
    return sorted(expected, key=lambda m: m[1])


def as_tuples(messages):
    return [(m.topic, m.log_time_s, m.publish_time_s, m.data) for m in messages]


def assert_same_messages(got, expected):
    assert [(m[0], m[3]) for m in got] == [(m[0], m[3]) for m in expected]
    assert np.allclose([m[1] for m in got], [m[1] for m in expected], rtol=0, atol=1e-6)
    assert np.allclose([m[2] for m in got], [m[2] for m in expected], rtol=0, atol=1e-6)


def read_quietly(path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an intact file must not need recovery
        return as_tuples(iter_messages(path))


def test_round_trip_counts_payloads_metadata_and_order(tmp_path):
    path = tmp_path / "trial.mcap"
    expected = write_sample_log(path)
    got = read_quietly(path)
    assert Counter(m[0] for m in got) == {"/nmea/gps1": 60, "/nmea/gyro": 60, "/truth": 6}
    log_times = [m[1] for m in got]
    assert log_times == sorted(log_times)
    # same log time ties keep write order, so a stable sort of the expectation is the oracle
    assert_same_messages(got, sorted_by_log_time(expected))
    assert read_metadata(path) == METADATA
    only_gyro = as_tuples(iter_messages(path, topics=["/nmea/gyro"]))
    assert_same_messages(only_gyro, sorted_by_log_time([m for m in expected if m[0] == "/nmea/gyro"]))


def test_file_layout_seen_by_the_mcap_reader(tmp_path):
    path = tmp_path / "trial.mcap"
    expected = write_sample_log(path)
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        assert (header.profile, header.library) == ("", "navfilter")
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        channels = {c.topic: c for c in summary.channels.values()}
        assert channels["/nmea/gps1"].metadata == {"source": "gps1"}
        for topic, schema_name in (("/nmea/gps1", "navfilter.NmeaSentence"), ("/truth", "navfilter.Truth")):
            schema = summary.schemas[channels[topic].schema_id]
            assert channels[topic].message_encoding == "json"
            assert (schema.name, schema.encoding) == (schema_name, "jsonschema")
            assert json.loads(schema.data) == load_schema(schema_name)
        raw = [(channel.topic, message) for _, channel, message in reader.iter_messages(log_time_order=False)]
    # integer-nanosecond timestamps: log_time = arrival, publish_time = measurement
    for (topic, message), (exp_topic, arrival, meas, _) in zip(raw, expected):
        assert topic == exp_topic
        assert (message.log_time, message.publish_time) == (round(arrival * 1e9), round(meas * 1e9))
    # the streaming reader checks the data-section CRC written at DataEnd
    with open(path, "rb") as f:
        assert sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False)) == 126


def test_payloads_conform_to_their_schemas(tmp_path):
    path = tmp_path / "trial.mcap"
    write_sample_log(path)
    json_types = {"number": (int, float), "string": str}
    for message in iter_messages(path):
        schema = load_schema("navfilter.Truth" if message.topic == "/truth" else "navfilter.NmeaSentence")
        assert set(schema["required"]) <= message.data.keys()
        for name, value in message.data.items():
            spec = schema["properties"].get(name, schema["additionalProperties"])
            assert spec is not False, name
            assert isinstance(value, json_types[spec["type"]])


def test_read_truth_columns_sorted_with_nan_for_missing_optional_fields(tmp_path):
    path = tmp_path / "truth.mcap"
    base = {name: 0.0 for name in TRUTH_FIELDS}
    with TrialLogWriter(path, METADATA) as writer:
        for t, north in ((T0 + 2.0, 2.0), (T0, 0.0), (T0 + 1.0, 1.0)):
            state = {**base, "north_m": north}
            if north == 1.0:
                state["wave_elevation_m"] = 0.25
            writer.add_truth(t, state)
    truth = read_truth(path)
    assert np.array_equal(truth["t"], [T0, T0 + 1.0, T0 + 2.0])
    assert np.array_equal(truth["north_m"], [0.0, 1.0, 2.0])
    assert np.array_equal(truth["wave_elevation_m"], [np.nan, 0.25, np.nan], equal_nan=True)
    assert set(TRUTH_FIELDS) <= truth.keys()


def test_add_json_with_inline_schema_and_numpy_values(tmp_path):
    path = tmp_path / "estimate.mcap"
    schema = {"title": "navfilter.Test", "type": "object"}
    with TrialLogWriter(path, METADATA) as writer:
        writer.add_json("/estimate", T0, {"x": np.float32(1.5), "P": np.eye(2)}, "navfilter.Test", schema)
    (message,) = iter_messages(path)
    assert message == LogMessage("/estimate", message.log_time_s, message.log_time_s,
                                 {"x": 1.5, "P": [[1.0, 0.0], [0.0, 1.0]]})
    assert message.log_time_s == pytest.approx(T0, abs=1e-6)


def test_writer_rejects_invalid_input(tmp_path):
    with pytest.raises(TypeError):
        TrialLogWriter(tmp_path / "a.mcap", {"seed": 42})
    with TrialLogWriter(tmp_path / "b.mcap", METADATA) as writer:
        with pytest.raises(ValueError, match="lacks required"):
            writer.add_truth(T0, {"north_m": 0.0})
        with pytest.raises(ValueError):
            writer.add_truth(T0, {**{name: 0.0 for name in TRUTH_FIELDS}, "heading_rad": math.nan})
        with pytest.raises(ValueError):
            writer.add_sentence("gps1", -1.0, T0, "$GPHDT,1.0,T*00")
        with pytest.raises(ValueError):
            writer.add_sentence("gps/1", T0, T0, "$GPHDT,1.0,T*00")
        with pytest.raises(ValueError, match="no bundled JSON schema"):
            writer.add_json("/x", T0, {}, "navfilter.DoesNotExist")
        writer.add_json("/x", T0, {}, "navfilter.A", {"title": "navfilter.A"})
        with pytest.raises(ValueError, match="already carries"):
            writer.add_json("/x", T0, {}, "navfilter.B", {"title": "navfilter.B"})


def chunk_spans(path):
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


def test_file_cut_mid_chunk_yields_complete_chunks_and_warns(tmp_path):
    path = tmp_path / "trial.mcap"
    expected = write_sample_log(path, flush_every=10)  # one chunk per 10 steps
    spans = chunk_spans(path)
    assert len(spans) == 6
    start, length = spans[3]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:start + length // 2])
    kept_steps = 30  # chunks 0..2 hold steps 0..29
    survivors = [m for m in expected if m[2] < T0 + 0.1 * kept_steps - 1e-9]
    with pytest.warns(TrialLogRecoveryWarning, match="recovered 63 messages"):
        got = as_tuples(iter_messages(cut))
    assert_same_messages(got, sorted_by_log_time(survivors))
    with pytest.warns(TrialLogRecoveryWarning):
        assert read_metadata(cut) == METADATA
    with pytest.warns(TrialLogRecoveryWarning):
        assert np.array_equal(read_truth(cut)["north_m"], [0.0, 10.0, 20.0])


def test_writer_crash_after_flush_keeps_flushed_messages(tmp_path):
    path = tmp_path / "live.mcap"
    snapshot = tmp_path / "crashed.mcap"
    base = {name: 0.0 for name in TRUTH_FIELDS}
    with TrialLogWriter(path, METADATA) as writer:
        for k in range(5):
            writer.add_truth(T0 + k, {**base, "north_m": float(k)})
        writer.flush()
        for k in range(5, 8):
            writer.add_truth(T0 + k, {**base, "north_m": float(k)})
        shutil.copyfile(path, snapshot)  # the process dies here: no finish(), open chunk lost
    with pytest.warns(TrialLogRecoveryWarning, match="never closed"):
        truth = read_truth(snapshot)
    assert np.array_equal(truth["north_m"], [0.0, 1.0, 2.0, 3.0, 4.0])
    assert read_truth(path)["north_m"].size == 8


def test_flipped_byte_in_a_chunk_raises(tmp_path):
    path = tmp_path / "trial.mcap"
    write_sample_log(path, flush_every=10)
    start, length = chunk_spans(path)[2]
    damaged = bytearray(path.read_bytes())
    damaged[start + length // 2] ^= 0x01
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(damaged))
    with pytest.raises(CorruptTrialLogError):
        list(iter_messages(bad))
    with pytest.raises(CorruptTrialLogError):
        read_metadata(bad)
    # without the summary the linear scan still checks each chunk's CRC
    truncated = tmp_path / "bad_truncated.mcap"
    truncated.write_bytes(bytes(damaged[:chunk_spans(path)[4][0] + 5]))
    with pytest.raises(CorruptTrialLogError):
        list(iter_messages(truncated))


def test_flipped_byte_in_summary_falls_back_to_data_section(tmp_path):
    path = tmp_path / "trial.mcap"
    expected = write_sample_log(path)
    data = bytearray(path.read_bytes())
    position = data.rindex(b"/nmea/gyro")  # channel record repeated in the summary section
    data[position + 6] ^= 0x20  # '/nmea/gyro' -> '/nmea/Gyro' in the summary only
    bad = tmp_path / "bad_summary.mcap"
    bad.write_bytes(bytes(data))
    with pytest.warns(TrialLogRecoveryWarning, match="summary CRC"):
        got = as_tuples(iter_messages(bad))
    assert_same_messages(got, sorted_by_log_time(expected))


def test_no_single_byte_flip_goes_unnoticed(tmp_path):
    path = tmp_path / "small.mcap"
    write_sample_log(path, n_steps=12, flush_every=4)
    reference = read_quietly(path)
    data = path.read_bytes()
    bad = tmp_path / "flipped.mcap"
    outcomes = Counter()
    for position in range(0, len(data), 3):
        damaged = bytearray(data)
        damaged[position] ^= 0x10
        bad.write_bytes(bytes(damaged))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                got = as_tuples(iter_messages(bad))
            except TrialLogError:
                outcomes["raised"] += 1
                continue
        recovered = any(issubclass(w.category, TrialLogRecoveryWarning) for w in caught)
        assert got == reference or recovered, f"silent change from a flip at byte {position}"
        outcomes["recovered" if recovered else "unchanged"] += 1
    assert outcomes["raised"] > 0 and outcomes["recovered"] > 0


def test_not_an_mcap_file(tmp_path):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    text = tmp_path / "log.nmea"
    text.write_bytes(b"$GPHDT,123.4,T*00\r\n" * 10)
    for path in (empty, text):
        with pytest.raises(TrialLogError, match="not an MCAP file"):
            list(iter_messages(path))
        with pytest.raises(TrialLogError):
            read_metadata(path)


@pytest.mark.parametrize("jitter_s", [0.0, 0.3, 50.0])
def test_messages_come_in_the_mcap_readers_log_time_order(tmp_path, jitter_s):
    """Chunks read in file order and merged: the same order as the mcap reader's log-time heap (log time, then
    file position), for a file in log-time order, one a little behind it (arrival latency) and one shuffled
    across many small chunks; with a topic selection too."""
    rng = np.random.default_rng(3)
    path = tmp_path / "order.mcap"
    with TrialLogWriter(path, {"ship": "x"}, chunk_size=2048) as log:
        for i in range(3000):
            t = 1.75e9 + 0.01 * (i // 3) + (rng.uniform(0.0, jitter_s) if i % 4 == 0 else 0.0)
            log.add_json(f"/topic{i % 3}", t, {"i": i}, "navfilter.Event", {"title": "e", "type": "object"})
    with open(path, "rb") as f:
        expected = [(channel.topic, message.log_time / 1e9, json.loads(message.data)["i"])
                    for _, channel, message in make_reader(f).iter_messages(log_time_order=True)]
    assert [(m.topic, m.log_time_s, m.data["i"]) for m in iter_messages(path)] == expected
    assert [m.data["i"] for m in iter_messages(path, prefixes=("/topic1",))] == \
        [i for topic, _, i in expected if topic == "/topic1"]
    assert [m.data["i"] for m in iter_messages(path, topics=["/topic0", "/topic2"])] == \
        [i for topic, _, i in expected if topic != "/topic1"]
