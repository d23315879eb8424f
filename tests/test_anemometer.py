"""The anemometer: simulated apparent wind against closed forms and MWV on the wire."""

import math
from dataclasses import replace

import numpy as np
import pynmea2
import pytest

from navfilter.adapters.nmea0183 import decode, encode
from navfilter.adapters.nmea0183.devices import device_sentences
from navfilter.adapters.nmea0183.to_measurement import to_measurements
from navfilter.config import load_sensor_suite
from navfilter.core.disturbances.wind import relative_wind
from navfilter.core.geodesy import Datum
from navfilter.core.measurement import Kind
from navfilter.core.sensors.anemometer import (AnemometerOutput, AnemometerParams, AnemometerSimulator,
                                               level_air_velocity)
from navfilter.core.sensors.common import TruthSample

DATUM = Datum(math.radians(52.0), math.radians(4.0))
STILL = TruthSample(t_s=0.0, north_m=0.0, east_m=0.0, down_m=0.0, lat_rad=DATUM.lat_rad, lon_rad=DATUM.lon_rad,
                    heading_rad=0.0, roll_rad=0.0, pitch_rad=0.0, velocity_ned_mps=(0.0, 0.0, 0.0),
                    rate_body_rad_s=(0.0, 0.0, 0.0), accel_body_mps2=(0.0, 0.0, 0.0),
                    water_velocity_body_mps=(0.0, 0.0), rudder_rad=0.0, rps=0.0, pitch_ratio=0.0, torque_nm=0.0)
PERFECT = AnemometerParams(speed_scale=0.0, speed_sigma_mps=0.0, speed_sigma_fraction=0.0, angle_offset_rad=0.0,
                           angle_sigma_rad=0.0, smoothing_tau_s=0.0, flow_distortion=0.0)


def read(params, truth, rng=None):
    return AnemometerSimulator(params, rng or np.random.default_rng(1)).sample(truth)


# ------------------------------------------------------------------------------------------- the device model
def test_ship_under_way_in_calm_air_reads_a_head_wind_of_its_speed():
    """u = 5 m/s north, no wind, no rotation: apparent wind 5 m/s from dead ahead (angle 0), whatever the heading."""
    for heading in (0.0, 1.0, -2.5):
        truth = replace(STILL, heading_rad=heading, velocity_ned_mps=(5.0 * math.cos(heading),
                                                                      5.0 * math.sin(heading), 0.0))
        out = read(PERFECT, truth)
        assert out.speed_mps == pytest.approx(5.0, abs=1e-12)
        assert out.angle_rad == pytest.approx(0.0, abs=1e-12)


def test_beam_wind_at_rest_is_read_exactly():
    """At rest heading north, 10 m/s from the east: 10 m/s from +90 deg (starboard); from the west: -90 deg."""
    out = read(PERFECT, replace(STILL, wind_speed_mps=10.0, wind_from_rad=math.pi / 2))
    assert (out.speed_mps, out.angle_rad) == pytest.approx((10.0, math.pi / 2), abs=1e-12)
    out = read(PERFECT, replace(STILL, heading_rad=math.pi / 2, wind_speed_mps=10.0, wind_from_rad=0.0))
    assert (out.speed_mps, out.angle_rad) == pytest.approx((10.0, -math.pi / 2), abs=1e-12)


def test_simulated_reading_matches_relative_wind_of_the_wind_model():
    """No lever arm, no tilt: the device reads what disturbances.wind.relative_wind gives for the same motion."""
    params = replace(PERFECT, lever_arm_m=(0.0, 0.0, 0.0))
    heading, u_g, v_g = 0.7, 4.0, -0.3
    v_ned = (u_g * math.cos(heading) - v_g * math.sin(heading), u_g * math.sin(heading) + v_g * math.cos(heading), 0.0)
    out = read(params, replace(STILL, heading_rad=heading, velocity_ned_mps=v_ned, wind_speed_mps=8.0,
                               wind_from_rad=-2.0))
    assert (out.speed_mps, out.angle_rad) == pytest.approx(relative_wind(u_g, v_g, heading, 8.0, -2.0), abs=1e-12)


def test_masthead_roll_rate_is_felt_as_a_beam_wind():
    """Rolling to starboard at p, a masthead 12 m up moves to starboard at 12 p: air from starboard at 12 p."""
    out = read(replace(PERFECT, lever_arm_m=(0.0, 0.0, -12.0)), replace(STILL, rate_body_rad_s=(0.05, 0.0, 0.0)))
    assert (out.speed_mps, out.angle_rad) == pytest.approx((0.6, math.pi / 2), abs=1e-12)


