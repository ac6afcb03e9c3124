"""WGS-84 constants and normal gravity typed in for the tests from the published standard (NIMA
TR8350.2, 3rd ed.: Table 3.1 defining parameters, Table 3.4 equatorial and polar gravity, Eq. 4-1
Somigliana's formula, Eq. 4-3 the height correction), not taken from the code under test."""

import numpy as np

OMEGA_IE = 7.292115e-5  # rad/s
A = 6378137.0  # m
F = 1 / 298.257223563
E2 = 6.69437999014e-3  # first eccentricity squared (Table 3.3)
GAMMA_EQUATOR, GAMMA_POLE = 9.7803253359, 9.8321849378  # m/s^2
K = 0.00193185265241  # Somigliana's constant (Table 3.4)
M = 0.00344978650684  # omega^2 a^2 b / GM (Table 3.4)


def normal_gravity(lat, height=0.0):
    """Normal gravity (m/s^2) at geodetic latitude `lat` (rad) and ellipsoidal height (m)."""
    s2 = np.sin(lat) ** 2
    gamma0 = GAMMA_EQUATOR * (1 + K * s2) / np.sqrt(1 - E2 * s2)
    return gamma0 * (1 - 2 / A * (1 + F + M - 2 * F * s2) * height + 3 * height ** 2 / A ** 2)
