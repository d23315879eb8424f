"""Wind loads on the above-water hull (Blendermann 1994) and a gusty wind for the simulator.

Angles: the relative (apparent) wind angle gamma is the direction the apparent wind comes FROM,
measured from the bow, clockwise (positive = wind from starboard), wrapped to (-pi, pi]. gamma = 0 is a
head wind, gamma = pi a stern wind. Forces are in body axes (x forward, y starboard, N positive
bow-to-starboard).
"""

import math
from dataclasses import dataclass

import numpy as np

from navfilter.core.angles import wrap_pi
from navfilter.core.stochastic import gauss_markov_step

AIR_DENSITY_KG_M3 = 1.225
"""ISA sea-level air density."""

BLENDERMANN_COEFFICIENTS = {
    # vessel type: (CD_t, CD_l_AF bow (|gamma| <= pi/2), CD_l_AF stern, delta)
    # Blendermann (1994) Table, as tabulated in Fossen (2021) §10.1.2 and MSS blendermann94.m.
    # (The table's roll factor kappa is omitted: the simulator takes no wind heel moment.)
    "car carrier": (0.95, 0.55, 0.60, 0.80),
    "cargo vessel, loaded": (0.85, 0.65, 0.55, 0.40),
    "cargo vessel, container on deck": (0.85, 0.55, 0.50, 0.40),
    "container ship, loaded": (0.90, 0.55, 0.55, 0.40),
    "destroyer": (0.85, 0.60, 0.65, 0.65),
    "diving support vessel": (0.90, 0.60, 0.80, 0.55),
    "drilling vessel": (1.00, 0.85, 0.925, 0.10),
    "ferry": (0.90, 0.45, 0.50, 0.80),
    "fishing vessel": (0.95, 0.70, 0.70, 0.40),
    "liquefied natural gas tanker": (0.70, 0.60, 0.65, 0.50),
    "offshore supply vessel": (0.90, 0.55, 0.80, 0.55),
    "passenger liner": (0.90, 0.40, 0.40, 0.80),
    "research vessel": (0.85, 0.55, 0.65, 0.60),
    "speed boat": (0.90, 0.55, 0.60, 0.60),
    "tanker, loaded": (0.70, 0.90, 0.55, 0.40),
    "tanker, in ballast": (0.70, 0.75, 0.55, 0.40),
    "tender": (0.85, 0.55, 0.55, 0.65),
}

HARRIS_LENGTH_SCALE_M = 1800.0
"""Length scale L of the Harris (1971) gust spectrum."""


@dataclass(frozen=True)
class WindageParams:
    """Above-water geometry for Blendermann's wind coefficients.

    frontal_area_m2 : frontal (transverse) projected area A_F.
    lateral_area_m2 : lateral projected area A_L.
    length_oa_m : length over all L_oa.
    lateral_centre_x_m : longitudinal position of the centroid of A_L, + forward of midship (Blendermann's s_L).
    vessel_type : a key of :data:`BLENDERMANN_COEFFICIENTS`.
    """

    frontal_area_m2: float
    lateral_area_m2: float
    length_oa_m: float
    lateral_centre_x_m: float = 0.0
    vessel_type: str = "research vessel"

    def __post_init__(self):
        if self.vessel_type not in BLENDERMANN_COEFFICIENTS:
            raise ValueError(
                f"unknown vessel_type {self.vessel_type!r}; expected one of {sorted(BLENDERMANN_COEFFICIENTS)}"
            )
        if min(self.frontal_area_m2, self.lateral_area_m2, self.length_oa_m) <= 0.0:
            raise ValueError("areas and length must be > 0")


