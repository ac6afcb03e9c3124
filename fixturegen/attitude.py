"""Attitude representations: passive elementary rotations, Euler angles, quaternions, rotation vectors.

Conventions (docs/conventions.md):

- ``C_a^b`` maps vectors resolved in ``a`` to ``b``: ``v_b = C_a^b v_a``.
- Elementary rotations are passive (frame rotations): ``rot_z(q)`` is ``C_a^b`` for a frame ``b`` obtained
  by turning ``a`` by ``q`` about its z axis.
- Euler angles (rad): roll ``phi``, pitch ``theta``, heading ``psi``, applied to the frame in the order
  heading, pitch, roll, so ``C_N^B = rot_x(phi) rot_y(theta) rot_z(psi)``.
- Quaternions are scalar-first Hamilton quaternions ``q = [q0, q1, q2, q3]``. The attitude quaternion is
  body-to-nav: ``dcm_from_quaternion(q)`` is ``C_B^N``, and ``q_a ⊗ q_b`` composes like
  ``C_a C_b``. The quaternion of a rotation vector ``phi`` (frame ``b`` is ``a`` turned by ``|phi|`` about
  ``phi``) gives ``C_b^a = exp([phi x])``.

All functions accept stacked inputs (leading axes) where that is cheap.
"""

from __future__ import annotations

import numpy as np



def elementary_from(axis: str, c, s, make):
    """The passive rotation about `axis` with cosine `c` and sine `s`, built by `make(rows)`: sympy,
    numpy or integer matrices from one table (docs/conventions.md)."""
    if axis == "x":
        return make([[1, 0, 0], [0, c, s], [0, -s, c]])
    if axis == "y":
        return make([[c, 0, -s], [0, 1, 0], [s, 0, c]])
    if axis == "z":
        return make([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    raise ValueError(f"unknown axis {axis!r}")


def elementary_numeric(axis: str, angle: float) -> np.ndarray:
    """The passive rotation matrix about `axis` by `angle` (rad) in floating point (numpy)."""
    c, s = float(np.cos(angle)), float(np.sin(angle))
    return elementary_from(axis, c, s, lambda rows: np.array(rows, dtype=float))


def rot_x(angle: float) -> np.ndarray:
    """Passive rotation by ``angle`` (rad) about x."""
    return elementary_numeric("x", angle)


def rot_y(angle: float) -> np.ndarray:
    """Passive rotation by ``angle`` (rad) about y."""
    return elementary_numeric("y", angle)


def rot_z(angle: float) -> np.ndarray:
    """Passive rotation by ``angle`` (rad) about z."""
    return elementary_numeric("z", angle)


def dcm_from_euler(roll: float, pitch: float, heading: float) -> np.ndarray:
    """``C_N^B`` from roll, pitch, heading (rad): ``rot_x(roll) rot_y(pitch) rot_z(heading)``."""
    return rot_x(roll) @ rot_y(pitch) @ rot_z(heading)


def euler_from_dcm(c_n_b: np.ndarray) -> tuple:
    """Roll, pitch, heading (rad) of ``C_N^B`` (shape ``(..., 3, 3)``); heading in ``(-pi, pi]``.

    Singular at pitch = +-90 deg, where roll and heading are not separable (only their difference or
    sum is); use the DCM or quaternion there.
    """
    c = np.asarray(c_n_b, dtype=float)
    pitch = -np.arcsin(np.clip(c[..., 0, 2], -1.0, 1.0))
    roll = np.arctan2(c[..., 1, 2], c[..., 2, 2])
    heading = np.arctan2(c[..., 0, 1], c[..., 0, 0])
    return roll, pitch, heading


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[v x]`` of 3-vectors (shape ``(..., 3)``), so that ``skew(a) @ b == cross(a, b)``."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return out


def vee(m: np.ndarray) -> np.ndarray:
    """The vector of the skew-symmetric part of ``m``: ``vee(skew(v)) == v``, and for any matrix
    ``vee(m) = vee((m - m^T) / 2)``."""
    m = np.asarray(m, dtype=float)
    return 0.5 * np.array([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]]).T


def quaternion_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p ⊗ q`` of scalar-first quaternions (shape ``(..., 4)``)."""
    p0, p1, p2, p3 = np.moveaxis(np.asarray(p, dtype=float), -1, 0)
    q0, q1, q2, q3 = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([
        p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
        p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
        p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
        p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0,
    ], axis=-1)


def quaternion_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse, for unit quaternions) of scalar-first quaternions."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quaternion_from_rotation_vector(phi: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[cos(|phi|/2), sin(|phi|/2) phi/|phi|]`` of rotation vectors (rad, ``(..., 3)``).

    Exact for any angle; ``np.sinc`` keeps it smooth at zero.
    """
    phi = np.asarray(phi, dtype=float)
    angle = np.linalg.norm(phi, axis=-1)
    # sin(angle/2)/angle = 0.5 * sinc(angle / (2 pi)) with numpy's normalised sinc.
    scale = 0.5 * np.sinc(angle / (2.0 * np.pi))
    return np.concatenate([np.cos(0.5 * angle)[..., None], scale[..., None] * phi], axis=-1)


def dcm_from_quaternion(q: np.ndarray) -> np.ndarray:
    """``C_B^N`` (shape ``(..., 3, 3)``) of body-to-nav unit quaternions (``(..., 4)``)."""
    q0, q1, q2, q3 = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([
        np.stack([q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)], -1),
        np.stack([2 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2 * (q2 * q3 - q0 * q1)], -1),
        np.stack([2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3], -1),
    ], -2)


