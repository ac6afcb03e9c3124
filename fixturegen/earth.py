"""WGS-84 earth model: earth rate, normal gravity (Somigliana) and radii of curvature.

Frames and signs follow docs/conventions.md: N is North-East-Down, gravity is +g along Down,
earth rate in N is Omega * [cos(lat), 0, -sin(lat)].
"""

from __future__ import annotations

import math

import numpy as np

#: WGS-84 earth rotation rate, rad/s.
OMEGA_IE = 7.292115e-5
#: WGS-84 semi-major axis, m.
A_WGS84 = 6378137.0
#: WGS-84 flattening.
F_WGS84 = 1.0 / 298.257223563
#: WGS-84 first eccentricity squared.
E2_WGS84 = F_WGS84 * (2.0 - F_WGS84)
#: WGS-84 normal gravity at the equator and at the poles, m/s^2.
GAMMA_E = 9.7803253359
GAMMA_P = 9.8321849378
#: Somigliana's constant k = (b * gamma_p) / (a * gamma_e) - 1.
K_SOMIGLIANA = 0.00193185265241
#: m = omega^2 a^2 b / GM, for the free-air height correction.
M_WGS84 = 0.00344978650684


def normal_gravity(lat_rad: float | np.ndarray, height_m: float | np.ndarray = 0.0) -> float | np.ndarray:
    """WGS-84 normal gravity magnitude at geodetic latitude and ellipsoidal height (m/s^2).

    Somigliana's closed formula on the ellipsoid, with the second-order free-air correction of
    NIMA TR8350.2 (Eq. 4-3) for heights of a few km.
    """
    s2 = np.sin(lat_rad) ** 2
    gamma0 = GAMMA_E * (1.0 + K_SOMIGLIANA * s2) / np.sqrt(1.0 - E2_WGS84 * s2)
    h = height_m
    correction = 1.0 - 2.0 / A_WGS84 * (1.0 + F_WGS84 + M_WGS84 - 2.0 * F_WGS84 * s2) * h + 3.0 / A_WGS84**2 * h**2
    return gamma0 * correction


def earth_rate_ned(lat_rad: float) -> np.ndarray:
    """Earth rate resolved in NED, rad/s."""
    return OMEGA_IE * np.array([math.cos(lat_rad), 0.0, -math.sin(lat_rad)])


def radii_of_curvature(lat_rad: float | np.ndarray) -> tuple:
    """Meridian (north-south) radius R_N and transverse (prime vertical) radius R_E, m."""
    s2 = np.sin(lat_rad) ** 2
    w = np.sqrt(1.0 - E2_WGS84 * s2)
    r_e = A_WGS84 / w
    r_n = A_WGS84 * (1.0 - E2_WGS84) / w**3
    return r_n, r_e
