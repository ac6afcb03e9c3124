"""Stationary alignment of a strapdown IMU from a static record, and the effect of a heading error.

Inputs are records of gyro rates (rad/s) and specific forces (m/s^2) in body axes, taken at rest;
outputs are ``C_N^B`` (docs/conventions.md) and roll, pitch, heading (rad, ``fixturegen.attitude``).

Attitude errors are given as misalignment angles ``e = [e_N, e_E, e_D]`` (rad) about the North, East and
Down axes: the estimate is ``C_N^B_est = C_N^B_true (I - [e x])``, i.e. the true attitude followed by a
small frame rotation ``e`` of the nav frame. For a level body ``e_N`` is the roll error, ``e_E`` the pitch
error, and ``e_D`` is always the heading error.

What a static record can and cannot tell (with constant sensor errors):

- levelling uses the direction of the mean specific force; a horizontal accelerometer bias ``b_N``,
  ``b_E`` (resolved in N) is not separable from tilt and leaves ``e_E = b_N / g``, ``e_N = -b_E / g``;
  only the down component of the accelerometer error is observable (|f| against the known g);
- gyrocompassing uses the direction of the horizontal projection of the mean rate; a gyro bias along
  East is not separable from heading and leaves the heading error
  ``e_D = -eps_E / (Omega cos lat)`` (textbook magnitude ``eps_E / (Omega cos lat)``; the sign says the
  heading estimate is too small for a positive east bias), plus ``tan(lat) b_E / g`` from the east
  accelerometer bias through the levelling; only the north and down components of the gyro error are
  observable (against the known earth rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fixturegen import earth
from fixturegen.attitude import euler_from_dcm, rot_z, vee
from fixturegen.navigation.static_references import local_gravity, static_body_references
from fixturegen.units import DEG

#: rad/s per deg/h.
DEG_PER_HOUR = DEG / 3600.0


@dataclass(frozen=True)
class CoarseAlignment:
    """Attitude from one pair of mean vectors: ``C_N^B`` and roll, pitch, heading (rad)."""

    c_n_b: np.ndarray
    roll: float
    pitch: float
    heading: float


@dataclass(frozen=True)
class FineAlignment:
    """Least-squares alignment over a whole static record, with what it leaves and how well it knows it.

    ``c_n_b``, ``roll``, ``pitch``, ``heading`` (rad): the attitude.
    ``accel_error_down`` (m/s^2): the observable accelerometer error, mean specific force along Down
    plus g (positive: the triad senses less than g).
    ``gyro_error_north``, ``gyro_error_down`` (rad/s): the observable gyro errors, mean rate along North
    and Down minus the earth-rate components.
    ``covariance`` (6x6): of ``[e_N, e_E, e_D, accel_error_down, gyro_error_north, gyro_error_down]``
    from the record's own scatter, assuming white noise (the covariance of the means is the sample
    covariance over ``samples``).
    ``heading_per_east_gyro_bias`` (rad per rad/s): heading error left by an east gyro bias,
    ``-1 / (Omega cos lat)``.
    """

    c_n_b: np.ndarray
    roll: float
    pitch: float
    heading: float
    accel_error_down: float
    gyro_error_north: float
    gyro_error_down: float
    covariance: np.ndarray
    heading_per_east_gyro_bias: float
    samples: int

    @property
    def misalignment_sigma(self) -> np.ndarray:
        """1-sigma misalignment about North, East, Down (rad); the last is the heading sigma."""
        return np.sqrt(np.diag(self.covariance)[:3])

    @property
    def error_sigma(self) -> np.ndarray:
        """1-sigma of ``accel_error_down`` (m/s^2), ``gyro_error_north``, ``gyro_error_down`` (rad/s)."""
        return np.sqrt(np.diag(self.covariance)[3:])

    @property
    def gyro_residual_body(self) -> np.ndarray:
        """Observable gyro error resolved in body axes (rad/s): ``C_N^B [eps_N, 0, eps_D]``."""
        return self.c_n_b @ np.array([self.gyro_error_north, 0.0, self.gyro_error_down])

    @property
    def accel_residual_body(self) -> np.ndarray:
        """Observable accelerometer error resolved in body axes (m/s^2): ``C_N^B [0, 0, b_D]``."""
        return self.c_n_b @ np.array([0.0, 0.0, self.accel_error_down])

    def heading_error_for_east_gyro_bias(self, eps_east: float) -> float:
        """Heading error (rad) that an east gyro bias ``eps_east`` (rad/s) leaves in this alignment."""
        return self.heading_per_east_gyro_bias * eps_east


@dataclass(frozen=True)
class HeadingErrorEffect:
    """What a reference heading error does to the static references of a body at rest.

    ``heading_error`` (rad): reference heading minus true heading. ``gyro_residual`` (rad/s) and
    ``accel_residual`` (m/s^2), body axes: measured (true attitude) minus reference (attitude with the
    wrong heading). ``gyro_residual_ned`` (rad/s): the same gyro residual resolved in N,
    ``Omega cos(lat) [1 - cos(d), sin(d), 0]``. The accelerometer residual is zero: a heading rotation is
    about the gravity vector.
    """

    heading_error: float
    gyro_residual: np.ndarray
    accel_residual: np.ndarray
    gyro_residual_ned: np.ndarray

    @property
    def gyro_residual_deg_per_hour(self) -> np.ndarray:
        """``gyro_residual`` in deg/h."""
        return self.gyro_residual / DEG_PER_HOUR


def coarse_alignment(gyro: np.ndarray, accel: np.ndarray) -> CoarseAlignment:
    """Analytic (TRIAD) alignment from mean angular rate and mean specific force, body axes.

    ``gyro`` (rad/s) and ``accel`` (m/s^2) are static records ``(n, 3)`` or their means ``(3,)``.
    Levelling: Down in body axes is ``d = -f / |f|``. Gyrocompassing: East is ``e = d x w / |d x w|``
    (earth rate lies in the North-Down plane), North is ``n = e x d``. ``C_N^B = [n e d]`` (columns are
    the nav axes in body coordinates). Needs no latitude, but fails near the poles where ``w`` is
    vertical.
    """
    omega_mean, f_mean = _mean_vector(gyro, "gyro"), _mean_vector(accel, "accel")
    c_n_b = _triad(omega_mean, f_mean)
    roll, pitch, heading = euler_from_dcm(c_n_b)
    return CoarseAlignment(c_n_b, float(roll), float(pitch), float(heading))


def fine_alignment(gyro: np.ndarray, accel: np.ndarray, lat_rad: float, height_m: float = 0.0,
                   gravity: float | None = None) -> FineAlignment:
    """Weighted least-squares alignment over a static record, with observable residual errors and sigma.

    Model of every sample ``k`` (body axes): ``f_k = C_N^B (-g_N + [0, 0, b_D]) + n_f``,
    ``w_k = C_N^B (w_ie^N + [eps_N, 0, eps_D]) + n_w``, with constant unknowns (attitude, ``b_D``,
    ``eps_N``, ``eps_D``) and white noise. The horizontal accelerometer biases and the east gyro bias
    are left out because they are not separable from tilt and heading (module docstring); they show up
    as attitude error, ``e_D = -eps_E / (Omega cos lat)`` for the east gyro bias
    (``heading_per_east_gyro_bias``).

    For constant unknowns and white noise the record means are sufficient statistics, and the six
    unknowns meet six mean components exactly: the least-squares solution fits the means with zero
    residual whatever the weights. It is therefore the TRIAD attitude of ``coarse_alignment`` on the
    whole record, plus ``b_D``, ``eps_N``, ``eps_D`` read off the means in that frame. The covariance is
    the linear propagation (central-difference Jacobian) of the sample covariance of the means.

    ``gyro`` (rad/s) and ``accel`` (m/s^2) are ``(n, 3)`` with ``n >= 2``; ``lat_rad`` (rad) and
    ``height_m`` (m) fix the references; ``gravity`` (m/s^2) a measured value, else normal gravity.
    """
    gyro, accel = _record(gyro, "gyro"), _record(accel, "accel")
    if gyro.shape != accel.shape or gyro.shape[0] < 2:
        raise ValueError(f"gyro and accel must be records of the same length >= 2, got {gyro.shape} and {accel.shape}")
    g = local_gravity(lat_rad, height_m, gravity)
    omega_ie_n = earth.earth_rate_ned(lat_rad)
    means = np.concatenate([accel.mean(axis=0), gyro.mean(axis=0)])
    c_n_b, errors = _solve_static(means, g, omega_ie_n)

    jacobian = _solution_jacobian(means, c_n_b, g, omega_ie_n)
    # The sample covariance, as np.cov(rowvar=False) forms it but without its transposed copies (half the time).
    centered = np.hstack([accel, gyro])
    centered -= means
    n = gyro.shape[0]
    covariance_of_means = (centered.T @ centered) / ((n - 1) * n)
    covariance = jacobian @ covariance_of_means @ jacobian.T

    roll, pitch, heading = euler_from_dcm(c_n_b)
    return FineAlignment(
        c_n_b=c_n_b, roll=float(roll), pitch=float(pitch), heading=float(heading),
        accel_error_down=float(errors[0]), gyro_error_north=float(errors[1]), gyro_error_down=float(errors[2]),
        covariance=covariance, heading_per_east_gyro_bias=heading_error_from_east_gyro_bias(1.0, lat_rad),
        samples=int(gyro.shape[0]),
    )


def heading_error_from_east_gyro_bias(eps_east: float, lat_rad: float) -> float:
    """Heading error (rad) of a gyrocompass alignment whose gyros carry a bias ``eps_east`` (rad/s) along
    East: ``-eps_east / (Omega cos lat)`` (estimate minus truth)."""
    return -eps_east / (earth.OMEGA_IE * math.cos(lat_rad))


def misalignment_between(c_n_b_true: np.ndarray, c_n_b_estimate: np.ndarray) -> np.ndarray:
    """Misalignment ``e`` (rad, about N, E, D) with ``C_est = C_true (I - [e x])``, small-angle.

    Read from the skew part of ``C_true^T C_est``, so it is exact to first order and
    ``e_D`` equals the heading difference for a pure heading error.
    """
    return -vee(np.asarray(c_n_b_true, dtype=float).T @ np.asarray(c_n_b_estimate, dtype=float))


def heading_error_effect(c_n_b: np.ndarray, heading_error: float, lat_rad: float, height_m: float = 0.0,
                         gravity: float | None = None) -> HeadingErrorEffect:
    """Apparent sensor residuals at rest when the references use a heading wrong by ``heading_error`` (rad).

    The body has the true attitude ``c_n_b``; the references are computed for ``C_N^B Rz(heading_error)``
    (the same attitude turned about Down, as a wrong table azimuth does). Exact, not linearised: the
    gyro residual has magnitude ``2 Omega cos(lat) |sin(d / 2)|``, about ``Omega cos(lat) |d|``; for
    18 arcmin at 35.7 deg latitude that is 0.064 deg/h, all along the body axis that points East.
    This is the per-gyro difference the paper's Table 2 shows between alignment with and without the
    azimuth compensation.
    """
    c_n_b = np.asarray(c_n_b, dtype=float)
    c_reference = c_n_b @ rot_z(heading_error)
    omega_true, f_true = static_body_references(c_n_b, lat_rad, height_m, gravity)
    omega_reference, f_reference = static_body_references(c_reference, lat_rad, height_m, gravity)
    gyro_residual = omega_true - omega_reference
    return HeadingErrorEffect(
        heading_error=float(heading_error),
        gyro_residual=gyro_residual,
        accel_residual=f_true - f_reference,
        gyro_residual_ned=c_n_b.T @ gyro_residual,
    )


def _triad(omega_b: np.ndarray, f_b: np.ndarray) -> np.ndarray:
    """``C_N^B`` whose Down is along ``-f_b`` and whose North lies in the plane of Down and ``omega_b``."""
    down = -f_b / np.linalg.norm(f_b)
    east = np.cross(down, omega_b)
    east_norm = np.linalg.norm(east)
    if east_norm < 1e-3 * np.linalg.norm(omega_b):
        raise ValueError("angular rate is (nearly) parallel to gravity: heading is not observable "
                         "(polar latitude, or gyro error comparable to the horizontal earth rate)")
    east = east / east_norm
    north = np.cross(east, down)
    return np.column_stack([north, east, down])


def _solve_static(means: np.ndarray, g: float, omega_ie_n: np.ndarray) -> tuple:
    """Attitude and observable errors ``[b_D, eps_N, eps_D]`` from the means ``[f (3), w (3)]``."""
    f_mean, omega_mean = means[:3], means[3:]
    c_n_b = _triad(omega_mean, f_mean)
    f_n, omega_n = c_n_b.T @ f_mean, c_n_b.T @ omega_mean
    errors = np.array([f_n[2] + g, omega_n[0] - omega_ie_n[0], omega_n[2] - omega_ie_n[2]])
    return c_n_b, errors


def _solution_jacobian(means: np.ndarray, c_n_b: np.ndarray, g: float, omega_ie_n: np.ndarray) -> np.ndarray:
    """d[e (3), b_D, eps_N, eps_D] / d[means (6)] by central differences.

    Steps are scaled to each vector's magnitude (1e-6 relative): the solution is smooth on the scale of
    |f| and |w|, so truncation (~1e-12) and rounding (~1e-10) errors are both negligible.
    """
    steps = np.concatenate([np.full(3, 1e-6 * np.linalg.norm(means[:3])),
                            np.full(3, 1e-6 * np.linalg.norm(means[3:]))])
    jacobian = np.empty((6, 6))
    for j in range(6):
        delta = np.zeros(6)
        delta[j] = steps[j]
        c_plus, errors_plus = _solve_static(means + delta, g, omega_ie_n)
        c_minus, errors_minus = _solve_static(means - delta, g, omega_ie_n)
        e_plus, e_minus = misalignment_between(c_n_b, c_plus), misalignment_between(c_n_b, c_minus)
        jacobian[:, j] = np.concatenate([e_plus - e_minus, errors_plus - errors_minus]) / (2.0 * steps[j])
    return jacobian


def _record(values: np.ndarray, name: str) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or values.shape[1] != 3:
        raise ValueError(f"{name} must be a record of shape (n, 3), got {values.shape}")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name} record must be finite")
    return values


def _mean_vector(values: np.ndarray, name: str) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.shape == (3,):
        return values
    return _record(values, name).mean(axis=0)
