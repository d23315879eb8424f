"""Rewind equivalence: a measurement that arrives late, inside the history window, gives the filter the same
state as if it had come in time (the filter state is restored whole from the snapshot before it and the later
measurements are fused again).

The measurements are the simulator's, of the full suite (every device, the anemometer among them), taken from the
bundled zig-zag trial through the shared stream's decoders. For each kind one measurement, 25 s into the trial, is
held back and pushed 3 s late; the in-order reference pushes it in time. Both runs are then compared whole: the
state vector, its covariance and the states the filter keeps beside them (the VRU's heel low-pass above all).
"""

from pathlib import Path

import numpy as np
import pytest

from navfilter.adapters.replay import json_measurement, metadata_datum, nmea_line, raw_samples
from navfilter.config import load_sensor_suite
from navfilter.core.filter.navigator import Navigator
from navfilter.core.filter.stream import FUSION_DELAY_S, LiveStream
from navfilter.core.measurement import Kind

ZIGZAG = Path(__file__).resolve().parent.parent / "replay" / "zeefakkel-zigzag10.mcap"
DURATION_S = 40.0
HELD_AT_S = 25.0  # inside the 10 s history window when it arrives LATE_BY_S late
LATE_BY_S = 3.0


@pytest.fixture(scope="module")
def trial():
    """The zig-zag's first DURATION_S seconds of measurements (arrival order) and its datum."""
    taken = []
    stream = LiveStream(lambda datum: None, nmea_line, json_measurement, datum=metadata_datum(ZIGZAG),
                        withhold=lambda m, t_first_s: taken.append(m) or True)  # decode only: nothing is fused
    for sample in raw_samples(ZIGZAG):
        stream.feed(*sample)
    t0 = taken[0].t_meas_s
    return [m for m in taken if m.t_meas_s - t0 < DURATION_S], metadata_datum(ZIGZAG)


def run(ships, datum, items, late=()):
    """Push in the given order, moving the horizon as the stream does; ``late`` (held measurements, index) pushes
    the held ones just after items[index]."""
    nav = Navigator(ships["zeefakkel"], load_sensor_suite("full"), datum)
    held, after = late or ((), None)
    for i, m in enumerate(items):
        nav.push(m)
        nav.advance(m.t_arrival_s - FUSION_DELAY_S)
        if i == after:
            for h in held:
                nav.push(h)
    nav.flush()
    return nav


@pytest.mark.parametrize("kind", list(Kind), ids=lambda k: k.value)
def test_a_late_measurement_gives_the_state_of_the_in_order_run(ships, trial, kind):
    items, datum = trial
    t0 = items[0].t_meas_s
    primary = next(m.source for m in items if m.kind is kind)
    first = next(m for m in items if m.kind is kind and m.source == primary and m.t_meas_s - t0 >= HELD_AT_S)
    # held back: the measurement and its copies of the same time (GPS: the VTG's and the RMC's ground velocity)
    held = [m for m in items if (m.kind, m.source, m.t_meas_s) == (kind, primary, first.t_meas_s)]
    rest = [m for m in items if all(m is not h for h in held)]
    # in order: after the last measurement of the same time (the late push is last among them in the queue too)
    at = max(j for j, m in enumerate(rest) if m.t_meas_s <= first.t_meas_s)
    in_order = run(ships, datum, rest[:at + 1] + held + rest[at + 1:])
    arrives = next(j for j, m in enumerate(rest) if m.t_arrival_s >= held[-1].t_arrival_s + LATE_BY_S)
    late = run(ships, datum, rest, late=(held, arrives))

    assert in_order.health.rejections["late"] == late.health.rejections["late"] == 0
    assert in_order.health.sources[f"{primary}:{kind.value}"].received == \
        late.health.sources[f"{primary}:{kind.value}"].received
    np.testing.assert_allclose(late.x, in_order.x, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(late.p, in_order.p, rtol=0.0, atol=1e-12)
    assert late.t_s == in_order.t_s
    assert late.inputs == in_order.inputs  # held inputs, heel low-pass, wave-yaw scale, wind input