def relative_wind(u_ground_mps, v_ground_mps, heading_rad, wind_speed_mps, wind_from_rad):
    """Apparent wind from true wind and ship motion — Fossen (2021) §10.1.

    The apparent wind velocity is the true (earth-fixed) wind velocity minus the ship's velocity over
    ground, both expressed in body axes.

    Parameters
    ----------
    u_ground_mps, v_ground_mps : float
        Ship velocity over ground in body axes (surge forward, sway to starboard), m/s.
    heading_rad : float
        Ship heading psi, clockwise from north.
    wind_speed_mps : float
        True wind speed.
    wind_from_rad : float
        Direction the true wind blows FROM, clockwise from north (meteorological convention).

    Returns
    -------
    (speed_mps, angle_rad)
        Apparent wind speed and the direction it comes FROM relative to the bow, clockwise, in (-pi, pi].
    """
    # True wind velocity (blowing toward from + pi) in body axes.
    toward_rel_rad = wind_from_rad + np.pi - heading_rad
    u_air_mps = wind_speed_mps * np.cos(toward_rel_rad) - u_ground_mps
    v_air_mps = wind_speed_mps * np.sin(toward_rel_rad) - v_ground_mps
    speed_mps = np.hypot(u_air_mps, v_air_mps)
    angle_rad = wrap_pi(np.arctan2(-v_air_mps, -u_air_mps))
    return float(speed_mps), angle_rad


def wind_coefficients(angle_rad, params: WindageParams):
    """Blendermann (1994) wind coefficients C_X, C_Y, C_N — Fossen (2021) §10.1.2, MSS blendermann94.m.

    With g = |gamma| in [0, pi] (Blendermann's angle of attack, wind on one side):
        CD_l = CD_l_AF(g) A_F / A_L,    den = 1 - (delta/2) (1 - CD_l/CD_t) sin^2(2g)
        C_X = -CD_l_AF(g) cos g / den,   C_Y' = CD_t sin g / den,
        C_N' = (s_L/L_oa - 0.18 (g - pi/2)) C_Y'.
    C_Y', C_N' are for wind on the port side (force to starboard); the hull is port/starboard symmetric,
    so C_Y = -sign(gamma) C_Y' and C_N = -sign(gamma) C_N' in this module's convention.

    Returns
    -------
    (C_X, C_Y, C_N) : floats or arrays shaped like ``angle_rad``.
    """
    cd_t, cd_l_af_bow, cd_l_af_stern, delta = BLENDERMANN_COEFFICIENTS[params.vessel_type]
    gamma = wrap_pi(angle_rad)
    g = np.abs(gamma)
    cd_l_af = np.where(g <= np.pi / 2.0, cd_l_af_bow, cd_l_af_stern)
    cd_l = cd_l_af * params.frontal_area_m2 / params.lateral_area_m2
    den = 1.0 - 0.5 * delta * (1.0 - cd_l / cd_t) * np.sin(2.0 * g) ** 2
    c_x = -cd_l_af * np.cos(g) / den
    c_y_port = cd_t * np.sin(g) / den
    c_n_port = (params.lateral_centre_x_m / params.length_oa_m - 0.18 * (g - np.pi / 2.0)) * c_y_port
    side = np.where(gamma < 0.0, 1.0, -1.0)  # wind from port pushes to starboard
    c_y = side * c_y_port
    c_n = side * c_n_port
    if np.ndim(gamma) == 0:
        return float(c_x), float(c_y), float(c_n)
    return c_x, c_y, c_n


def wind_force(speed_mps, angle_rad, params: WindageParams, rho_air=AIR_DENSITY_KG_M3):
    """Wind force and moment tau_wind = [X, Y, N] — Blendermann (1994), Fossen (2021) §10.1.

    X = q C_X A_F,  Y = q C_Y A_L,  N = q C_N A_L L_oa,  q = rho_air V_r^2 / 2.

    Parameters
    ----------
    speed_mps : apparent wind speed V_r.
    angle_rad : apparent wind angle (from, relative to bow, clockwise).
    params : WindageParams
    rho_air : air density (kg/m^3).

    Returns
    -------
    ndarray (3,) : [X_N, Y_N, N_Nm] in body axes.
    """
    c_x, c_y, c_n = wind_coefficients(angle_rad, params)
    dynamic_pressure_pa = 0.5 * rho_air * speed_mps**2
    return dynamic_pressure_pa * np.array(
        [
            c_x * params.frontal_area_m2,
            c_y * params.lateral_area_m2,
            c_n * params.lateral_area_m2 * params.length_oa_m,
        ]
    )


