"""Random vibration of an INS at rest: true motion, true increments, IMU outputs (docs/evaluation.md).

The paper's random-vibration test excites the INS without any trajectory: it stays where it is, shaken.
Here the motion is a *random-phase multisine*, so that everything about the truth is known in closed form:

* linear vibration: the acceleration of the INS relative to the earth, resolved in N, is
  ``a_N(t) = sum_m A_m cos(w_m t + p_m)`` per axis, with one tone on every frequency bin ``m / T`` of the
  record length ``T`` inside the band, amplitude ``A = sqrt(2 S df)`` (``S`` the one-sided PSD, ``df = 1/T``)
  and phases ``p_m`` uniform, drawn from the seed. Velocity and displacement are the analytic integrals
  ``v = sum A/w sin(...)``, ``r = -sum A/w^2 cos(...)``: no DC term, so over the record (one period of the
  multisine) the mean displacement and the mean velocity are exactly zero, and the INS stays at rest on
  average.
* angular vibration: the rotation vector ``theta(t)`` of the case from its rest attitude R, a multisine
  whose *rate* ``theta'`` has the stated one-sided PSD. The case frame is ``C_R^B = exp(-[theta x])``
  (passive, docs/conventions.md) and its angular velocity relative to R, in body axes, is
  ``J_r(theta) theta'`` with ``J_r = I - (1 - cos t)/t^2 [theta x] + (t - sin t)/t^3 [theta x]^2``.

What the sensors sense (navigator conventions, docs/navigation.md):
``f_B = C_R^B C_N^R (a_N - g_N + 2 w_ie^N x v_N)`` and ``w_ib^B = J_r theta' + C_R^B C_N^R w_ie^N``. Their
increments over each sample interval are exact where the signal is linear in the multisine (the
differences ``v(t_k+1) - v(t_k)``, ``theta(t_k+1) - theta(t_k)``); the small non-linear remainder
(rotation of the specific force by ``theta`` ~ 1e-4 rad, coning) and the ``f*f`` integral of a K2 term are
integrated by Simpson's rule at half the sample interval (compiled: ``navigation.vibration_loop``). Neglected:
transport rate (``|v| ~ 0.03 m/s``: ~5e-9 rad/s), the change of gravity and of the nav frame over a
sub-millimetre displacement.

``imu_increments`` passes the true increments through an INS error model (``ImuModel.forward``, linear in
the increments, plus ``K2 * integral(f*f)``), a Gauss-Markov bias, white noise and quantisation, as the
simulator does; ``corrected_increments`` applies a calibration (``ImuModel.apply``) to them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import earth
from ..attitude import skew
from ..calibration.imu_model import K2_ITERATIONS, ImuModel
from .strapdown import InitialState
from ..calibration.simulate import G0, Truth, gauss_markov, quantise


@dataclass(frozen=True)
class VibrationSpectrum:
    """One-sided PSDs, flat over a band: linear acceleration in g^2/Hz on each N axis, angular rate in
    (rad/s)^2/Hz on each body axis. Zero PSD: no vibration (a static record)."""

    accel_psd_g2_hz: float = 0.01
    accel_band_hz: tuple = (20.0, 200.0)
    angular_psd_rad2_s2_hz: float = 1e-6
    angular_band_hz: tuple = (20.0, 200.0)

    @property
    def accel_rms_m_s2(self) -> float:
        """RMS acceleration per axis, sqrt(S * bandwidth) (m/s^2)."""
        return math.sqrt(self.accel_psd_g2_hz * G0**2 * (self.accel_band_hz[1] - self.accel_band_hz[0]))

    @property
    def angular_rate_rms(self) -> float:
        """RMS angular rate per axis (rad/s)."""
        return math.sqrt(self.angular_psd_rad2_s2_hz * (self.angular_band_hz[1] - self.angular_band_hz[0]))

    @property
    def velocity_rms(self) -> float:
        """RMS velocity per axis (m/s): sqrt(integral S / w^2 df) over the band."""
        lo, hi = self.accel_band_hz
        return math.sqrt(self.accel_psd_g2_hz * G0**2 * (1.0 / lo - 1.0 / hi) / (4.0 * math.pi**2))

    @property
    def displacement_rms(self) -> float:
        """RMS displacement per axis (m): sqrt(integral S / w^4 df) over the band."""
        lo, hi = self.accel_band_hz
        return math.sqrt(self.accel_psd_g2_hz * G0**2 * (lo**-3 - hi**-3) / (3.0 * 16.0 * math.pi**4))

    @property
    def angle_rms(self) -> float:
        """RMS vibration angle per axis (rad): sqrt(integral S_w / w^2 df) over the band."""
        lo, hi = self.angular_band_hz
        return math.sqrt(self.angular_psd_rad2_s2_hz * (1.0 / lo - 1.0 / hi) / (4.0 * math.pi**2))

    def describe(self) -> str:
        lo, hi = self.accel_band_hz
        alo, ahi = self.angular_band_hz
        return (f"linear acceleration {self.accel_psd_g2_hz:g} g^2/Hz flat {lo:g}-{hi:g} Hz on each NED axis "
                f"({self.accel_rms_m_s2 / G0:.3g} g RMS per axis); angular rate "
                f"{self.angular_psd_rad2_s2_hz:g} (rad/s)^2/Hz flat {alo:g}-{ahi:g} Hz on each body axis "
                f"({math.degrees(self.angular_rate_rms):.3g} deg/s RMS per axis)")

    def to_dict(self) -> dict:
        return {"accel_psd_g2_hz": self.accel_psd_g2_hz, "accel_band_hz": list(self.accel_band_hz),
                "angular_psd_rad2_s2_hz": self.angular_psd_rad2_s2_hz, "angular_band_hz": list(self.angular_band_hz)}


STATIC = VibrationSpectrum(0.0, (20.0, 200.0), 0.0, (20.0, 200.0))


@dataclass
class VibrationRecord:
    """True motion of a vibrated INS at rest, sampled at ``dt``; ``n`` intervals, ``n + 1`` epochs.

    ``dtheta``, ``dv`` (n, 3): true angle (rad) and velocity (m/s) increments in body axes;
    ``f_squared`` (n, 3): ``integral f_B * f_B dt`` per interval (m^2/s^3), for a K2 term;
    ``position_ned``, ``velocity_ned`` (n + 1, 3): true displacement (m) from the rest point and velocity
    (m/s) relative to the earth; ``theta`` (n + 1, 3): rotation vector from the rest attitude (rad);
    ``c_n_rest``: ``C_N^R``, the rest attitude of the case.
    """

    dt: float
    dtheta: np.ndarray
    dv: np.ndarray
    f_squared: np.ndarray
    position_ned: np.ndarray
    velocity_ned: np.ndarray
    theta: np.ndarray
    c_n_rest: np.ndarray
    lat: float
    lon: float
    height: float
    gravity: float
    spectrum: VibrationSpectrum
    seed: int

    @property
    def n(self) -> int:
        return int(self.dv.shape[0])

    @property
    def time(self) -> np.ndarray:
        return np.arange(self.n + 1) * self.dt

    def c_n_b(self, k: int = 0) -> np.ndarray:
        """True ``C_N^B`` at epoch ``k``."""
        return rotation_passive(self.theta[k]) @ self.c_n_rest

    def initial_state(self) -> InitialState:
        """The true navigation state at the first epoch."""
        return InitialState(self.lat, self.lon, self.height, self.c_n_b(0), tuple(self.velocity_ned[0]))


def _coefficients(angle: np.ndarray) -> tuple:
    """sin(t)/t, (1 - cos t)/t^2, (t - sin t)/t^3, accurate for tiny t (series below 1e-2)."""
    small = angle < 1e-2
    a = np.where(small, 1.0, angle)
    a2 = angle * angle
    s1 = np.where(small, 1.0 - a2 / 6.0 + a2 * a2 / 120.0, np.sin(a) / a)
    s2 = np.where(small, 0.5 - a2 / 24.0 + a2 * a2 / 720.0, (1.0 - np.cos(a)) / a**2)
    s3 = np.where(small, 1.0 / 6.0 - a2 / 120.0 + a2 * a2 / 5040.0, (a - np.sin(a)) / a**3)
    return s1, s2, s3


def rotation_passive(theta: np.ndarray) -> np.ndarray:
    """``C_R^B = exp(-[theta x])`` of rotation vectors ``theta`` (..., 3): the frame R turned by theta."""
    theta = np.asarray(theta, dtype=float)
    s1, s2, _ = _coefficients(np.linalg.norm(theta, axis=-1))
    k = skew(theta)
    return np.eye(3) - s1[..., None, None] * k + s2[..., None, None] * (k @ k)


def body_rate_from_rotation_vector(theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
    """Angular velocity of the frame ``exp(-[theta x])`` relative to R, in its own axes: ``J_r(theta) theta'``."""
    _, s2, s3 = _coefficients(np.linalg.norm(theta, axis=-1))
    cross = np.cross(theta, theta_dot)
    return theta_dot - s2[..., None] * cross + s3[..., None] * np.cross(theta, cross)


