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


def health_counts(nav):
    return {key: (h.received, h.accepted, dict(h.rejections)) for key, h in nav.health.sources.items()}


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
    # health counted once: the measurements fused again after the rewind are not counted twice
    assert health_counts(late) == health_counts(in_order)


def test_two_late_measurements_of_one_time_rewind_twice_to_the_same_state(ships, trial):
    """The second rewind lands on a snapshot taken after the first one re-fused the measurements of its time:
    it must fuse again only what came after that snapshot (no measurement twice)."""
    items, datum = trial
    t0 = items[0].t_meas_s
    first = next(m for m in items if m.kind is Kind.RATE_OF_TURN and m.t_meas_s - t0 >= HELD_AT_S)
    held = [m for m in items if m.source == first.source and m.t_meas_s == first.t_meas_s
            and m.kind in (Kind.HEADING, Kind.RATE_OF_TURN)]
    assert len(held) == 2
    rest = [m for m in items if all(m is not h for h in held)]
    at = max(j for j, m in enumerate(rest) if m.t_meas_s <= first.t_meas_s)
    in_order = run(ships, datum, rest[:at + 1] + held + rest[at + 1:])
    arrives = next(j for j, m in enumerate(rest) if m.t_arrival_s >= first.t_arrival_s + LATE_BY_S)
    late = Navigator(ships["zeefakkel"], load_sensor_suite("full"), datum)
    for i, m in enumerate(rest):
        late.push(m)
        late.advance(m.t_arrival_s - FUSION_DELAY_S)
        if i == arrives:
            for h in held:  # one at a time, the horizon moved between them
                late.push(h)
                late.advance(m.t_arrival_s - FUSION_DELAY_S)
    late.flush()
    np.testing.assert_allclose(late.x, in_order.x, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(late.p, in_order.p, rtol=0.0, atol=1e-12)
    assert late.inputs == in_order.inputs


def test_a_copy_of_the_filter_state_is_whole_and_independent():
    """Every field survives copy() (a field added without it would come back at its default) and no mutable
    part is shared with the original."""
    import dataclasses
    import math

    from navfilter.core.filter.state import N_STATES, FilterState, Inputs
    from navfilter.core.filter.vru_filter import VruFilter

    vru = VruFilter(None, 20.0)
    vru.update(1.0, 0.1, 0.02, 0.3)
    vru.propagate_error(1.0, 0.2, -0.1)
    st = FilterState(np.arange(N_STATES, dtype=float), np.eye(N_STATES) * 2.0, vru)
    values = {"t_s": 5.0, "inputs": Inputs(rudder_rad=0.1, wind_active=True), "pending_inputs": ["rudder"],
              "next_output_s": 5.1, "cov_dt": 0.3, "cov_model_based": True, "model_based": True,
              "noise_scale": {("GP01", "position"): 2.0}, "rejections_in_row": {("HE01", "heading"): 3},
              "gga_sources": {"GP01"}, "value_runs": {("HE01", "heading"): (0.5, 1.0, 4.0, 0.01)},
              "last_fix_s": 4.0, "t_initialised": 1.0}
    assert set(values) | {"x", "p", "vru"} == {f.name for f in dataclasses.fields(FilterState)}
    for name, value in values.items():
        setattr(st, name, value)
    twin = st.copy()
    for f in dataclasses.fields(FilterState):
        if f.name not in ("x", "p", "vru"):
            assert getattr(twin, f.name) == getattr(st, f.name), f.name
    assert np.array_equal(twin.x, st.x) and np.array_equal(twin.p, st.p)
    assert twin.vru.estimate == st.vru.estimate and twin.vru._t_error == st.vru._t_error
    st.x[0] = st.p[0, 0] = math.nan
    st.inputs.rudder_rad = 0.5
    st.pending_inputs.append("shaft")
    st.noise_scale[("GP01", "position")] = 3.0
    st.rejections_in_row.clear()
    st.gga_sources.add("GP02")
    st.value_runs.clear()
    st.vru.update(1.1, 0.2, 0.0, None)
    assert twin.x[0] == 0.0 and twin.p[0, 0] == 2.0 and twin.inputs.rudder_rad == 0.1
    assert twin.pending_inputs == ["rudder"] and twin.noise_scale == {("GP01", "position"): 2.0}
    assert twin.rejections_in_row == {("HE01", "heading"): 3} and twin.gga_sources == {"GP01"}
    assert twin.value_runs == {("HE01", "heading"): (0.5, 1.0, 4.0, 0.01)}
    assert twin.vru.estimate.t_s == 1.0


def test_building_an_estimate_changes_no_health(ships, trial):
    """Device timeouts are a step of the timeline at each grid time, not a side effect of the estimate."""
    items, datum = trial
    nav = run(ships, datum, items)
    before = {key: h.as_dict(nav.t_s) for key, h in nav.health.sources.items()}
    assert before["HE01:heading"]["status"] == "ok"
    later = nav.state.copy()
    later.t_s += 5.0  # every device silent for longer than its timeout
    estimate = nav.timeline.estimates.estimate(later, nav.datum)
    assert estimate.values["mode"] == "model_only"
    assert {key: h.as_dict(nav.t_s) for key, h in nav.health.sources.items()} == before
    nav.advance(nav.t_s + 5.0)
    assert nav.health.sources["HE01:heading"].status.value == "timed_out"


def rolling_ship(datum, vru: bool):
    """60 s at rest with a fix at 1 Hz, a heading at 2 Hz, and (vru) a 5 Hz VRU rolling 3 deg at 8 s: items in
    time order, the VRU's between the filtered ones."""
    from navfilter.core.measurement import Measurement

    t, out = 1_750_000_000.0, []
    for k in range(300):
        tk = t + k * 0.2
        if k % 5 == 0:
            out.append(Measurement(Kind.POSITION, "GP01", tk, tk, {"lat_rad": datum.lat_rad, "lon_rad": datum.lon_rad}))
        if k % 5 in (0, 2):
            out.append(Measurement(Kind.HEADING, "HE01", tk, tk, {"heading_rad": 0.01}))
        if vru:
            roll = 0.02 + 0.05 * np.sin(2 * np.pi * k * 0.2 / 8.0)
            out.append(Measurement(Kind.ATTITUDE, "VR01", tk, tk, {"roll_rad": roll, "pitch_rad": 0.0}))
    return out


def stepwise_and_at_once(ships, datum, items):
    stepwise = Navigator(ships["zeefakkel"], load_sensor_suite("full"), datum)
    at_once = Navigator(ships["zeefakkel"], load_sensor_suite("full"), datum)
    for m in items:
        stepwise.push(m)
        stepwise.advance(m.t_meas_s)
        at_once.push(m)
    at_once.advance(items[-1].t_meas_s)
    stepwise.advance(items[-1].t_meas_s)
    return stepwise, at_once


def test_without_a_vru_the_horizons_do_not_matter(ships, trial):
    stepwise, at_once = stepwise_and_at_once(ships, trial[1], rolling_ship(trial[1], vru=False))
    np.testing.assert_allclose(at_once.x, stepwise.x, rtol=0.0, atol=1e-12)


def test_with_a_vru_the_horizons_do_not_matter(ships, trial):
    """A rewind re-fuses in one pass what the in-order run fused over many horizons: exact only if the result
    does not depend on where the horizons stopped."""
    stepwise, at_once = stepwise_and_at_once(ships, trial[1], rolling_ship(trial[1], vru=True))
    assert at_once.inputs.roll_lf_rad == pytest.approx(stepwise.inputs.roll_lf_rad, abs=1e-12)