def harris_integral_time_scale_s(mean_speed_mps, length_scale_m=HARRIS_LENGTH_SCALE_M):
    """Integral time scale of the Harris (1971) gust spectrum — T = S(0) / (4 sigma^2).

    Harris: S(f) = 4 kappa L U / (2 + (f L/U)^2)^(5/6) (one-sided, Hz; L = 1800 m; Harris 1971, as quoted in Fossen 2021 §10.1). Its variance is
    sigma^2 = 4 kappa U^2 I with I = int_0^inf (2 + x^2)^(-5/6) dx = 2^(-1/3) sqrt(pi) Gamma(1/3) / (2 Gamma(5/6)),
    which gives T = L Gamma(5/6) / (2 sqrt(2 pi) Gamma(1/3) U) ~= 0.0840 L / U (151 s / U for L = 1800 m),
    independent of kappa. A first-order Gauss-Markov process with this tau has the same S(0)/sigma^2.
    """
    if mean_speed_mps <= 0.0:
        return math.inf
    return (
        length_scale_m
        * math.gamma(5.0 / 6.0)
        / (2.0 * math.sqrt(2.0 * math.pi) * math.gamma(1.0 / 3.0) * mean_speed_mps)
    )


class GustyWind:
    """True wind with Gauss-Markov gusts on speed and direction, fitted to the Harris (1971) time scale.

    speed = max(U + u_g, 0) with u_g first-order Gauss-Markov, std ``sigma_fraction * U`` and correlation
    time ``tau_s`` (default: :func:`harris_integral_time_scale_s` of U). For reference, Harris with surface
    drag kappa = 0.0026 gives sigma ~= 0.13 U. The direction (FROM, clockwise from north) carries its own
    Gauss-Markov deviation with std ``direction_sigma_rad`` and the same tau. Both start stationary.
    """

    def __init__(
        self,
        mean_speed_mps: float,
        from_rad: float,
        rng: np.random.Generator,
        sigma_fraction: float = 0.1,
        tau_s: float | None = None,
        direction_sigma_rad: float = math.radians(5.0),
    ):
        if mean_speed_mps < 0.0 or sigma_fraction < 0.0 or direction_sigma_rad < 0.0:
            raise ValueError("mean speed, sigma_fraction and direction_sigma_rad must be >= 0")
        self.mean_speed_mps = float(mean_speed_mps)
        self.mean_from_rad = float(wrap_pi(from_rad))
        self.tau_s = harris_integral_time_scale_s(mean_speed_mps) if tau_s is None else float(tau_s)
        self._speed_sigma_mps = sigma_fraction * self.mean_speed_mps
        self._direction_sigma_rad = float(direction_sigma_rad)
        self._rng = rng
        self._gust_mps = self._speed_sigma_mps * rng.standard_normal()
        self._direction_dev_rad = self._direction_sigma_rad * rng.standard_normal()

    @property
    def speed_mps(self) -> float:
        """Instantaneous true wind speed (m/s), never negative."""
        return max(self.mean_speed_mps + self._gust_mps, 0.0)

    @property
    def from_rad(self) -> float:
        """Instantaneous direction the wind blows from, clockwise from north, in (-pi, pi]."""
        return wrap_pi(self.mean_from_rad + self._direction_dev_rad)

    def step(self, dt_s: float) -> None:
        """Advance both Gauss-Markov states by dt_s seconds (exact discretisation)."""
        self._gust_mps = float(gauss_markov_step(self._gust_mps, dt_s, self.tau_s, self._speed_sigma_mps, self._rng))
        self._direction_dev_rad = float(
            gauss_markov_step(self._direction_dev_rad, dt_s, self.tau_s, self._direction_sigma_rad, self._rng)
        )