def _multisine(rng: np.random.Generator, psd: float, band: tuple, duration: float, length: int) -> np.ndarray:
    """rfft coefficients (3, length//2 + 1) of three independent multisines with one-sided PSD ``psd``
    (units^2/Hz) on every bin ``m / duration`` inside ``band``, for an ``irfft`` of ``length`` points.
    Phases are always drawn (for every bin of the band), so the stream of draws does not depend on psd."""
    bins = np.arange(length // 2 + 1)
    frequencies = bins / duration
    inside = (frequencies >= band[0]) & (frequencies <= band[1]) & (bins > 0) & (2 * bins < length)
    phases = rng.uniform(0.0, 2.0 * math.pi, (3, int(inside.sum())))
    amplitude = math.sqrt(2.0 * psd / duration)
    coefficients = np.zeros((3, bins.size), dtype=complex)
    coefficients[:, inside] = 0.5 * length * amplitude * np.exp(1j * phases)
    return coefficients


def vibration_motion(spectrum: VibrationSpectrum, duration_s: float, sample_rate_hz: float,
                     c_n_rest: np.ndarray, lat: float, lon: float, height: float, gravity: float,
                     seed: int) -> VibrationRecord:
    """The true motion and true increments of an INS vibrated at rest at attitude ``C_N^R`` (module doc).

    Deterministic for a seed (one ``default_rng(seed)``: linear phases, then angular phases). The band
    must lie below the Nyquist frequency of ``sample_rate_hz``.
    """
    n = int(round(duration_s * sample_rate_hz))
    dt = 1.0 / sample_rate_hz
    duration = n * dt
    for band in (spectrum.accel_band_hz, spectrum.angular_band_hz):
        if not 0.0 < band[0] < band[1] < 0.5 * sample_rate_hz:
            raise ValueError(f"vibration band {band} Hz must lie inside (0, {0.5 * sample_rate_hz:g}) Hz "
                             f"at {sample_rate_hz:g} Hz")
    rng = np.random.default_rng(seed)
    fine = 2 * n  # Simpson nodes at half the sample interval; node 2k is epoch k
    acc_coeff = _multisine(rng, spectrum.accel_psd_g2_hz * G0**2, spectrum.accel_band_hz, duration, fine)
    rate_coeff = _multisine(rng, spectrum.angular_psd_rad2_s2_hz, spectrum.angular_band_hz, duration, fine)
    omega = 2.0 * math.pi * np.arange(fine // 2 + 1) / duration
    inv = np.zeros_like(omega)
    inv[1:] = 1.0 / omega[1:]
    integral = -1j * inv  # 1 / (i w): one integration in time

    def series(coefficients: np.ndarray, factor=None, length: int = fine) -> np.ndarray:
        """One period (3, length) of the multisine, times ``factor`` per bin (an integral in time), on the
        fine grid or (length n) on the epochs. A zero spectrum is zero without a transform."""
        if not coefficients.any():
            return np.zeros((3, length))
        if length != fine:  # every tone lies below the epochs' Nyquist bin: node 2k of the fine grid
            coefficients = coefficients[:, :length // 2 + 1] * (length / fine)
        if factor is not None:
            coefficients = coefficients * factor[:coefficients.shape[1]]
        return np.fft.irfft(coefficients, n=length, axis=1)

    def at_epochs(values: np.ndarray) -> np.ndarray:
        """(n + 1, 3) epoch values of one period (3, 2n or n); periodic: the last epoch equals the first."""
        step = values.shape[1] // n
        return np.vstack([values[:, ::step].T, values[:, :1].T])

    a_n, v_n = series(acc_coeff), series(acc_coeff, integral)
    r_epochs = at_epochs(series(acc_coeff, -inv * inv, n))
    theta_dot, theta = series(rate_coeff), series(rate_coeff, integral)
    c_n_rest = np.asarray(c_n_rest, dtype=float)
    g_n = np.array([0.0, 0.0, gravity])
    w_ie_n = earth.earth_rate_ned(lat)
    w_ie_rest = c_n_rest @ w_ie_n

    # Linear parts exactly, non-linear remainders by Simpson on [t_k, t_k + dt/2, t_k + dt] (compiled: each
    # node is formed once, without the dozen fine-grid temporaries of the formulas written with numpy).
    from .vibration_loop import simpson_remainders

    remainders = simpson_remainders(a_n, v_n, theta, theta_dot, c_n_rest, float(gravity), w_ie_n, w_ie_rest, dt)
    coriolis, f_extra, w_extra, f_squared = (remainders[:, i:i + 3] for i in range(0, 12, 3))
    v_epochs, theta_epochs = at_epochs(v_n), at_epochs(theta)
    v_rest = v_epochs @ c_n_rest.T
    dv = np.diff(v_rest, axis=0) - (c_n_rest @ g_n) * dt + coriolis + f_extra
    dtheta = np.diff(theta_epochs, axis=0) + w_ie_rest * dt + w_extra
    return VibrationRecord(dt=dt, dtheta=dtheta, dv=dv, f_squared=np.ascontiguousarray(f_squared),
                           position_ned=r_epochs, velocity_ned=v_epochs, theta=theta_epochs,
                           c_n_rest=c_n_rest, lat=float(lat), lon=float(lon), height=float(height),
                           gravity=float(gravity), spectrum=spectrum, seed=int(seed))


def imu_increments(record: VibrationRecord, truth: Truth, seed: int, noise: bool = True) -> tuple:
    """Raw (angle, velocity) increments (rad, m/s; (n, 3) each) of an INS with the truth's error model.

    ``dv_raw = b_a dt + (I + K_a) dv + K2 * integral(f*f) + b_GM dt + n``,
    ``dtheta_raw = b_g dt + (I + K_g) dtheta + G dv + b_GM dt + n`` (ImuModel.forward, linear in the
    increments), with a Gauss-Markov bias (stationary start), white noise of standard deviation
    ``N sqrt(dt)`` per increment and the truth's quantisation, drawn from ``default_rng(seed)``.
    ``noise=False``: the deterministic errors only.
    """
    dt, imu = record.dt, truth.imu
    acc, gyr = imu.accelerometer, imu.gyroscope
    dv = acc.bias * dt + record.dv @ (np.eye(3) + acc.K).T
    if acc.K2 is not None:
        dv = dv + acc.K2 * record.f_squared
    dtheta = gyr.bias * dt + record.dtheta @ (np.eye(3) + gyr.K).T
    if gyr.G is not None:
        dtheta = dtheta + record.dv @ gyr.G.T
    if not noise:
        return dtheta, dv
    rng = np.random.default_rng(seed)
    out = []
    for values, sensor in ((dv, truth.accelerometer_noise), (dtheta, truth.gyroscope_noise)):
        state = rng.standard_normal(3) * sensor.instability_sigma
        bias, _ = gauss_markov(rng, record.n, dt, sensor.instability_sigma, sensor.correlation_time, state)
        values = values + bias * dt + rng.standard_normal(values.shape) * (sensor.white * math.sqrt(dt))
        values, _ = quantise(values, sensor.quantum, np.zeros(3))
        out.append(values)
    return out[1], out[0]


def corrected_increments(model: ImuModel, dtheta_raw: np.ndarray, dv_raw: np.ndarray, dt: float) -> tuple:
    """A calibration applied to raw increments: ``ImuModel.apply`` to the interval-mean rates, times dt.

    Exact for the linear terms; for a K2 term it uses the square of the interval mean, not the mean of the
    square (the difference is K2 times the specific-force variance inside one interval).
    """
    from .vibration_loop import calibrated_increments

    acc, gyr = model.accelerometer, model.gyroscope
    no_k2 = acc.K2 is None  # then the fixed-point iteration is not needed
    return calibrated_increments(
        np.ascontiguousarray(dtheta_raw, dtype=float), np.ascontiguousarray(dv_raw, dtype=float), float(dt),
        acc.bias, np.linalg.inv(np.eye(3) + acc.K), np.zeros(3) if no_k2 else acc.K2, 0 if no_k2 else K2_ITERATIONS,
        gyr.bias, np.zeros((3, 3)) if gyr.G is None else gyr.G, np.linalg.inv(np.eye(3) + gyr.K))


__all__ = ["VibrationSpectrum", "VibrationRecord", "STATIC", "vibration_motion", "imu_increments",
           "corrected_increments", "rotation_passive", "body_rate_from_rotation_vector"]
