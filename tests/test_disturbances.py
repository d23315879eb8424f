"""Tests for navfilter.core.disturbances: current, wind (Blendermann 1994) and waves.

References are closed forms, published numbers (A&S Bessel tables, MSS blendermann94.m evaluated by
hand), finite differences and seeded statistics.
"""

import math

import numpy as np
import pytest
from scipy import integrate

from navfilter.core.disturbances.current import CurrentParams, GaussMarkovCurrent, gauss_markov_step
from navfilter.core.disturbances.waves import (
    GRAVITY_M_S2,
    HullWaveParams,
    WaveComponents,
    barrier_reflection_squared,
    jonswap,
    mean_drift_force,
    orbital_velocity_ne,
    pierson_moskowitz,
    realize_waves,
    sea_state_to_hs_tp,
    wave_motion,
)
from navfilter.core.disturbances.wind import (
    GustyWind,
    WindageParams,
    harris_integral_time_scale_s,
    BLENDERMANN_COEFFICIENTS,
    relative_wind,
    wind_coefficient_slopes,
    wind_coefficients,
    wind_force,
    wind_load_body,
)

RHO_WATER = 1025.0
HULL = HullWaveParams(
    length_m=60.0,
    beam_m=12.0,
    draught_m=4.0,
    roll_period_s=10.0,
    roll_damping_ratio=0.05,
    heave_period_s=6.0,
    pitch_period_s=6.0,
    heave_pitch_damping_ratio=0.3,
)
WINDAGE = WindageParams(
    frontal_area_m2=100.0, lateral_area_m2=400.0, length_oa_m=50.0, lateral_centre_x_m=2.0,
    vessel_type="research vessel",
)


def _autocorrelation(x, lag):
    x = np.asarray(x) - np.mean(x)
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))


def _single_wave(omega_rad_s, direction_to_rad, amplitude_m=1.0, phase_rad=0.0):
    def arr(v):
        return np.array([float(v)])

    return WaveComponents(
        amplitude_m=arr(amplitude_m),
        omega_rad_s=arr(omega_rad_s),
        wavenumber_rad_m=arr(omega_rad_s**2 / GRAVITY_M_S2),
        direction_to_rad=arr(direction_to_rad),
        phase_rad=arr(phase_rad),
    )


def _response_amplitude(omega_rad_s, direction_to_rad, dof, hull=HULL, heading_rad=0.0):
    """|RAO| of one DOF for a unit wave at zero speed, from the in-phase and quadrature responses."""
    in_phase = wave_motion(_single_wave(omega_rad_s, direction_to_rad), hull, 0.0, 0.0, 0.0, heading_rad, 0.0)
    quadrature = wave_motion(
        _single_wave(omega_rad_s, direction_to_rad, phase_rad=-np.pi / 2), hull, 0.0, 0.0, 0.0, heading_rad, 0.0
    )
    return math.hypot(in_phase.position[dof], quadrature.position[dof])


# ----------------------------------------------------------------------------------------------- current


def test_constant_current_points_toward_its_set():
    current = GaussMarkovCurrent(CurrentParams(speed_mps=0.8, set_rad=np.pi / 2), np.random.default_rng(0))
    np.testing.assert_allclose(current.velocity_ne, [0.0, 0.8], atol=1e-12)  # set east: flows toward east
    current.step(60.0)
    np.testing.assert_allclose(current.velocity_ne, [0.0, 0.8], atol=1e-12)


def test_gauss_markov_step_without_noise_decays_exponentially():
    state = gauss_markov_step(np.array([1.0, -2.0]), 30.0, 100.0, 0.0, np.random.default_rng(0))
    np.testing.assert_allclose(state, np.exp(-0.3) * np.array([1.0, -2.0]), rtol=1e-14)


