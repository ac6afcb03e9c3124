"""The per-node non-linear part of ``vibration_motion`` and the calibration of its increments, compiled with numba.

Imported only when a vibration record is made or corrected (as ``navigation.loop``: numba's import, and
without a cache a compile of ~3 s CPU, paid once per install; benchmarks/bench_navigation.py --paper).
Written with numpy, the remainders form a dozen (2n + 1, 3) temporaries per record; here each Simpson
node is formed once, in registers. No fastmath: the sums are those of the module doc's formulas, so
the results agree with them to rounding (tests/test_vibration.py evaluates them independently).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _rotation_coefficients(angle):  # pragma: no cover - compiled
    """sin(t)/t, (1 - cos t)/t^2, (t - sin t)/t^3 (vibration._coefficients, for one angle)."""
    a2 = angle * angle
    if angle < 1e-2:
        return (1.0 - a2 / 6.0 + a2 * a2 / 120.0, 0.5 - a2 / 24.0 + a2 * a2 / 720.0,
                1.0 / 6.0 - a2 / 120.0 + a2 * a2 / 5040.0)
    s, c = math.sin(angle), math.cos(angle)
    return s / angle, (1.0 - c) / angle**2, (angle - s) / angle**3


@njit(cache=True, inline="always")
def _node(j, acceleration, velocity, theta, theta_dot, c_n_rest, gravity, w_ie_n, w_ie_rest, out):  # pragma: no cover
    """Node ``j`` of the fine grid (index taken modulo the period): ``out`` = (Coriolis in R, f_extra,
    w_extra, f_B * f_B), 12 values (vibration module doc for the formulas)."""
    j = j % acceleration.shape[1]
    vx, vy, vz = velocity[0, j], velocity[1, j], velocity[2, j]
    # 2 w_ie^N x v_N and the specific force a_N - g_N + Coriolis, both resolved in R.
    kx = 2.0 * (w_ie_n[1] * vz - w_ie_n[2] * vy)
    ky = 2.0 * (w_ie_n[2] * vx - w_ie_n[0] * vz)
    kz = 2.0 * (w_ie_n[0] * vy - w_ie_n[1] * vx)
    ax, ay, az = acceleration[0, j] + kx, acceleration[1, j] + ky, acceleration[2, j] - gravity + kz
    fx = c_n_rest[0, 0] * ax + c_n_rest[0, 1] * ay + c_n_rest[0, 2] * az
    fy = c_n_rest[1, 0] * ax + c_n_rest[1, 1] * ay + c_n_rest[1, 2] * az
    fz = c_n_rest[2, 0] * ax + c_n_rest[2, 1] * ay + c_n_rest[2, 2] * az
    out[0] = c_n_rest[0, 0] * kx + c_n_rest[0, 1] * ky + c_n_rest[0, 2] * kz
    out[1] = c_n_rest[1, 0] * kx + c_n_rest[1, 1] * ky + c_n_rest[1, 2] * kz
    out[2] = c_n_rest[2, 0] * kx + c_n_rest[2, 1] * ky + c_n_rest[2, 2] * kz

    tx, ty, tz = theta[0, j], theta[1, j], theta[2, j]
    s1, s2, s3 = _rotation_coefficients(math.sqrt(tx * tx + ty * ty + tz * tz))
    # (exp(-[theta x]) - I) f = -s1 theta x f + s2 theta x (theta x f)
    cx, cy, cz = ty * fz - tz * fy, tz * fx - tx * fz, tx * fy - ty * fx
    ex, ey, ez = -s1 * cx + s2 * (ty * cz - tz * cy), -s1 * cy + s2 * (tz * cx - tx * cz), -s1 * cz + s2 * (tx * cy - ty * cx)
    out[3], out[4], out[5] = ex, ey, ez
    # J_r(theta) theta' - theta' = -s2 theta x theta' + s3 theta x (theta x theta'), plus the earth rate turned.
    dx, dy, dz = theta_dot[0, j], theta_dot[1, j], theta_dot[2, j]
    cx, cy, cz = ty * dz - tz * dy, tz * dx - tx * dz, tx * dy - ty * dx
    rx, ry, rz = -s2 * cx + s3 * (ty * cz - tz * cy), -s2 * cy + s3 * (tz * cx - tx * cz), -s2 * cz + s3 * (tx * cy - ty * cx)
    wx, wy, wz = w_ie_rest[0], w_ie_rest[1], w_ie_rest[2]
    cx, cy, cz = ty * wz - tz * wy, tz * wx - tx * wz, tx * wy - ty * wx
    out[6] = rx + (-s1 * cx + s2 * (ty * cz - tz * cy))
    out[7] = ry + (-s1 * cy + s2 * (tz * cx - tx * cz))
    out[8] = rz + (-s1 * cz + s2 * (tx * cy - ty * cx))
    bx, by, bz = fx + ex, fy + ey, fz + ez
    out[9], out[10], out[11] = bx * bx, by * by, bz * bz


@njit(cache=True)
def simpson_remainders(acceleration, velocity, theta, theta_dot, c_n_rest, gravity, w_ie_n, w_ie_rest, dt):  # pragma: no cover
    """Simpson integrals over each sample interval (nodes 2k, 2k + 1, 2k + 2 of the fine grid) of the
    Coriolis specific force, the rotation remainders of specific force and rate, and ``f_B * f_B``:
    ``(n, 12)``, columns in that order, three each. The series are ``(3, 2n)`` fine-grid values, one
    period (the node 2n is node 0)."""
    n = acceleration.shape[1] // 2
    out = np.empty((n, 12))
    start, middle, end = np.empty(12), np.empty(12), np.empty(12)
    _node(0, acceleration, velocity, theta, theta_dot, c_n_rest, gravity, w_ie_n, w_ie_rest, start)
    weight = dt / 6.0
    for k in range(n):
        _node(2 * k + 1, acceleration, velocity, theta, theta_dot, c_n_rest, gravity, w_ie_n, w_ie_rest, middle)
        _node(2 * k + 2, acceleration, velocity, theta, theta_dot, c_n_rest, gravity, w_ie_n, w_ie_rest, end)
        for i in range(12):
            out[k, i] = (start[i] + 4.0 * middle[i] + end[i]) * weight
        start, end = end, start
    return out


@njit(cache=True)
def calibrated_increments(dtheta_raw, dv_raw, dt, acc_bias, acc_inverse, k2, iterations,
                          gyro_bias, g_sensitivity, gyro_inverse):  # pragma: no cover - compiled
    """``(dtheta, dv)`` (n, 3) each: ``ImuModel.apply`` to the interval-mean rates of raw increments, times
    ``dt``, row by row: ``f = (I + K_a)^-1 (f_meas - b_a - K2 f f)`` by ``iterations`` fixed-point steps
    from ``K2 f f = 0`` (a zero ``k2``: none), ``w = (I + K_g)^-1 (w_meas - b_g - G f)``; the inverses
    are passed in (those ``apply`` forms)."""
    n = dv_raw.shape[0]
    dtheta = np.empty((n, 3))
    dv = np.empty((n, 3))
    base, f, rest = np.empty(3), np.empty(3), np.empty(3)
    for k in range(n):
        for i in range(3):
            base[i] = dv_raw[k, i] / dt - acc_bias[i]
        for i in range(3):
            f[i] = acc_inverse[i, 0] * base[0] + acc_inverse[i, 1] * base[1] + acc_inverse[i, 2] * base[2]
        for _ in range(iterations):
            for i in range(3):
                rest[i] = base[i] - k2[i] * f[i] * f[i]
            for i in range(3):
                f[i] = acc_inverse[i, 0] * rest[0] + acc_inverse[i, 1] * rest[1] + acc_inverse[i, 2] * rest[2]
        for i in range(3):
            rest[i] = (dtheta_raw[k, i] / dt - gyro_bias[i]
                       - (g_sensitivity[i, 0] * f[0] + g_sensitivity[i, 1] * f[1] + g_sensitivity[i, 2] * f[2]))
        for i in range(3):
            dtheta[k, i] = (gyro_inverse[i, 0] * rest[0] + gyro_inverse[i, 1] * rest[1] + gyro_inverse[i, 2] * rest[2]) * dt
            dv[k, i] = f[i] * dt
    return dtheta, dv
