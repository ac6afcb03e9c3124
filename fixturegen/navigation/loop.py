"""The per-sample strapdown update of ``navigation.navigate``, compiled with numba.

Imported only when something navigates (numba's import and, without a cache, the compile cost about a
second); the machine code is cached next to this file (or in numba's user cache when that is not
writable), so later runs load it. The equations are those of docs/navigation.md; ``integrate.py_func``
is the same loop in plain Python (tests compare the two). No fastmath: the compiled loop rounds exactly
as the interpreted one, operation by operation.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fixturegen import earth

_normal_gravity = njit(cache=True)(earth.normal_gravity)
_radii_of_curvature = njit(cache=True)(earth.radii_of_curvature)


@njit(cache=True)
def integrate(body_steps, dv_body, dv, start, state, dt, hold_height, anomaly):  # pragma: no cover - compiled
    """States ``(n + 1, 10)``: ``dlat, dlon, dh, v_N, v_E, v_D, q0..q3`` at the start and after each step.

    ``body_steps`` ``(n, 4)``: ``q(phi_k) - 1``; ``dv_body`` ``(n, 3)``: the rotation- and
    sculling-corrected velocity increments; ``dv`` ``(n, 3)``: the raw ones; ``start`` = (lat0, h0);
    ``state`` the initial row; ``anomaly`` added to normal gravity.
    """
    n = body_steps.shape[0]
    states = np.empty((n + 1, 10))
    states[0, :] = state
    lat0, h0 = start[0], start[1]
    dlat, dlon, dh = state[0], state[1], state[2]
    vn, ve, vd = state[3], state[4], state[5]
    q0, q1, q2, q3 = state[6], state[7], state[8], state[9]
    omega = earth.OMEGA_IE
    half_dt = 0.5 * dt
    for k in range(n):
        a0, a1, a2, a3 = body_steps[k, 0], body_steps[k, 1], body_steps[k, 2], body_steps[k, 3]
        ux, uy, uz = dv_body[k, 0], dv_body[k, 1], dv_body[k, 2]
        rx, ry, rz = dv[k, 0], dv[k, 1], dv[k, 2]
        # Earth model at the start of the interval.
        lat, h = lat0 + dlat, h0 + dh
        sl, cl = math.sin(lat), math.cos(lat)
        r_n, r_e = _radii_of_curvature(lat)
        rn_h, re_h = r_n + h, r_e + h
        g = _normal_gravity(lat, h) + anomaly
        w_ie_n, w_ie_d = omega * cl, -omega * sl
        w_en_n, w_en_e, w_en_d = ve / re_h, -vn / rn_h, -ve * sl / (cl * re_h)

        # C_B^N of the current quaternion.
        c00 = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
        c01 = 2.0 * (q1 * q2 - q0 * q3)
        c02 = 2.0 * (q1 * q3 + q0 * q2)
        c10 = 2.0 * (q1 * q2 + q0 * q3)
        c11 = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
        c12 = 2.0 * (q2 * q3 - q0 * q1)
        c20 = 2.0 * (q1 * q3 - q0 * q2)
        c21 = 2.0 * (q2 * q3 + q0 * q1)
        c22 = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3

        # Nav-frame rotation over the interval.
        zn, ze, zd = (w_ie_n + w_en_n) * dt, w_en_e * dt, (w_ie_d + w_en_d) * dt

        # Specific-force increment in N: body rotation and sculling are in dv_body; the nav-frame
        # rotation term uses the raw increment, so that at rest the two rotation terms cancel exactly.
        sn = c00 * rx + c01 * ry + c02 * rz
        se = c10 * rx + c11 * ry + c12 * rz
        sd = c20 * rx + c21 * ry + c22 * rz
        fn = c00 * ux + c01 * uy + c02 * uz - 0.5 * (ze * sd - zd * se)
        fe = c10 * ux + c11 * uy + c12 * uz - 0.5 * (zd * sn - zn * sd)
        fd = c20 * ux + c21 * uy + c22 * uz - 0.5 * (zn * se - ze * sn)

        # Coriolis and gravity.
        kn, ke, kd = 2.0 * w_ie_n + w_en_n, w_en_e, 2.0 * w_ie_d + w_en_d
        vn_next = vn + fn - (ke * vd - kd * ve) * dt
        ve_next = ve + fe - (kd * vn - kn * vd) * dt
        vd_next = 0.0 if hold_height else vd + fd + (g - (kn * ve - ke * vn)) * dt

        # Attitude q' = (1 + B) q (1 + A) with the body step 1 + A (A = [a0, a1, a2, a3], small) and the
        # conjugate nav-frame step 1 + B. Summing the small increment qA + Bq + BqA before adding it to q
        # keeps a stationary attitude exactly stationary: forming the full products would round the same
        # way every step and tilt the solution by ~5e-17 rad per step.
        z2 = zn * zn + ze * ze + zd * zd
        # |zeta| < 1e-3 rad per step for any vehicle: these series of cos(|z|/2) - 1 and sin(|z|/2)/|z|
        # are exact to double precision there and avoid a sqrt and two trig calls.
        b0 = -z2 / 8.0 + z2 * z2 / 384.0
        bs = -(0.5 - z2 / 48.0 + z2 * z2 / 3840.0)
        b1, b2, b3 = bs * zn, bs * ze, bs * zd
        e0 = q0 * a0 - q1 * a1 - q2 * a2 - q3 * a3  # q A
        e1 = q0 * a1 + q1 * a0 + q2 * a3 - q3 * a2
        e2 = q0 * a2 - q1 * a3 + q2 * a0 + q3 * a1
        e3 = q0 * a3 + q1 * a2 - q2 * a1 + q3 * a0
        p0, p1, p2, p3 = q0 + e0, q1 + e1, q2 + e2, q3 + e3  # q (1 + A), only to be multiplied by B
        d0 = e0 + b0 * p0 - b1 * p1 - b2 * p2 - b3 * p3
        d1 = e1 + b0 * p1 + b1 * p0 + b2 * p3 - b3 * p2
        d2 = e2 + b0 * p2 - b1 * p3 + b2 * p0 + b3 * p1
        d3 = e3 + b0 * p3 + b1 * p2 - b2 * p1 + b3 * p0
        q0, q1, q2, q3 = q0 + d0, q1 + d1, q2 + d2, q3 + d3
        # Renormalise only when the norm has really drifted: rescaling by a rounded 1 +- 1e-16 every
        # step would itself be a systematic error (a scale error of q changes no angle anyway).
        norm2 = q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3
        if abs(norm2 - 1.0) > 1e-13:
            norm = math.sqrt(norm2)
            q0, q1, q2, q3 = q0 / norm, q1 / norm, q2 / norm, q3 / norm

        # Position: trapezoid of the old and new velocity.
        dlat += half_dt * (vn + vn_next) / rn_h
        dlon += half_dt * (ve + ve_next) / (re_h * cl)
        if not hold_height:
            dh -= half_dt * (vd + vd_next)
        vn, ve, vd = vn_next, ve_next, vd_next
        row = states[k + 1]
        row[0], row[1], row[2], row[3], row[4] = dlat, dlon, dh, vn, ve
        row[5], row[6], row[7], row[8], row[9] = vd, q0, q1, q2, q3
    return states


@njit(cache=True)
def body_increments(dtheta, dv, coning, sculling):  # pragma: no cover - compiled
    """``(body_steps (n, 4), dv_body (n, 3))`` for ``integrate`` from angle and velocity increments ``(n, 3)``.

    ``phi_k = dtheta_k + (1/12) dtheta_{k-1} x dtheta_k`` with ``coning`` (else ``dtheta_k``) and its
    quaternion step ``q(phi_k) - [1, 0, 0, 0]``, the scalar ``cos(|phi|/2) - 1`` formed as
    ``-2 sin^2(|phi|/4)`` so that it keeps its relative precision; ``dv_k + 1/2 dtheta_k x dv_k`` plus,
    with ``sculling``, ``(1/12)(dtheta_{k-1} x dv_k + dv_{k-1} x dtheta_k)``; ``dtheta_{-1} = dv_{-1} = 0``.
    One pass: the same formulas as attitude.coning_corrected_rotation_vectors,
    attitude.sculling_corrected_velocity_increments and attitude.quaternion_from_rotation_vector.
    """
    n = dtheta.shape[0]
    steps = np.empty((n, 4))
    corrected = np.empty((n, 3))
    px, py, pz = 0.0, 0.0, 0.0  # the previous increments
    ux, uy, uz = 0.0, 0.0, 0.0
    for k in range(n):
        tx, ty, tz = dtheta[k, 0], dtheta[k, 1], dtheta[k, 2]
        vx, vy, vz = dv[k, 0], dv[k, 1], dv[k, 2]
        fx = vx + 0.5 * (ty * vz - tz * vy)
        fy = vy + 0.5 * (tz * vx - tx * vz)
        fz = vz + 0.5 * (tx * vy - ty * vx)
        if sculling:
            fx += ((py * vz - pz * vy) + (uy * tz - uz * ty)) / 12.0
            fy += ((pz * vx - px * vz) + (uz * tx - ux * tz)) / 12.0
            fz += ((px * vy - py * vx) + (ux * ty - uy * tx)) / 12.0
        corrected[k, 0], corrected[k, 1], corrected[k, 2] = fx, fy, fz
        ax, ay, az = tx, ty, tz
        if coning:
            ax += (py * tz - pz * ty) / 12.0
            ay += (pz * tx - px * tz) / 12.0
            az += (px * ty - py * tx) / 12.0
        angle = math.sqrt(ax * ax + ay * ay + az * az)
        quarter = math.sin(0.25 * angle)
        scale = 0.5 if angle == 0.0 else math.sin(0.5 * angle) / angle
        steps[k, 0], steps[k, 1], steps[k, 2], steps[k, 3] = -2.0 * quarter * quarter, scale * ax, scale * ay, scale * az
        px, py, pz, ux, uy, uz = tx, ty, tz, vx, vy, vz
    return steps, corrected
