"""The filter's maths against independent references: filterpy, finite differences, closed forms."""

import math
from dataclasses import replace

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from navfilter.config import load_sensor_suite
from navfilter.core.filter import ekf
from navfilter.core.filter.model import ProcessModel, ProcessNoise
from navfilter.core.filter.state import N_STATES, Inputs, S
from navfilter.core.filter.updates import Attitude, MeasurementModels
from navfilter.core.geodesy import Datum
from navfilter.core.measurement import Kind, Measurement

DATUM = Datum(math.radians(52.0), math.radians(4.0))


def test_update_matches_filterpy(rng):
    """Same x and P as filterpy's EKF update (which uses the Joseph form too) on a random linear case."""
    n, m = 6, 3
    x = rng.normal(size=n)
    a = rng.normal(size=(n, n))
    p = a @ a.T + n * np.eye(n)
    hm = rng.normal(size=(m, n))
    r = np.diag(rng.uniform(0.5, 2.0, m))
    z = hm @ x + rng.normal(size=m)
    ours_x, ours_p, innovation = ekf.update(x, p, z, hm @ x, hm, r)
    kf = ExtendedKalmanFilter(dim_x=n, dim_z=m)
    kf.x, kf.P, kf.R = x.reshape(n, 1).copy(), p.copy(), r.copy()
    kf.update(z.reshape(m, 1), HJacobian=lambda _: hm, Hx=lambda s: hm @ s)
    assert innovation.accepted
    assert np.allclose(ours_x, kf.x.ravel(), atol=1e-12)
    assert np.allclose(ours_p, kf.P, atol=1e-10)


@pytest.mark.parametrize("probability", [0.99, 0.9973, 0.9999])
def test_gate_is_the_chi_square_quantile(probability):
    from scipy.stats import chi2

    assert ekf.chi2_gate(2, probability) == pytest.approx(-2.0 * math.log(1.0 - probability), rel=1e-12)  # closed form
    for dof in (1, 2, 3):
        assert ekf.chi2_gate(dof, probability) == pytest.approx(chi2.ppf(probability, dof), rel=1e-12)


def test_gate_rejects_and_leaves_state_untouched():
    x, p = np.zeros(2), np.eye(2)
    hm = np.eye(2)
    gate = ekf.chi2_gate(2, 0.9999)
    assert gate == pytest.approx(18.42, abs=0.01)
    new_x, new_p, innovation = ekf.update(x, p, np.array([10.0, 0.0]), np.zeros(2), hm, np.eye(2), gate=gate)
    assert not innovation.accepted and innovation.reason == "gate"
    assert innovation.nis == pytest.approx(50.0)
    assert new_x is x and new_p is p


def test_angle_innovation_is_wrapped():
    x, p = np.array([math.pi - 0.01]), np.eye(1) * 0.01
    new_x, _, innovation = ekf.update(x, p, np.array([-math.pi + 0.01]), x.copy(), np.eye(1), np.eye(1) * 0.01,
                                      angle_rows=(0,))
    assert innovation.innovation[0] == pytest.approx(0.02)
    assert new_x[0] == pytest.approx(math.pi, abs=1e-9)


def test_van_loan_series_matches_matrix_exponential():
    from scipy.linalg import expm

    a = np.array([[0.0, 1.0], [-0.01, -0.05]])
    qc = np.diag([0.0, 1e-3])
    dt = 0.2
    f, q = ekf.van_loan_discretise(a, qc, dt)
    third_order = np.linalg.norm(a * dt, 2) ** 3 / 6  # first neglected term of the series
    assert np.max(np.abs(f - expm(a * dt))) <= third_order
    # exact Q by Van Loan's block exponential
    block = np.block([[-a, qc], [np.zeros((2, 2)), a.T]]) * dt
    e = expm(block)
    q_exact = e[2:, 2:].T @ e[:2, 2:]
    assert np.allclose(q, q_exact, rtol=1e-3, atol=1e-3 * np.max(np.abs(q_exact)))