def test_current_variation_has_stationary_sigma_and_correlation_time():
    sigma_mps, tau_s, dt_s = 0.2, 100.0, 10.0
    current = GaussMarkovCurrent(CurrentParams(0.5, 0.3, sigma_mps, tau_s), np.random.default_rng(42))
    mean_ne = 0.5 * np.array([np.cos(0.3), np.sin(0.3)])
    record = np.empty((60_000, 2))
    for i in range(record.shape[0]):
        record[i] = current.velocity_ne - mean_ne
        current.step(dt_s)
    lag = int(tau_s / dt_s)
    for component in record.T:
        assert np.std(component) == pytest.approx(sigma_mps, rel=0.15)
        tau_estimate_s = -lag * dt_s / math.log(_autocorrelation(component, lag))
        assert tau_estimate_s == pytest.approx(tau_s, rel=0.15)
    assert abs(np.corrcoef(record.T)[0, 1]) < 0.1  # independent components


# -------------------------------------------------------------------------------------------------- wind


def test_relative_wind_known_cases():
    # Ship at rest heading north, wind from east: apparent wind from starboard beam.
    speed, angle = relative_wind(0.0, 0.0, 0.0, 10.0, np.pi / 2)
    assert (speed, angle) == pytest.approx((10.0, np.pi / 2))
    # Heading east, wind from north: it comes from port.
    assert relative_wind(0.0, 0.0, np.pi / 2, 10.0, 0.0)[1] == pytest.approx(-np.pi / 2)
    # Calm air, ship making 5 m/s: a 5 m/s head wind.
    assert relative_wind(5.0, 0.0, 1.0, 0.0, 0.0) == pytest.approx((5.0, 0.0))
    # 10 m/s ahead plus 10 m/s true wind from starboard: from 45 deg starboard at 10*sqrt(2).
    assert relative_wind(10.0, 0.0, 0.0, 10.0, np.pi / 2) == pytest.approx((10.0 * math.sqrt(2), np.pi / 4))
    # Stern wind: from dead astern is +pi, never -pi.
    assert relative_wind(0.0, 0.0, 0.0, 10.0, np.pi)[1] == pytest.approx(np.pi)
    # Running before the wind at the wind speed: no apparent wind.
    assert relative_wind(7.0, 0.0, 0.3, 7.0, 0.3 + np.pi)[0] == pytest.approx(0.0, abs=1e-12)


def test_wind_force_signs():
    head = wind_force(15.0, 0.0, WINDAGE)
    assert head[0] < 0.0
    assert head[1] == pytest.approx(0.0, abs=1e-9)
    stern = wind_force(15.0, np.pi, WINDAGE)
    assert stern[0] > 0.0
    starboard_beam = wind_force(15.0, np.pi / 2, WINDAGE)
    assert starboard_beam[1] < 0.0
    # Centroid 2 m forward of midship: a beam wind pushes the bow downwind (to port).
    assert starboard_beam[2] < 0.0
    # Starboard bow wind turns the bow to port, starboard quarter wind turns it to starboard.
    assert wind_force(15.0, np.radians(45.0), WINDAGE)[2] < 0.0
    assert wind_force(15.0, np.radians(135.0), WINDAGE)[2] > 0.0