def test_tilted_sensor_and_its_inverse():
    """A heeled sensor sees the beam component shortened by cos(roll); level_air_velocity undoes the tilt."""
    params = replace(PERFECT, lever_arm_m=(0.0, 0.0, 0.0))
    roll, pitch = math.radians(10.0), math.radians(-4.0)
    truth = replace(STILL, roll_rad=roll, pitch_rad=pitch, wind_speed_mps=10.0, wind_from_rad=math.radians(60.0))
    a_x, a_y = AnemometerSimulator(params, np.random.default_rng(1)).air_velocity_at_sensor(truth)
    level = level_air_velocity(float(a_x), float(a_y), roll, pitch)
    expected = (-10.0 * math.cos(math.radians(60.0)), -10.0 * math.sin(math.radians(60.0)))
    assert level == pytest.approx(expected, abs=1e-12)
    assert abs(a_y) < abs(expected[1]) * math.cos(roll) + 0.5  # the tilt is visible in the raw reading


def test_smoothing_lag_is_first_order_on_the_wind_vector():
    """A step from calm to 10 m/s from ahead reaches 1 - e^-1 of it after tau (exact steps of the lag)."""
    params = replace(PERFECT, smoothing_tau_s=2.0)
    sim = AnemometerSimulator(params, np.random.default_rng(1))
    sim.sample(STILL)
    for k in range(1, 21):  # 0.1 s steps to t = 2 s
        out = sim.sample(replace(STILL, t_s=0.1 * k, wind_speed_mps=10.0, wind_from_rad=0.0))
    assert out.speed_mps == pytest.approx(10.0 * (1.0 - math.exp(-1.0)), rel=1e-9)


def test_errors_scale_offset_and_noise(rng):
    """Mean reading (1 + k)(1 + k_fd) V from ahead, mean angle the offset; noise std as configured (±5 %)."""
    params = AnemometerParams(speed_scale=0.03, speed_sigma_mps=0.1, speed_sigma_fraction=0.02,
                              angle_offset_rad=math.radians(2.0), angle_sigma_rad=math.radians(2.0),
                              smoothing_tau_s=0.0, flow_distortion=0.02)
    sim = AnemometerSimulator(params, rng)
    outs = [sim.sample(replace(STILL, t_s=float(k), wind_speed_mps=10.0, wind_from_rad=0.0)) for k in range(20_000)]
    speeds = np.array([o.speed_mps for o in outs])
    angles = np.array([o.angle_rad for o in outs])
    mean_speed = 10.0 * 1.03 * 1.02
    assert speeds.mean() == pytest.approx(mean_speed, rel=2e-3)
    assert speeds.std() == pytest.approx(math.hypot(0.1, 0.02 * mean_speed), rel=0.05)
    assert math.degrees(angles.mean()) == pytest.approx(2.0, abs=0.05)
    assert math.degrees(angles.std()) == pytest.approx(2.0, rel=0.05)


def test_full_suite_has_an_anemometer_and_the_others_do_not():
    assert load_sensor_suite("full").anemometer is not None
    for name in ("basic", "real-A", "real-B", "real-C", "real-D", "real-E"):
        assert load_sensor_suite(name).anemometer is None


# ------------------------------------------------------------------------------------------- MWV on the wire
@pytest.mark.parametrize("units,scale", [("N", 1852.0 / 3600.0), ("M", 1.0), ("K", 1.0 / 3.6)])
@pytest.mark.parametrize("angle_deg,speed", [(0.0, 0.0), (57.5, 6.7), (-30.0, 12.3), (180.0, 25.0), (-0.04, 3.0)])
def test_mwv_round_trip_through_pynmea2_and_our_decoder(units, scale, angle_deg, speed):
    line = encode.mwv(math.radians(angle_deg), speed, "R", units)
    msg = pynmea2.parse(line, check=True)
    assert msg.sentence_type == "MWV" and msg.reference == "R" and msg.wind_speed_units == units
    assert msg.status == "A"
    assert float(msg.wind_angle) == pytest.approx(angle_deg % 360.0 if round(angle_deg % 360, 1) < 360 else 0.0,
                                                  abs=0.05)
    assert float(msg.wind_speed) * scale == pytest.approx(speed, abs=0.05 * scale + 1e-12)
    tagged, reading = decode.parse_line(encode.with_tag("WI01", 1750000000.0, line))
    (m,) = to_measurements(reading, tagged.source, tagged.t_meas_s, tagged.t_meas_s)
    assert m.kind is Kind.WIND and m.source == "WI01" and m.values["true_wind"] == 0.0
    assert abs(math.remainder(m.values["angle_rad"] - math.radians(angle_deg), 2 * math.pi)) <= math.radians(0.05)
    assert m.values["speed_mps"] == pytest.approx(speed, abs=0.05 * scale + 1e-12)


def test_mwv_rejects_bad_arguments():
    for kwargs in ({"reference": "X"}, {"units": "S"}):
        with pytest.raises(ValueError):
            encode.mwv(0.1, 5.0, **kwargs)
    for speed in (-1.0, math.nan):
        with pytest.raises(ValueError):
            encode.mwv(0.1, speed)


def test_device_sends_mwv_relative_in_its_units():
    params = replace(load_sensor_suite("full").anemometer, speed_units="M")
    (line,) = device_sentences("anemometer", params, AnemometerOutput(0.0, 7.25, math.radians(-90.0)))
    assert line.startswith("$WIMWV,270.0,R,7.2,M,A*") or line.startswith("$WIMWV,270.0,R,7.3,M,A*")
