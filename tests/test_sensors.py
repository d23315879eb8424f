"""Sensor models tested statistically over long runs against their closed-form behaviour."""

import math
from dataclasses import replace

import numpy as np
import pytest

from navfilter.core.geodesy import Datum
from navfilter.core.sensors.common import TruthSample, body_to_ned, lever_arm_position
from navfilter.core.sensors.gnss import GnssParams, GnssSimulator
from navfilter.core.sensors.gyrocompass import GyrocompassParams, GyrocompassSimulator, steady_speed_error_rad
from navfilter.core.sensors.speed_log import SpeedLogParams, SpeedLogSimulator
from navfilter.core.sensors.vru import VruParams, VruSimulator

DATUM = Datum(math.radians(52.0), math.radians(4.0))
STILL = TruthSample(t_s=0.0, north_m=0.0, east_m=0.0, down_m=0.0, lat_rad=DATUM.lat_rad, lon_rad=DATUM.lon_rad,
                    heading_rad=0.0, roll_rad=0.0, pitch_rad=0.0, velocity_ned_mps=(0.0, 0.0, 0.0),
                    rate_body_rad_s=(0.0, 0.0, 0.0), accel_body_mps2=(0.0, 0.0, 0.0),
                    water_velocity_body_mps=(0.0, 0.0), rudder_rad=0.0, rps=0.0, pitch_ratio=0.0, torque_nm=0.0)


def gps_errors(params, n, dt, rng):
    sim = GnssSimulator(params, DATUM, rng)
    errors = np.empty((n, 2))
    for k in range(n):
        fix = sim.sample(replace(STILL, t_s=k * dt))
        north, east, _ = DATUM.to_ned(fix.lat_rad, fix.lon_rad, 0.0)
        errors[k] = north, east
    return errors


def test_gps_coloured_error_sigma_and_correlation_time(rng):
    """First-order Gauss-Markov: std = sigma_gm, autocorrelation exp(-lag/tau) (±20 %)."""
    params = GnssParams(lever_arm_m=(0.0, 0.0, 0.0), gm_sigma_m=2.0, gm_tau_s=120.0, white_sigma_m=0.0)
    dt, n = 2.0, 30_000  # 500 tau per axis
    err = gps_errors(params, n, dt, rng)
    assert np.std(err, axis=0) == pytest.approx([2.0, 2.0], rel=0.2)
    lag = 30  # 60 s
    for axis in range(2):
        e = err[:, axis] - err[:, axis].mean()
        rho = np.dot(e[:-lag], e[lag:]) / np.dot(e, e)
        tau_est = -lag * dt / math.log(rho)
        assert tau_est == pytest.approx(120.0, rel=0.2)


def test_gps_white_noise_adds_in_quadrature(rng):
    params = GnssParams(lever_arm_m=(0.0, 0.0, 0.0), gm_sigma_m=1.0, gm_tau_s=10.0, white_sigma_m=1.0)
    err = gps_errors(params, 20_000, 1.0, rng)
    assert np.std(err, axis=0) == pytest.approx([math.sqrt(2.0)] * 2, rel=0.05)
    # lag-1 correlation: white noise does not correlate, GM does with exp(-1/10)
    e = err[:, 0] - err[:, 0].mean()
    rho1 = np.dot(e[:-1], e[1:]) / np.dot(e, e)
    assert rho1 == pytest.approx(0.5 * math.exp(-0.1), abs=0.03)


def test_gps_antenna_lever_arm_follows_roll():
    """A 10 m mast rolled 5 deg starboard-down puts the antenna 10 sin(5 deg) to starboard."""
    rolled = replace(STILL, roll_rad=math.radians(5.0))
    antenna = lever_arm_position(rolled, (0.0, 0.0, -10.0))
    assert antenna[1] == pytest.approx(10.0 * math.sin(math.radians(5.0)), abs=1e-12)
    assert antenna[2] == pytest.approx(-10.0 * math.cos(math.radians(5.0)), abs=1e-12)
    rot = body_to_ned(0.3, -0.2, 1.1)
    assert np.allclose(rot @ rot.T, np.eye(3))


