"""What an ideal IMU at rest on the earth senses: earth rate and specific force in its body frame.

Eq. (4) of the paper with a known ``C_N^B``: ``w_ie^B = C_N^B w_ie^N`` and ``f^B = -C_N^B g_N``, with
``g_N = [0, 0, g]`` (down positive, docs/conventions.md). ``g`` is a measured site value when given,
else WGS-84 normal gravity (Somigliana) at the latitude and height.
"""

from __future__ import annotations

import numpy as np

from fixturegen import earth


def local_gravity(lat_rad: float, height_m: float = 0.0, gravity: float | None = None) -> float:
    """Gravity magnitude (m/s^2): the measured ``gravity`` if given, else normal gravity at (lat, h)."""
    if gravity is not None:
        return float(gravity)
    return float(earth.normal_gravity(lat_rad, height_m))


def static_body_references(c_n_b: np.ndarray, lat_rad: float, height_m: float = 0.0,
                           gravity: float | None = None) -> tuple:
    """Ideal gyro (rad/s) and accelerometer (m/s^2) outputs of a body at rest with attitude ``C_N^B``.

    ``c_n_b`` may be stacked, shape ``(..., 3, 3)``. Returns ``(omega_ib_b, f_b)``, each ``(..., 3)``.
    """
    c_n_b = np.asarray(c_n_b, dtype=float)
    g_n = np.array([0.0, 0.0, local_gravity(lat_rad, height_m, gravity)])
    omega_ie_n = earth.earth_rate_ned(lat_rad)
    return c_n_b @ omega_ie_n, -(c_n_b @ g_n)