def quaternion_from_dcm(c_b_n: np.ndarray) -> np.ndarray:
    """Body-to-nav unit quaternion (scalar >= 0) of a rotation matrix ``C_B^N`` (Shepperd's method)."""
    c = np.asarray(c_b_n, dtype=float)
    trace = np.trace(c)
    # Pick the largest of 4 q0^2, 4 q1^2, ... to divide by, so the result is well conditioned everywhere.
    candidates = np.array([trace, c[0, 0], c[1, 1], c[2, 2]])
    k = int(np.argmax(candidates))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = [0.25 * s, (c[2, 1] - c[1, 2]) / s, (c[0, 2] - c[2, 0]) / s, (c[1, 0] - c[0, 1]) / s]
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + 2.0 * c[0, 0] - trace)
        q = [(c[2, 1] - c[1, 2]) / s, 0.25 * s, (c[0, 1] + c[1, 0]) / s, (c[0, 2] + c[2, 0]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 + 2.0 * c[1, 1] - trace)
        q = [(c[0, 2] - c[2, 0]) / s, (c[0, 1] + c[1, 0]) / s, 0.25 * s, (c[1, 2] + c[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + 2.0 * c[2, 2] - trace)
        q = [(c[1, 0] - c[0, 1]) / s, (c[0, 2] + c[2, 0]) / s, (c[1, 2] + c[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q = q if q[0] >= 0.0 else -q
    return q / np.linalg.norm(q)


def check_rotation_matrix(c: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """Return ``c`` as a float array if it is a proper rotation (``C C^T = I``, ``det = +1``), else raise."""
    c = np.asarray(c, dtype=float)
    if c.shape != (3, 3):
        raise ValueError(f"a rotation matrix must be 3x3, got shape {c.shape}")
    if np.max(np.abs(c @ c.T - np.eye(3))) > tolerance or np.linalg.det(c) < 0.0:
        raise ValueError("matrix is not a proper rotation (C C^T != I or det != +1)")
    return c


def rotation_angle_between(c_a: np.ndarray, c_b: np.ndarray) -> float:
    """Angle (rad) of the rotation ``c_a^T c_b`` that takes one DCM to the other; 0 when equal.

    Uses the skew and symmetric parts together (``atan2``), so it is accurate for tiny angles too.
    """
    r = np.asarray(c_a, dtype=float).T @ np.asarray(c_b, dtype=float)
    sine = np.linalg.norm(vee(r))
    cosine = 0.5 * (np.trace(r) - 1.0)
    return float(np.arctan2(sine, cosine))


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of two ``(n, 3)`` arrays: ``np.cross(a, b)``, written out by component
    because np.cross's general axis handling costs ~5x more on long records."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.column_stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def coning_corrected_rotation_vectors(dtheta: np.ndarray, coning: bool = True) -> np.ndarray:
    """Body rotation vectors (rad, ``(n, 3)``) of successive angle increments ``dtheta`` (rad, ``(n, 3)``).

    With ``coning`` the two-sample (current and previous increment) correction of Savage (Strapdown
    Analytics, 2000, sec. 7.1.1.1; Titterton & Weston sec. 11.2.2 derive the same family):
    ``phi_k = dtheta_k + (1/12) dtheta_{k-1} x dtheta_k``, with ``dtheta_{-1} = 0``. Without it
    ``phi_k = dtheta_k`` (first order: exact only when the rotation axis is fixed over the interval).
    """
    dtheta = np.asarray(dtheta, dtype=float)
    if not coning:
        return dtheta.copy()
    previous = np.vstack([np.zeros((1, 3)), dtheta[:-1]])
    return dtheta + cross_rows(previous, dtheta) / 12.0


def sculling_corrected_velocity_increments(dtheta: np.ndarray, dv: np.ndarray, sculling: bool = True) -> np.ndarray:
    """Body-frame velocity increments (m/s, ``(n, 3)``) referred to the body frame at the interval start.

    ``dv_k + 1/2 dtheta_k x dv_k`` (rotation of the specific force during the interval) plus, with
    ``sculling``, Savage's two-sample term ``(1/12)(dtheta_{k-1} x dv_k + dv_{k-1} x dtheta_k)``.
    Without ``sculling`` only the rotation term is applied (sculling-free).
    """
    dtheta = np.asarray(dtheta, dtype=float)
    dv = np.asarray(dv, dtype=float)
    corrected = dv + 0.5 * cross_rows(dtheta, dv)
    if sculling:
        previous_dtheta = np.vstack([np.zeros((1, 3)), dtheta[:-1]])
        previous_dv = np.vstack([np.zeros((1, 3)), dv[:-1]])
        corrected += (cross_rows(previous_dtheta, dv) + cross_rows(previous_dv, dtheta)) / 12.0
    return corrected