def test_gps_dropouts_produce_no_fix(rng):
    params = GnssParams(dropout_rate_per_h=60.0, dropout_mean_s=10.0)
    sim = GnssSimulator(params, DATUM, rng)
    fixes = [sim.sample(replace(STILL, t_s=float(k))) for k in range(7200)]
    invalid = [f for f in fixes if not f.valid]
    # 120 dropouts of 10 s expected in 2 h: 1/6 of the time without fix (within sampling spread)
    assert 0.08 < len(invalid) / len(fixes) < 0.28
    assert all(f.quality == 0 and math.isnan(f.lat_rad) for f in invalid)


def gyro_run(params, truth_at, duration_s, dt, rng):
    sim = GyrocompassSimulator(params, rng)
    return np.array([[t, sim.sample(truth_at(t)).heading_rad, sim.error_rad]
                     for t in np.arange(0.0, duration_s, dt)])


def test_gyro_steady_speed_error_matches_formula(rng):
    """e_ss = -atan(V_N / (R_e Omega cos(lat))) within 5 % (≈ -1 deg at 10 kn at 52 N)."""
    v_north = 10 * 1852 / 3600
    truth = replace(STILL, velocity_ned_mps=(v_north, 0.0, 0.0))
    params = GyrocompassParams(bias_rad=0.0)
    run = gyro_run(params, lambda t: replace(truth, t_s=t), 600.0, 0.2, rng)
    expected = steady_speed_error_rad(v_north, DATUM.lat_rad)
    assert math.degrees(expected) == pytest.approx(-1.03, abs=0.02)
    measured = np.mean(np.unwrap(run[:, 1]))
    assert measured == pytest.approx(expected, rel=0.05)
    corrected = gyro_run(replace(params, speed_corrected=True), lambda t: replace(truth, t_s=t), 600.0, 0.2, rng)
    assert abs(np.mean(corrected[:, 1])) < 0.05 * abs(expected)


@pytest.mark.parametrize("rate_hz", [1.0, 5.0, 20.0])
def test_gyro_follow_up_lags_a_turn_by_tau_r_at_any_output_rate(rng, rate_hz):
    """The follow-up is continuous (tau y' = x - y): sampled at any rate, a steady turn reads psi - tau r
    and ROT reads r (the filter's model, updates), after the lag settles; before, the closed form
    psi - tau r (1 - e^{-t/tau}) of a lag that starts settled on a turn that starts at t = 0."""
    r, tau = math.radians(2.0), 0.3
    params = GyrocompassParams(bias_rad=0.0, speed_corrected=True, white_sigma_rad=0.0, resolution_rad=0.0,
                               rot_sigma_rad_s=0.0, rot_resolution_rad_s=0.0, follow_up_tau_s=tau)
    sim = GyrocompassSimulator(params, rng)
    sim.sample(STILL)
    for k in range(1, round(10 * rate_hz) + 1):
        t = k / rate_hz
        out = sim.sample(replace(STILL, t_s=t, heading_rad=r * t, rate_body_rad_s=(0.0, 0.0, r)))
        if k == 1:  # the first sample after the turn began at t = 0 (a ramp from the still sample)
            assert out.heading_rad == pytest.approx(r * t - tau * r * (1.0 - math.exp(-t / tau)), abs=1e-12)
    assert out.heading_rad == pytest.approx(r * t - tau * r, abs=1e-12)
    assert out.rate_of_turn_rad_s == pytest.approx(r, abs=1e-12)