def test_wind_coefficients_are_mirror_symmetric():
    gamma = np.linspace(0.01, np.pi - 0.01, 37)
    c_x, c_y, c_n = wind_coefficients(gamma, WINDAGE)
    c_x_m, c_y_m, c_n_m = wind_coefficients(-gamma, WINDAGE)
    np.testing.assert_allclose(c_x_m, c_x, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(c_y_m, -c_y, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(c_n_m, -c_n, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize(
    ("angle_deg", "expected"),
    [
        # MSS blendermann94.m evaluated by hand, research vessel row (CD_t 0.85, CD_lAF 0.55 / 0.65,
        # delta 0.60), A_F = 100, A_L = 400, L_oa = 50, s_L = 2, at Blendermann's gamma = 60 and 150 deg.
        # gamma = 60: den = 1 - 0.3 (1 - 0.1375/0.85) sin^2(120) = 0.811397
        #   C_X = -0.55 cos60/den, C_Y = 0.85 sin60/den, C_N = (0.04 + 0.18 pi/6) C_Y
        (-60.0, (-0.3389216, 0.9072273, 0.1217933)),
        # gamma = 150: den = 1 - 0.3 (1 - 0.1625/0.85) sin^2(300) = 0.818015
        (-150.0, (0.6881496, 0.5195506, -0.0771510)),
        # Our angle is +clockwise (from starboard): the mirror image flips C_Y and C_N.
        (60.0, (-0.3389216, -0.9072273, -0.1217933)),
        (90.0, (0.0, -0.85, -0.034)),
    ],
)
def test_wind_coefficients_match_mss_formula_by_hand(angle_deg, expected):
    assert wind_coefficients(np.radians(angle_deg), WINDAGE) == pytest.approx(expected, rel=1e-6, abs=1e-12)


@pytest.mark.parametrize("vessel_type", sorted(BLENDERMANN_COEFFICIENTS))
def test_float_wind_load_equals_wind_force_of_relative_wind(rng, vessel_type):
    """wind_load_body (the filter's float twin) = wind_force(*relative_wind(...)) for every Blendermann row."""
    windage = WindageParams(40.0, 160.0, 44.0, 2.0, vessel_type)
    for _ in range(200):
        u_air, v_air = rng.normal(0.0, 8.0, 2)
        expected = wind_force(math.hypot(u_air, v_air), math.atan2(-v_air, -u_air), windage)
        assert np.allclose(wind_load_body(u_air, v_air, windage), expected, rtol=1e-12, atol=1e-9)
        assert np.allclose(wind_load_body(u_air, v_air, windage, with_gradient=True)[0], expected, rtol=1e-12,
                           atol=1e-9)


@pytest.mark.parametrize("vessel_type", ["research vessel", "cargo vessel, loaded", "tanker, loaded"])
def test_wind_load_gradient_and_coefficient_slopes_match_central_differences(rng, vessel_type):
    windage = WindageParams(40.0, 160.0, 44.0, 2.0, vessel_type)
    h = 1e-6
    for _ in range(100):
        gamma = rng.uniform(-np.pi, np.pi)
        if min(abs(abs(gamma) - np.pi / 2), abs(gamma), np.pi - abs(gamma)) < 1e-3:
            continue  # CD_l_AF switches bow/stern at 90 deg (a kink); |gamma| kinks at 0 and pi
        numeric = (np.array(wind_coefficients(gamma + h, windage)) - wind_coefficients(gamma - h, windage)) / (2 * h)
        assert np.allclose(wind_coefficient_slopes(gamma, windage), numeric, rtol=1e-6, atol=1e-8)
        speed = rng.uniform(1.0, 20.0)
        u_air, v_air = -speed * math.cos(gamma), -speed * math.sin(gamma)
        _, gradient = wind_load_body(u_air, v_air, windage, with_gradient=True)
        numeric = np.column_stack([
            (np.array(wind_load_body(u_air + h, v_air, windage)) - wind_load_body(u_air - h, v_air, windage)) / (2 * h),
            (np.array(wind_load_body(u_air, v_air + h, windage)) - wind_load_body(u_air, v_air - h, windage)) / (2 * h)])
        assert np.allclose(gradient, numeric, rtol=1e-6, atol=1e-6 * np.max(np.abs(numeric)))


def test_wind_force_scales_coefficients_by_areas():
    speed, angle = 12.0, np.radians(-60.0)
    q = 0.5 * 1.225 * speed**2
    np.testing.assert_allclose(
        wind_force(speed, angle, WINDAGE),
        [q * -0.3389216 * 100.0, q * 0.9072273 * 400.0, q * 0.1217933 * 400.0 * 50.0],
        rtol=1e-6,
    )


def test_unknown_vessel_type_is_rejected():
    with pytest.raises(ValueError, match="vessel_type"):
        WindageParams(100.0, 400.0, 50.0, vessel_type="submarine")


def test_harris_time_scale_matches_spectrum_integral():
    mean_speed_mps, length_m = 12.0, 1800.0

    def harris(f_hz):  # Harris (1971), one-sided; kappa cancels in S(0)/sigma^2
        return 4.0 * length_m * mean_speed_mps / (2.0 + (f_hz * length_m / mean_speed_mps) ** 2) ** (5.0 / 6.0)

    variance, _ = integrate.quad(harris, 0.0, np.inf, limit=500)
    assert harris_integral_time_scale_s(mean_speed_mps) == pytest.approx(harris(0.0) / (4.0 * variance), rel=1e-6)
    assert harris_integral_time_scale_s(10.0) == pytest.approx(15.13, abs=0.01)


def test_gusty_wind_statistics():
    mean_speed_mps, dt_s = 12.0, 1.0
    wind = GustyWind(mean_speed_mps, np.pi, np.random.default_rng(7), sigma_fraction=0.1)
    n = 60_000
    speed = np.empty(n)
    direction = np.empty(n)
    for i in range(n):
        speed[i], direction[i] = wind.speed_mps, wind.from_rad
        wind.step(dt_s)
    assert np.all((direction > -np.pi) & (direction <= np.pi))
    deviation = np.angle(np.exp(1j * (direction - np.pi)))  # deviation from the mean "from south"
    assert np.mean(speed) == pytest.approx(mean_speed_mps, rel=0.02)
    assert np.std(speed) == pytest.approx(0.1 * mean_speed_mps, rel=0.15)
    assert np.std(deviation) == pytest.approx(np.radians(5.0), rel=0.15)
    lag = round(wind.tau_s / dt_s)
    for series in (speed, deviation):
        tau_estimate_s = -lag * dt_s / math.log(_autocorrelation(series, lag))
        assert tau_estimate_s == pytest.approx(wind.tau_s, rel=0.15)


# ------------------------------------------------------------------------------------------------- waves


def test_sea_state_table():
    hs = [sea_state_to_hs_tp(code)[0] for code in range(10)]
    assert hs[0] == 0.0
    assert np.all(np.diff(hs) > 0)
    # WMO 3700 code 5 "rough" is 2.5-4 m; NORSOK mean Tp = 4.883 + 2.68 * 3.25^0.54 = 9.948 s.
    assert sea_state_to_hs_tp(5) == pytest.approx((3.25, 9.948), abs=1e-3)
    for code, (low_m, high_m) in {2: (0.1, 0.5), 4: (1.25, 2.5), 7: (6.0, 9.0)}.items():
        assert low_m < sea_state_to_hs_tp(code)[0] < high_m
    with pytest.raises(ValueError):
        sea_state_to_hs_tp(10)


@pytest.mark.parametrize("spectrum", ["pm", "jonswap_1", "jonswap_3.3", "jonswap_5"])
@pytest.mark.parametrize(("hs_m", "tp_s"), [(1.0, 6.0), (4.0, 10.0)])
def test_spectrum_integrates_to_hs_and_peaks_at_tp(spectrum, hs_m, tp_s):
    omega = np.linspace(0.01, 12.0, 400_001)
    if spectrum == "pm":
        s = pierson_moskowitz(omega, hs_m, tp_s)
    else:
        s = jonswap(omega, hs_m, tp_s, gamma=float(spectrum.split("_")[1]))
    m0 = integrate.trapezoid(s, omega)
    assert 4.0 * math.sqrt(m0) == pytest.approx(hs_m, rel=0.02)
    assert omega[np.argmax(s)] == pytest.approx(2.0 * np.pi / tp_s, rel=1e-3)


def test_jonswap_reduces_to_pm_and_matches_dnv_normalisation():
    omega = np.linspace(0.2, 3.0, 50)
    np.testing.assert_allclose(jonswap(omega, 2.0, 8.0, gamma=1.0), pierson_moskowitz(omega, 2.0, 8.0), rtol=1e-9)
    # DNV-RP-C205: S_J = (1 - 0.287 ln gamma) S_PM gamma^r approximately; compare far from the peak (r ~ 0).
    far = np.array([3.0])
    ratio = jonswap(far, 2.0, 8.0, gamma=3.3) / pierson_moskowitz(far, 2.0, 8.0)
    assert ratio[0] == pytest.approx(1.0 - 0.287 * math.log(3.3), rel=0.01)


def test_realized_sea_energy_and_layout():
    rng = np.random.default_rng(3)
    sea = realize_waves(3.0, 9.0, 0.0, rng, n_frequencies=20, n_directions=3)
    assert sea.amplitude_m.shape == (60,)
    assert 4.0 * math.sqrt(np.sum(sea.amplitude_m**2) / 2.0) == pytest.approx(3.0, rel=0.02)
    np.testing.assert_allclose(sea.wavenumber_rad_m, sea.omega_rad_s**2 / GRAVITY_M_S2)
    assert np.unique(sea.omega_rad_s).size == sea.omega_rad_s.size  # jittered: no shared frequency
    # Waves from north travel toward the south, spread within +-90 deg.
    offset = np.angle(np.exp(1j * (sea.direction_to_rad - np.pi)))
    assert np.all(np.abs(offset) < np.pi / 2)
    energy_weighted_offset = np.sum(sea.amplitude_m**2 * offset) / np.sum(sea.amplitude_m**2)
    assert energy_weighted_offset == pytest.approx(0.0, abs=1e-12)


def test_calm_sea_gives_no_motion():
    sea = realize_waves(*sea_state_to_hs_tp(0), 0.0, np.random.default_rng(0))
    assert sea.amplitude_m.size == 0
    motion = wave_motion(sea, HULL, 1.7e9, 100.0, -50.0, 0.4, 5.0)
    for array in (motion.position, motion.velocity, motion.acceleration):
        np.testing.assert_array_equal(array, np.zeros(6))
    np.testing.assert_array_equal(orbital_velocity_ne(sea, 0.0, 0.0, 0.0, 1.0), np.zeros(2))
    np.testing.assert_array_equal(mean_drift_force(sea, HULL, 0.0), np.zeros(3))


def test_heave_follows_long_waves_and_vanishes_for_short_waves():
    head_sea = np.pi  # ship heading north, waves travelling south
    long_wave_omega = math.sqrt(GRAVITY_M_S2 * 2.0 * np.pi / (50.0 * HULL.length_m))
    assert _response_amplitude(long_wave_omega, head_sea, 2) == pytest.approx(1.0, abs=0.01)
    short_wave_omega = math.sqrt(GRAVITY_M_S2 * 2.0 * np.pi / (HULL.length_m / 10.0))
    assert _response_amplitude(short_wave_omega, head_sea, 2) < 0.01
    # lambda = 2L: length averaging sinc(pi/2) = 2/pi times Smith factor times |H|.
    k = np.pi / HULL.length_m
    omega = math.sqrt(GRAVITY_M_S2 * k)
    omega_n = 2.0 * np.pi / HULL.heave_period_s
    gain = omega_n**2 / abs(omega_n**2 - omega**2 + 2j * HULL.heave_pitch_damping_ratio * omega_n * omega)
    expected = math.exp(-k * HULL.draught_m) * (2.0 / np.pi) * gain
    assert _response_amplitude(omega, head_sea, 2) == pytest.approx(expected, rel=1e-9)
    # lambda = L in head seas: crests and troughs cancel over the length.
    assert _response_amplitude(math.sqrt(GRAVITY_M_S2 * 2.0 * np.pi / HULL.length_m), head_sea, 2) < 1e-12


def test_quasi_static_signs_follow_the_wave_surface():
    omega = 0.01  # lambda ~ 600 km and far below every natural frequency: the hull follows the surface
    k = omega**2 / GRAVITY_M_S2
    crest = wave_motion(_single_wave(omega, np.pi), HULL, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert crest.position[2] == pytest.approx(-1.0, rel=1e-3)  # lifted: heave is + down
    # Following sea, theta = pi/2: the surface rises toward the bow -> bow up, slope a k.
    following = wave_motion(_single_wave(omega, 0.0, phase_rad=np.pi / 2), HULL, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert following.position[4] == pytest.approx(k, rel=1e-3)
    # Wave travelling to starboard, theta = pi/2: the surface rises to starboard -> starboard up (roll < 0).
    beam = wave_motion(_single_wave(omega, np.pi / 2, phase_rad=np.pi / 2), HULL, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert beam.position[3] == pytest.approx(-k, rel=1e-3)


def test_symmetry_zeroes_the_uncoupled_dofs():
    omega = 0.9
    head = wave_motion(_single_wave(omega, np.pi, phase_rad=0.4), HULL, 0.0, 0.0, 0.0, 0.0, 0.0).position
    beam = wave_motion(_single_wave(omega, np.pi / 2, phase_rad=0.4), HULL, 0.0, 0.0, 0.0, 0.0, 0.0).position
    quartering = wave_motion(_single_wave(omega, np.pi / 4, phase_rad=0.4), HULL, 0.0, 0.0, 0.0, 0.0, 0.0).position
    np.testing.assert_allclose(head[[1, 3, 5]], 0.0, atol=1e-12)  # no sway, roll, yaw in head seas
    np.testing.assert_allclose(beam[[0, 4, 5]], 0.0, atol=1e-12)  # no surge, pitch, yaw in beam seas
    assert abs(quartering[5]) > 1e-4


def test_roll_in_beam_seas_peaks_near_roll_period():
    omegas = np.linspace(0.2, 1.5, 261)
    roll = [_response_amplitude(w, np.pi / 2, 3) for w in omegas]
    assert omegas[int(np.argmax(roll))] == pytest.approx(2.0 * np.pi / HULL.roll_period_s, rel=0.1)
    # Lightly damped: the resonant roll is several times the wave slope there.
    peak_omega = omegas[int(np.argmax(roll))]
    assert max(roll) > 5.0 * peak_omega**2 / GRAVITY_M_S2


def test_velocity_and_acceleration_are_time_derivatives():
    sea = realize_waves(2.5, 8.0, np.radians(30.0), np.random.default_rng(11))
    heading_rad, speed_mps, north0_m, east0_m = np.radians(70.0), 6.0, 120.0, -40.0

    def motion_at(t_s):
        along_m = speed_mps * t_s
        return wave_motion(sea, HULL, t_s, north0_m + along_m * math.cos(heading_rad),
                           east0_m + along_m * math.sin(heading_rad), heading_rad, speed_mps)

    h = 1e-4
    for t_s in (3.0, 57.3, 400.0):
        now, before, after = motion_at(t_s), motion_at(t_s - h), motion_at(t_s + h)
        np.testing.assert_allclose(now.velocity, (after.position - before.position) / (2 * h), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(
            now.acceleration, (after.velocity - before.velocity) / (2 * h), rtol=1e-6, atol=1e-9
        )


def test_encounter_period_head_seas_shorter_than_following():
    omega, speed_mps = 0.8, 5.0
    k = omega**2 / GRAVITY_M_S2
    dt_s, n = 0.05, 8000
    periods = {}
    for name, direction_to in (("head", np.pi), ("following", 0.0)):
        wave = _single_wave(omega, direction_to)
        heave = np.array([wave_motion(wave, HULL, i * dt_s, speed_mps * i * dt_s, 0.0, 0.0, speed_mps).position[2]
                          for i in range(n)])
        up = np.flatnonzero((heave[:-1] < 0.0) & (heave[1:] >= 0.0))
        periods[name] = (up[-1] - up[0]) * dt_s / (up.size - 1)
    assert periods["head"] == pytest.approx(2 * np.pi / (omega + k * speed_mps), rel=0.01)
    assert periods["following"] == pytest.approx(2 * np.pi / (omega - k * speed_mps), rel=0.01)
    assert periods["head"] < periods["following"]


def test_heave_std_matches_spectral_integral():
    hs_m, tp_s = 3.0, 9.0
    sea = realize_waves(hs_m, tp_s, 0.0, np.random.default_rng(5), n_frequencies=40, n_directions=2,
                        spreading="none")
    dt_s = 0.5
    heave = np.array([wave_motion(sea, HULL, i * dt_s, 0.0, 0.0, 0.0, 0.0).position[2] for i in range(21_600)])

    # Head sea, zero speed: |RAO| = exp(-kT) |sinc(kL/2)| |H(w)| (box hull, Smith-corrected Froude-Krylov).
    omega = np.linspace(0.05, 4.0, 20_001)
    k = omega**2 / GRAVITY_M_S2
    omega_n = 2.0 * np.pi / HULL.heave_period_s
    gain = omega_n**2 / np.abs(omega_n**2 - omega**2 + 2j * HULL.heave_pitch_damping_ratio * omega_n * omega)
    rao = np.exp(-k * HULL.draught_m) * np.abs(np.sinc(k * HULL.length_m / (2.0 * np.pi))) * gain
    expected_std_m = math.sqrt(integrate.trapezoid(rao**2 * jonswap(omega, hs_m, tp_s), omega))
    assert np.std(heave) == pytest.approx(expected_std_m, rel=0.10)


def test_orbital_velocity_closed_form_and_hull_limit():
    wave = _single_wave(0.7, np.pi / 2, amplitude_m=1.5, phase_rad=0.2)  # travelling east
    k = 0.7**2 / GRAVITY_M_S2
    t_s, east_m, depth_m = 12.0, 30.0, 3.0
    expected = 1.5 * 0.7 * math.exp(-k * depth_m) * math.cos(0.7 * t_s - k * east_m + 0.2)
    np.testing.assert_allclose(orbital_velocity_ne(wave, t_s, 0.0, east_m, depth_m), [0.0, expected], atol=1e-12)
    # A tiny hull at rest, heading north, moves with the surface water: surge/sway rate = orbital velocity.
    sea = realize_waves(2.0, 7.0, 1.0, np.random.default_rng(2))
    speck = HullWaveParams(1e-6, 1e-6, 1e-6, 10.0, 0.1, 6.0, 6.0, 0.3)
    motion = wave_motion(sea, speck, 33.0, 10.0, 20.0, 0.0, 0.0)
    surface_velocity = orbital_velocity_ne(sea, 33.0, 10.0, 20.0, 0.0)
    np.testing.assert_allclose(motion.velocity[:2], surface_velocity, atol=1e-6 * np.linalg.norm(surface_velocity))


def test_ursell_barrier_reflection_matches_bessel_tables():
    # A&S Table 9.8: I1(1) = 0.5651591, K1(1) = 0.6019072.
    expected = (np.pi * 0.5651591) ** 2 / ((np.pi * 0.5651591) ** 2 + 0.6019072**2)
    assert barrier_reflection_squared(1.0) == pytest.approx(expected, rel=1e-6)
    assert barrier_reflection_squared(1e-3) < 1e-5
    assert barrier_reflection_squared(50.0) == pytest.approx(1.0, abs=1e-12)


def test_drift_on_vertical_cylinder_matches_short_wave_limit():
    # Short-wave drift on a vertical circular cylinder of diameter D: F = (2/3) (rho g a^2 / 2) D.
    diameter_m = 10.0
    cylinder = HullWaveParams(diameter_m, diameter_m, 5.0, 10.0, 0.1, 6.0, 6.0, 0.3)
    omega = math.sqrt(GRAVITY_M_S2 * 4.0)  # k T = 20: fully reflecting
    expected_n = (2.0 / 3.0) * 0.5 * RHO_WATER * GRAVITY_M_S2 * 0.5**2 * diameter_m
    for heading_rad in (0.0, 0.7, 2.0):
        force = mean_drift_force(_single_wave(omega, np.pi, amplitude_m=0.5), cylinder, heading_rad)
        # Force along the waves' travel (south) whatever the heading; no moment on a circle.
        north_east = np.array([[math.cos(heading_rad), -math.sin(heading_rad)],
                               [math.sin(heading_rad), math.cos(heading_rad)]]) @ force[:2]
        np.testing.assert_allclose(north_east, [-expected_n, 0.0], rtol=1e-4, atol=1e-5 * expected_n)
        assert abs(force[2]) < 1e-6 * expected_n * diameter_m


def test_drift_force_signs_and_scaling_on_ship():
    omega = 1.0
    head = mean_drift_force(_single_wave(omega, np.pi), HULL, 0.0)
    assert head[0] < 0.0
    assert abs(head[1]) < 1e-9 * abs(head[0]) and abs(head[2]) < 1e-9 * abs(head[0]) * HULL.length_m
    from_starboard = mean_drift_force(_single_wave(omega, -np.pi / 2), HULL, 0.0)
    assert from_starboard[1] < 0.0
    assert abs(from_starboard[1]) > 3.0 * abs(head[0])  # the long side reflects more
    # Waves on the starboard bow turn the bow away, toward beam seas.
    starboard_bow = mean_drift_force(_single_wave(omega, np.radians(225.0)), HULL, 0.0)
    assert starboard_bow[2] < 0.0
    np.testing.assert_allclose(
        mean_drift_force(_single_wave(omega, np.pi, amplitude_m=2.0), HULL, 0.0), 4.0 * head, rtol=1e-12
    )
    long_wave = mean_drift_force(_single_wave(0.1, np.pi), HULL, 0.0)
    assert abs(long_wave[0]) < 1e-3 * abs(head[0])