def wind_load_body(u_air_mps: float, v_air_mps: float, params: WindageParams, rho_air=AIR_DENSITY_KG_M3,
                   with_gradient: bool = False):
    """[X, Y, N] of the air moving past the ship at (u_air, v_air) — body axes, the velocity the air blows
    TOWARD relative to the ship — on Python floats, optionally with d[X, Y, N] / d(u_air, v_air).

    The same formulas as ``wind_force(*relative_wind(...))`` (V_r = |(u_air, v_air)|, gamma =
    atan2(-v_air, -u_air)); tests check both agree. The navigation filter calls it for every evaluation
    of its process model, where numpy's per-call overhead on scalars would cost ~20 us each time.

    Gradient (chain rule; q = rho V_r^2 / 2, C'(gamma) from :func:`wind_coefficient_slopes`):
        d tau_i / d a = rho a A_i C_i(gamma) + q A_i C_i'(gamma) d gamma / d a,
        d gamma / d u_air = -v_air / V_r^2,  d gamma / d v_air = u_air / V_r^2,
    so q d gamma / d a = (rho / 2) (-v_air, u_air): no singularity in calm air.

    Returns
    -------
    (X, Y, N) floats, or ((X, Y, N), ((dX/du, dX/dv), (dY/du, dY/dv), (dN/du, dN/dv))) with the gradient.
    """
    speed_sq = u_air_mps * u_air_mps + v_air_mps * v_air_mps
    gamma = math.atan2(-v_air_mps, -u_air_mps)
    c_x, c_y, c_n, dc_x, dc_y, dc_n = _coefficients_float(gamma, params, with_gradient)
    q = 0.5 * rho_air * speed_sq
    a_f, a_l, length = params.frontal_area_m2, params.lateral_area_m2, params.length_oa_m
    areas = (a_f, a_l, a_l * length)
    load = (q * c_x * a_f, q * c_y * a_l, q * c_n * a_l * length)
    if not with_gradient:
        return load
    half = 0.5 * rho_air
    gradient = tuple((rho_air * u_air_mps * area * c + half * -v_air_mps * area * dc,
                      rho_air * v_air_mps * area * c + half * u_air_mps * area * dc)
                     for area, c, dc in zip(areas, (c_x, c_y, c_n), (dc_x, dc_y, dc_n)))
    return load, gradient


def _coefficients_float(gamma: float, params: WindageParams, with_slopes: bool):
    """C_X, C_Y, C_N of :func:`wind_coefficients` at one angle in [-pi, pi], and their slopes d/d gamma
    (zeros unless ``with_slopes``). With g = |gamma|, k = (delta/2)(1 - CD_l/CD_t):
        den' = -2 k sin(4 g),  c_x' = CD_l_AF (sin g den + cos g den') / den^2,
        c_y_port' = CD_t (cos g den - sin g den') / den^2,
        c_n_port' = -0.18 c_y_port + (s_L/L_oa - 0.18 (g - pi/2)) c_y_port',
    and d/d gamma = sign(gamma) d/dg for the even C_X, -d/dg for C_Y = -sign(gamma) c_y_port (odd), same for C_N."""
    cd_t, cd_l_af_bow, cd_l_af_stern, delta = BLENDERMANN_COEFFICIENTS[params.vessel_type]
    g = abs(gamma)
    cd_l_af = cd_l_af_bow if g <= math.pi / 2.0 else cd_l_af_stern
    cd_l = cd_l_af * params.frontal_area_m2 / params.lateral_area_m2
    k = 0.5 * delta * (1.0 - cd_l / cd_t)
    sin_g, cos_g = math.sin(g), math.cos(g)
    s2 = math.sin(2.0 * g)
    den = 1.0 - k * s2 * s2
    c_x = -cd_l_af * cos_g / den
    c_y_port = cd_t * sin_g / den
    arm = params.lateral_centre_x_m / params.length_oa_m - 0.18 * (g - math.pi / 2.0)
    c_n_port = arm * c_y_port
    side = 1.0 if gamma < 0.0 else -1.0
    if not with_slopes:
        return c_x, side * c_y_port, side * c_n_port, 0.0, 0.0, 0.0
    d_den = -2.0 * k * math.sin(4.0 * g)
    d_c_x = cd_l_af * (sin_g * den + cos_g * d_den) / (den * den)
    d_c_y_port = cd_t * (cos_g * den - sin_g * d_den) / (den * den)
    d_c_n_port = -0.18 * c_y_port + arm * d_c_y_port
    sign = 1.0 if gamma > 0.0 else (-1.0 if gamma < 0.0 else 0.0)
    return c_x, side * c_y_port, side * c_n_port, sign * d_c_x, -d_c_y_port, -d_c_n_port


def wind_coefficient_slopes(angle_rad: float, params: WindageParams) -> tuple[float, float, float]:
    """d(C_X, C_Y, C_N) / d gamma of :func:`wind_coefficients` at one apparent wind angle (rad)."""
    return _coefficients_float(float(wrap_pi(angle_rad)), params, True)[3:]