def test_gyro_ballistic_transient_rings_at_the_schuler_period(rng):
    """After a reversal of course the non-ballistic part settles as a damped 84-min oscillation."""
    v = 5.0
    params = GyrocompassParams(bias_rad=0.0, ballistic_fraction=0.0, damping_ratio=0.1, white_sigma_rad=0.0,
                               resolution_rad=0.0)

    def truth_at(t):  # north at 5 m/s, then south from t = 0 on
        return replace(STILL, t_s=t, velocity_ned_mps=(v if t < 1.0 else -v, 0.0, 0.0))

    run = gyro_run(params, truth_at, 4 * 5064.0, 5.0, rng)
    e_final = steady_speed_error_rad(-v, DATUM.lat_rad)
    x = run[:, 2] - e_final
    crossings = run[1:, 0][np.diff(np.sign(x)) != 0]
    period = 2.0 * np.mean(np.diff(crossings[:4]))
    assert period == pytest.approx(5064.0 / math.sqrt(1 - 0.1**2), rel=0.03)


def test_vru_roll_error_in_steady_turn_is_filtered_atan(rng):
    """tau e' + e = -atan(u r / g): after a turn starts, e(t) = -atan(u r/g)(1 - exp(-t/tau))."""
    u, r, tau = 5.0, math.radians(1.0), 60.0
    params = VruParams(time_constant_s=tau, angle_sigma_rad=0.0, heave_sigma_m=0.0)
    sim = VruSimulator(params, rng)
    sim.sample(STILL)
    turning = replace(STILL, accel_body_mps2=(0.0, u * r, 0.0))
    target = -math.atan(u * r / 9.80665)
    assert math.degrees(target) == pytest.approx(-0.51, abs=0.01)  # Wulder: 5 m/s at 1 deg/s gives ≈ 0.5 deg
    for t in np.arange(0.1, 400.0, 0.1):
        out = sim.sample(replace(turning, t_s=float(t)))
        if abs(t - 60.0) < 1e-6 or abs(t - 399.9) < 1e-6:
            assert out.roll_rad == pytest.approx(target * (1 - math.exp(-t / tau)), rel=1e-3)


def test_speed_log_scale_and_offset_recovered(rng):
    """Regressing log output on the true water speed gives back 1 + k and b."""
    params = SpeedLogParams(lever_arm_m=(0.0, 0.0, 2.0), scale_factor=0.03, offset_mps=(0.08, -0.02),
                            smoothing_tau_s=3.0, white_sigma_mps=0.05)
    sim = SpeedLogSimulator(params, rng)
    speeds, outputs = [], []
    t = 0.0
    for u in np.linspace(1.0, 7.0, 13):
        for _ in range(400):
            t += 1.0
            out = sim.sample(replace(STILL, t_s=t, water_velocity_body_mps=(u, 0.3)))
            speeds.append(u)
            outputs.append((out.longitudinal_mps, out.transverse_mps))
    speeds, outputs = np.array(speeds), np.array(outputs)
    steady = np.tile(np.arange(400) >= 30, 13)  # past the smoothing transient
    slope, intercept = np.polyfit(speeds[steady], outputs[steady, 0], 1)
    assert slope == pytest.approx(1.03, abs=0.003)
    assert intercept == pytest.approx(0.08, abs=0.01)
    assert np.mean(outputs[steady, 1]) == pytest.approx(1.03 * 0.3 - 0.02, abs=0.005)


def test_speed_log_lever_arm_sees_yaw_rate():
    """u_s = u - y_s r, v_s = v + x_s r - z_s p (Wulder 1992 ch. 3.4)."""
    params = SpeedLogParams(lever_arm_m=(15.0, 1.0, 2.0))
    sim = SpeedLogSimulator(params, np.random.default_rng(0))
    truth = replace(STILL, rate_body_rad_s=(0.02, 0.0, 0.01), water_velocity_body_mps=(5.0, 0.1))
    u_s, v_s = sim.sensor_water_velocity(truth)
    assert u_s == pytest.approx(5.0 - 1.0 * 0.01)
    assert v_s == pytest.approx(0.1 + 15.0 * 0.01 - 2.0 * 0.02)
