"""Offline strapdown navigation in North-East-Down (NED) from gyro and accelerometer records.

State: geodetic latitude and longitude (rad), ellipsoidal height (m), velocity ``[v_N, v_E, v_D]``
(m/s) and the body-to-nav attitude quaternion ``q`` with ``dcm_from_quaternion(q) = C_B^N = (C_N^B)^T``
(scalar-first Hamilton quaternion, see ``fixturegen.attitude``). Everything inside is SI.

Mechanisation per sample interval ``k -> k+1`` of length ``dt`` (docs/navigation.md has the equations):

- attitude: ``q_{k+1} = q(zeta)^* ⊗ q_k ⊗ q(phi_k)``; ``phi_k`` is the body rotation vector with Savage's
  two-sample coning correction, ``zeta = (w_ie^N + w_en^N) dt`` the nav-frame rotation (earth rate and
  transport rate from the radii of curvature);
- velocity: ``dv_N = C_B^N (dv + 1/2 dtheta x dv + sculling) - 1/2 zeta x (C_B^N dv)
  + [g_N - (2 w_ie^N + w_en^N) x v] dt`` with WGS-84 normal gravity (``earth.normal_gravity``) and the
  Coriolis term; the sculling term is Savage's two-sample one and can be switched off (``sculling=False``
  gives a sculling-free update that keeps only the rotation term);
- position: trapezoidal integration of ``lat' = v_N/(R_N + h)``, ``lon' = v_E/((R_E + h) cos lat)``,
  ``h' = -v_D``.

Gravity, earth rate, transport rate and Coriolis are taken at the start of each interval (first order in
``dt``; their variation over one interval is negligible at 100-400 Hz).

The vertical channel of a free inertial navigator is unstable: a height error ``dh`` reduces gravity by
``2 g dh / R`` and the error grows like ``exp(t / tau)`` with ``tau = sqrt(R / (2 g))``, about 570 s.
``hold_height=True`` (the default, meant for static tests on a turntable) holds the height at its
initial value and the down velocity at zero; ``hold_height=False`` integrates the free vertical channel.

The coning and sculling corrections (the formulas of ``fixturegen.attitude``) and the per-sample update,
which depends on the previous state, are the numba-compiled loops of ``fixturegen.navigation.loop``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fixturegen import earth
from fixturegen.attitude import (
    check_rotation_matrix,
    dcm_from_quaternion,
    euler_from_dcm,
    quaternion_from_dcm,
)


@dataclass(frozen=True)
class InitialState:
    """Navigation state at the first sample.

    ``lat``, ``lon`` geodetic (rad); ``height`` ellipsoidal (m); ``v_ned`` (m/s, default at rest);
    ``attitude`` either ``C_N^B`` (3x3, nav to body) or the body-to-nav quaternion (4,).
    """

    lat: float
    lon: float
    height: float
    attitude: np.ndarray
    v_ned: tuple = (0.0, 0.0, 0.0)

    def quaternion(self) -> np.ndarray:
        """Body-to-nav unit quaternion of ``attitude``."""
        attitude = np.asarray(self.attitude, dtype=float)
        if attitude.shape == (3, 3):
            return quaternion_from_dcm(check_rotation_matrix(attitude, 1e-6).T)
        if attitude.shape == (4,):
            norm = np.linalg.norm(attitude)
            if abs(norm - 1.0) > 1e-6:
                raise ValueError(f"attitude quaternion must have unit norm, got {norm}")
            return attitude / norm
        raise ValueError(f"attitude must be C_N^B (3x3) or a quaternion (4,), got shape {attitude.shape}")


@dataclass(frozen=True)
class NavigationResult:
    """Navigation solution at the initial state and after every sample (``n + 1`` epochs).

    ``time`` (s, from 0); ``start`` = (lat, lon, height) of the initial state (rad, rad, m); position as
    offsets from it, ``delta_lat``, ``delta_lon`` (rad) and ``delta_height`` (m), kept separately because
    sub-nanometre changes do not survive being added to an absolute latitude; ``v_ned`` (m/s,
    ``(n+1, 3)``); ``quaternion`` body-to-nav (``(n+1, 4)``).
    """

    time: np.ndarray
    start: tuple
    delta_lat: np.ndarray
    delta_lon: np.ndarray
    delta_height: np.ndarray
    v_ned: np.ndarray
    quaternion: np.ndarray

    @property
    def lat(self) -> np.ndarray:
        """Geodetic latitude (rad)."""
        return self.start[0] + self.delta_lat

    @property
    def lon(self) -> np.ndarray:
        """Longitude (rad)."""
        return self.start[1] + self.delta_lon

    @property
    def height(self) -> np.ndarray:
        """Ellipsoidal height (m)."""
        return self.start[2] + self.delta_height

    def position_error_ned(self) -> np.ndarray:
        """Displacement from the start in metres north, east, down (``(n+1, 3)``).

        For a record taken at rest this is the position error. Local-level (tangent plane) scaling with
        the radii of curvature at the start; its relative error is of the order of displacement / R.
        """
        lat0, _, h0 = self.start
        r_n, r_e = earth.radii_of_curvature(lat0)
        north = self.delta_lat * (r_n + h0)
        east = self.delta_lon * (r_e + h0) * np.cos(lat0)
        return np.column_stack([north, east, -self.delta_height])

    def horizontal_position_error(self) -> np.ndarray:
        """Horizontal distance from the start (m), ``(n+1,)``."""
        return np.hypot(*self.position_error_ned()[:, :2].T)

    def c_b_n(self) -> np.ndarray:
        """Body-to-nav DCMs ``C_B^N``, ``(n+1, 3, 3)``."""
        return dcm_from_quaternion(self.quaternion)

    def euler(self) -> tuple:
        """Roll, pitch, heading (rad) at every epoch."""
        return euler_from_dcm(np.swapaxes(self.c_b_n(), -1, -2))


def navigate(initial: InitialState, gyro: np.ndarray, accel: np.ndarray, dt: float, *,
             increments: bool = False, hold_height: bool = True, coning: bool = True,
             sculling: bool = True, gravity: float | None = None) -> NavigationResult:
    """Strapdown navigation of an IMU record sampled at a fixed interval ``dt`` (s).

    ``gyro`` and ``accel`` are ``(n, 3)`` in body axes: angular rate (rad/s) and specific force (m/s^2),
    each sample the mean over its interval; with ``increments=True`` they are angle increments (rad) and
    velocity increments (m/s) over each interval instead.

    ``coning`` applies the two-sample coning correction, ``sculling`` the two-sample sculling
    correction. ``hold_height`` (default True) holds height and down velocity fixed because the free
    vertical channel is unstable (module docstring). ``gravity`` is a measured local gravity magnitude
    at the start (m/s^2): the difference to normal gravity there is kept as a constant anomaly, so
    gravity still varies with position as the normal field does. ``None`` uses normal gravity alone.
    """
    dtheta, dv = _increments(gyro, accel, dt, increments)

    lat0, lon0, h0 = float(initial.lat), float(initial.lon), float(initial.height)
    # Position is integrated as offsets from the start: a displacement of a few nm per step would
    # otherwise be lost against the ulp of lat itself (1e-16 rad ~ 0.7 nm).
    dlat = dlon = dh = 0.0
    vn, ve, vd = (float(x) for x in initial.v_ned)
    if hold_height:
        vd = 0.0
    q0, q1, q2, q3 = (float(x) for x in initial.quaternion())
    anomaly = 0.0 if gravity is None else float(gravity) - float(earth.normal_gravity(lat0, h0))

    from fixturegen.navigation import loop  # numba: imported only when something navigates

    dtheta, dv = np.ascontiguousarray(dtheta), np.ascontiguousarray(dv)
    body_steps, dv_body = loop.body_increments(dtheta, dv, bool(coning), bool(sculling))
    table = loop.integrate(body_steps, dv_body, dv, np.array([lat0, h0]),
                           np.array([dlat, dlon, dh, vn, ve, vd, q0, q1, q2, q3]), float(dt), bool(hold_height), anomaly)
    return NavigationResult(
        time=np.arange(len(table)) * dt, start=(lat0, lon0, h0),
        delta_lat=table[:, 0], delta_lon=table[:, 1], delta_height=table[:, 2],
        v_ned=table[:, 3:6], quaternion=table[:, 6:10],
    )


def _increments(gyro, accel, dt, increments: bool) -> tuple:
    """Angle and velocity increments (rad, m/s) from rate or increment records, with shape checks."""
    if not dt > 0.0:
        raise ValueError(f"sample interval dt must be positive, got {dt}")
    gyro = np.asarray(gyro, dtype=float)
    accel = np.asarray(accel, dtype=float)
    if gyro.ndim != 2 or gyro.shape[1] != 3 or accel.shape != gyro.shape:
        raise ValueError(f"gyro and accel must both be (n, 3), got {gyro.shape} and {accel.shape}")
    if not (np.all(np.isfinite(gyro)) and np.all(np.isfinite(accel))):
        raise ValueError("gyro and accel records must be finite")
    if increments:
        return gyro, accel
    return gyro * dt, accel * dt
