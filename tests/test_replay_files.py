"""The bundled replay trials are what the simulator makes today (golden-file change indication).

What the devices send (the NMEA text, every non-truth MCAP message) must be identical to the byte. The
truth channel carries full-precision floats, which differ in the last bits between CPUs (numpy's SIMD
paths for sin/cos/exp): it is compared to 1e-12 relative (seen: 1.4e-14 m in north/east on another
host). The MCAP's own bytes are not compared: its zstd chunks depend on the zstandard library's version."""

import json
import math
from pathlib import Path

from mcap.reader import make_reader

from navfilter.cli import main

REPLAY = Path(__file__).resolve().parent.parent / "replay"
CHANGED = "the simulator's output changed: if intended, regenerate replay/ with the commands in replay/README.md"


def mcap_records(path: Path) -> tuple[list, list]:
    """(metadata, messages) of an MCAP as plain tuples: its content, not its bytes."""
    with path.open("rb") as f:
        reader = make_reader(f)
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        messages = [(channel.topic, schema.name if schema else "", m.log_time, m.publish_time, m.sequence, m.data)
                    for schema, channel, m in reader.iter_messages(log_time_order=False)]
    return metadata, messages


def test_bundled_zigzag_is_reproduced_bit_for_bit(tmp_path):
    args = ["simulate", "--ship", "zeefakkel", "--trial", "zigzag", "--rudder", "10", "--sea-state", "3",
            "--wind", "8@240", "--current", "0.3@45", "--seed", "11",
            "--out", str(tmp_path / "z.mcap"), "--nmea-log", str(tmp_path / "z.nmea")]
    assert main(args) == 0
    made, bundled = (tmp_path / "z.nmea").read_bytes(), (REPLAY / "zeefakkel-zigzag10.nmea").read_bytes()
    assert made == bundled, CHANGED  # compared first, so a failure does not diff megabytes
    (made_meta, made_messages), (meta, messages) = mcap_records(tmp_path / "z.mcap"), mcap_records(
        REPLAY / "zeefakkel-zigzag10.mcap")
    assert made_meta == meta, CHANGED
    assert len(made_messages) == len(messages) > 10_000, CHANGED
    first_difference = next((i for i, (a, b) in enumerate(zip(made_messages, messages)) if not _same(a, b)), None)
    assert first_difference is None, f"{CHANGED} (message {first_difference}: {made_messages[first_difference][:5]})"


def _same(made: tuple, bundled: tuple) -> bool:
    if made[:5] != bundled[:5]:
        return False
    if made[0] != "/truth" or made[5] == bundled[5]:
        return made[5] == bundled[5]
    a, b = json.loads(made[5]), json.loads(bundled[5])
    return a.keys() == b.keys() and all(
        math.isclose(a[k], b[k], rel_tol=1e-12, abs_tol=1e-12 * (1.0 + abs(b[k])))
        if isinstance(b[k], float) else a[k] == b[k] for k in b)


def test_truth_comparison_tolerates_last_bits_only():
    base = ("/truth", "navfilter.Truth", 1, 1, 0)
    record = lambda **v: base + (json.dumps({"north_m": 1234.5, "mode": "x", **v}).encode(),)  # noqa: E731
    assert _same(record(), record())
    assert _same(record(north_m=1234.5 + 1.4e-14), record())
    assert not _same(record(north_m=1234.5 + 1e-6), record())
    assert not _same(record(mode="y"), record())
    assert not _same(("/nmea",) + base[1:] + (b"$A",), ("/nmea",) + base[1:] + (b"$B",))