def random_filter_state(rng):
    x = np.zeros(N_STATES)
    x[S.NORTH], x[S.EAST], x[S.HEADING] = rng.uniform(-500, 500, 2).tolist() + [rng.uniform(-3, 3)]
    x[S.U], x[S.V], x[S.R] = rng.uniform(2, 6), rng.uniform(-0.5, 0.5), rng.uniform(-0.05, 0.05)
    x[S.CURRENT_N:S.CURRENT_E + 1] = rng.uniform(-0.5, 0.5, 2)
    x[S.GPS_BIAS_N:] = rng.normal(0, 0.01, N_STATES - S.GPS_BIAS_N)
    return x


def numeric_jacobian(fun, x, step=1e-6):
    cols = []
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = step * max(1.0, abs(x[i]))
        cols.append((fun(x + e) - fun(x - e)) / (2 * e[i]))
    return np.column_stack(cols)


@pytest.mark.parametrize("model_based", [True, False])
def test_process_jacobian_matches_finite_differences(ships, rng, model_based):
    model = ProcessModel(ships["zeefakkel"], load_sensor_suite("full"), ProcessNoise(), DATUM.lat_rad)
    inputs = Inputs(rudder_rad=0.1, rps=5.0, pitch_ratio=0.6, torque_nm=1000.0, roll_lf_rad=0.02)
    for _ in range(20):
        x = random_filter_state(rng)
        _, a = model.derivative(x, inputs, model_based, with_jacobian=True)
        numeric = numeric_jacobian(lambda s: model.derivative(s, inputs, model_based)[0], x)
        assert np.allclose(a, numeric, rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("ship_name", ["zeefakkel", "mariner"])
def test_process_jacobian_with_the_wind_load_matches_finite_differences(ships, rng, ship_name):
    """With the anemometer's wind held as an input, A includes d(tau_wind/m)/d(psi, u, v, current) (wind_input)."""
    model = ProcessModel(ships[ship_name], load_sensor_suite("full"), ProcessNoise(), DATUM.lat_rad)
    for _ in range(20):
        wind = rng.uniform(-12, 12, 2)
        inputs = Inputs(rudder_rad=0.1, rps=1.2, pitch_ratio=0.6, torque_nm=1000.0, roll_lf_rad=0.02,
                        wind_n_mps=wind[0], wind_e_mps=wind[1], wind_active=True)
        x = random_filter_state(rng)
        _, a = model.derivative(x, inputs, True, with_jacobian=True)
        numeric = numeric_jacobian(lambda s: model.derivative(s, inputs, True)[0], x)
        assert np.allclose(a, numeric, rtol=1e-5, atol=1e-9)
        _, calm = model.derivative(x, replace(inputs, wind_active=False), True, with_jacobian=True)
        wind_terms = (a - calm)[np.ix_([S.U, S.V, S.R], [S.HEADING, S.U, S.V, S.CURRENT_N, S.CURRENT_E])]
        assert np.max(np.abs(wind_terms)) > 1e-6  # the wind terms are there (and checked above)
        assert np.array_equal(np.delete(a - calm, [S.U, S.V, S.R], axis=0), np.zeros((N_STATES - 3, N_STATES)))


@pytest.mark.parametrize("kind,values", [
    (Kind.POSITION, {"lat_rad": math.radians(52.001), "lon_rad": math.radians(4.002)}),
    (Kind.GROUND_VELOCITY, {"sog_mps": 4.0, "cog_rad": 0.3}),
    (Kind.HEADING, {"heading_rad": 0.2}),
    (Kind.RATE_OF_TURN, {"rate_rad_s": 0.01}),
    (Kind.WATER_SPEED, {"long_mps": 4.0, "trans_mps": 0.1}),
])
def test_measurement_jacobians_match_finite_differences(rng, kind, values):
    models = MeasurementModels(load_sensor_suite("full"), DATUM)
    attitude = Attitude(roll_rad=0.05, pitch_rad=-0.02, roll_rate_rad_s=0.03)
    m = Measurement(kind, "X", 0.0, 0.0, values)
    for _ in range(20):
        x = random_filter_state(rng)
        built = models.build(m, x, attitude)
        numeric = numeric_jacobian(lambda s: models.build(m, s, attitude).h, x)
        if kind is Kind.HEADING:  # the speed-error term's speed derivatives are considered, not used
            considered = [S.U, S.V, S.CURRENT_N]
            assert np.all(built.H[:, considered] == 0.0)
            assert np.max(np.abs(numeric[:, considered])) < 5e-3  # |de_ss/dV_N| ≈ 1/286 rad per m/s
            numeric[:, considered] = 0.0
        if kind is Kind.WATER_SPEED:  # the transverse row's dh/dk = v_s is considered, not used (updates.py)
            assert built.H[1, S.LOG_SCALE] == 0.0 and built.H[0, S.LOG_SCALE] != 0.0
            numeric[1, S.LOG_SCALE] = 0.0
        assert np.allclose(built.H, numeric, rtol=1e-5, atol=1e-8)


def test_bound_covariance_keeps_psd():
    p = np.array([[4.0, 1.9], [1.9, 1.0]])
    bounded = ekf.bound_covariance(p, np.array([0.0, 0.0]), np.array([1.0, 1.0]))
    assert np.all(np.diag(bounded) <= 1.0 + 1e-12)
    assert np.all(np.linalg.eigvalsh(bounded) >= -1e-12)


def test_wave_yaw_shaping_filter_has_its_nominal_variance(ships):
    """Stationary covariance of the wave-yaw block (Lyapunov A P + P A^T + Qc = 0, scipy) is diag(s^2, w0^2 s^2)."""
    from scipy.linalg import solve_continuous_lyapunov

    noise = ProcessNoise()
    model = ProcessModel(ships["zeefakkel"], load_sensor_suite("full"), noise, DATUM.lat_rad)
    _, a = model.derivative(np.zeros(N_STATES), Inputs(), False, with_jacobian=True)
    block = [S.WAVE_YAW, S.WAVE_YAW_RATE]
    qc = model.spectral_densities(False, Inputs(wave_variance_scale=4.0))
    p = solve_continuous_lyapunov(a[np.ix_(block, block)], -qc[np.ix_(block, block)])
    sigma2 = 4.0 * noise.wave_yaw_sigma_rad**2
    assert np.allclose(p, np.diag([sigma2, noise.wave_yaw_omega_rad_s**2 * sigma2]), rtol=1e-9, atol=1e-15)


def test_log_sees_the_wave_yaw_rate_through_its_smoothing_lag():
    """h of the transverse log on a wave-yaw sinusoid at w0 equals the simulated first-order lag of lx r_w."""
    suite = load_sensor_suite("full")
    models = MeasurementModels(suite, DATUM)
    w0, tau, lx = models.wave_omega, suite.speed_log.smoothing_tau_s, suite.speed_log.lever_arm_m[0]
    dt = 0.01
    t = np.arange(0.0, 20 * tau, dt)
    rate = 0.01 * np.sin(w0 * t)
    lagged = np.zeros_like(rate)
    for i in range(1, len(t)):  # exact step of tau y' + y = lx r_w for r_w linear over dt (reference)
        g = math.exp(-dt / tau)
        lagged[i] = g * lagged[i - 1] + (1 - g) * lx * rate[i] - (tau * (1 - g) - g * dt) * lx * (rate[i] - rate[i - 1]) / dt
    m = Measurement(Kind.WATER_SPEED, "X", 0.0, 0.0, {"long_mps": 0.0, "trans_mps": 0.0})
    for i in range(len(t) - 200, len(t), 37):  # steady state
        x = np.zeros(N_STATES)
        x[S.WAVE_YAW_RATE], x[S.WAVE_YAW] = rate[i], -0.01 * math.cos(w0 * t[i]) / w0
        assert models.build(m, x, Attitude()).h[1] == pytest.approx(lagged[i], abs=3e-4)  # 0.5 % of the 0.06 m/s amplitude
