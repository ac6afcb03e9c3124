"""The random-vibration truth: its PSD from the generated series, zero-mean displacement, consistency of
the true increments with the true trajectory (a perfect navigator run), and the IMU error path."""

import math

import numpy as np
import pytest

from fixturegen import earth
from fixturegen.attitude import dcm_from_euler
from fixturegen.calibration.imu_model import DEG_PER_HOUR, AccelerometerModel, GyroModel, ImuModel
from fixturegen.navigation.strapdown import navigate
from fixturegen.calibration.simulate import G0, SensorNoise, Truth
from fixturegen.navigation.vibration import (STATIC, VibrationSpectrum, body_rate_from_rotation_vector, corrected_increments,
                                  imu_increments, rotation_passive, vibration_motion)

LAT, LON, HEIGHT, GRAVITY = math.radians(35.7), math.radians(51.4), 1200.0, 9.79573
C_REST = dcm_from_euler(0.01, -0.02, 0.3)
SPECTRUM = VibrationSpectrum()


@pytest.fixture(scope="module")
def record():
    return vibration_motion(SPECTRUM, 20.0, 1000.0, C_REST, LAT, LON, HEIGHT, GRAVITY, seed=7)


def band_power(series: np.ndarray, dt: float, lo: float, hi: float) -> float:
    """Power (variance) of a periodic series inside [lo, hi] Hz from its periodogram (one period)."""
    n = series.shape[0]
    spectrum = np.fft.rfft(series - series.mean()) / n
    frequencies = np.fft.rfftfreq(n, dt)
    inside = (frequencies >= lo) & (frequencies < hi)
    return float(2.0 * np.sum(np.abs(spectrum[inside]) ** 2))


def test_velocity_and_angle_have_the_stated_psd_in_every_sub_band(record):
    # One-sided PSD S of the acceleration means S / w^2 for the velocity; same for angle vs angular rate.
    edges = np.linspace(20.0, 200.0, 7)
    s_acc = SPECTRUM.accel_psd_g2_hz * G0**2
    for lo, hi in zip(edges[:-1], edges[1:]):
        expected = s_acc * (1.0 / lo - 1.0 / hi) / (4.0 * math.pi**2)
        expected_angle = SPECTRUM.angular_psd_rad2_s2_hz * (1.0 / lo - 1.0 / hi) / (4.0 * math.pi**2)
        for axis in range(3):
            assert band_power(record.velocity_ned[:-1, axis], record.dt, lo, hi) == pytest.approx(expected, rel=0.03)
            assert band_power(record.theta[:-1, axis], record.dt, lo, hi) == pytest.approx(expected_angle, rel=0.03)
    # Nothing outside the band.
    assert band_power(record.velocity_ned[:-1, 0], record.dt, 0.0, 19.9) < 1e-20
    assert band_power(record.velocity_ned[:-1, 0], record.dt, 200.1, 500.0) < 1e-20


def test_acceleration_increments_have_the_stated_rms(record):
    # Velocity increments over 1 ms of a 20-200 Hz signal: mean acceleration per interval; its RMS is the
    # stated RMS times the interval-average attenuation sinc(f dt), averaged over the flat band.
    specific_force = record.dv / record.dt
    rest = C_REST @ np.array([0.0, 0.0, -GRAVITY])
    acceleration = (specific_force - specific_force.mean(axis=0)) @ C_REST  # back to N, gravity removed
    f = np.linspace(20.0, 200.0, 2001)
    attenuation = math.sqrt(np.mean(np.sinc(f * record.dt) ** 2))
    assert np.sqrt(np.mean(acceleration**2, axis=0)) == pytest.approx(SPECTRUM.accel_rms_m_s2 * attenuation, rel=0.02)
    assert specific_force.mean(axis=0) == pytest.approx(rest, abs=1e-3)


def test_displacement_and_velocity_have_zero_mean_and_the_analytic_rms(record):
    assert np.max(np.abs(record.position_ned[:-1].mean(axis=0))) < 1e-15
    assert np.max(np.abs(record.velocity_ned[:-1].mean(axis=0))) < 1e-15
    assert np.sqrt(np.mean(record.position_ned[:-1] ** 2, axis=0)) == pytest.approx(SPECTRUM.displacement_rms, rel=0.03)
    assert record.position_ned[0] == pytest.approx(record.position_ned[-1], abs=1e-15)  # one whole period


def test_body_rate_formula_matches_a_finite_difference_of_the_attitude():
    rng = np.random.default_rng(3)
    for scale in (1e-4, 0.5):
        theta, theta_dot = rng.normal(size=3) * scale, rng.normal(size=3)
        h = 1e-6
        derivative = (rotation_passive(theta + h * theta_dot) - rotation_passive(theta - h * theta_dot)) / (2 * h)
        omega = -derivative @ rotation_passive(theta).T  # C' = -[w x] C for the passive C_R^B
        assert body_rate_from_rotation_vector(theta, theta_dot) == pytest.approx(
            [omega[2, 1], omega[0, 2], omega[1, 0]], abs=1e-8)


def test_perfect_navigation_of_the_true_increments_follows_the_truth(record):
    result = navigate(record.initial_state(), record.dtheta, record.dv, record.dt, increments=True, gravity=GRAVITY)
    position = result.position_error_ned()[:, :2] - (record.position_ned[:, :2] - record.position_ned[0, :2])
    velocity = result.v_ned[:, :2] - record.velocity_ned[:, :2]
    # 1.34 g RMS of 20-200 Hz at 1 kHz: sub-millimetre over the record, as against metres for any sensor error.
    assert np.max(np.abs(position)) < 2e-4
    assert np.max(np.abs(velocity)) < 2e-5
    c_final = result.c_b_n()[-1].T
    assert np.max(np.abs(c_final - record.c_n_b(record.n))) < 1e-8


def test_static_record_is_earth_rate_and_gravity_exactly():
    rec = vibration_motion(STATIC, 2.0, 500.0, C_REST, LAT, LON, HEIGHT, GRAVITY, seed=1)
    assert rec.dtheta == pytest.approx(np.tile(C_REST @ earth.earth_rate_ned(LAT) * rec.dt, (rec.n, 1)), abs=1e-20)
    assert rec.dv == pytest.approx(np.tile(-C_REST @ [0.0, 0.0, GRAVITY] * rec.dt, (rec.n, 1)), abs=1e-17)
    assert np.all(rec.position_ned == 0.0)


def test_deterministic_and_seed_dependent():
    a = vibration_motion(SPECTRUM, 1.0, 1000.0, C_REST, LAT, LON, HEIGHT, GRAVITY, seed=5)
    b = vibration_motion(SPECTRUM, 1.0, 1000.0, C_REST, LAT, LON, HEIGHT, GRAVITY, seed=5)
    c = vibration_motion(SPECTRUM, 1.0, 1000.0, C_REST, LAT, LON, HEIGHT, GRAVITY, seed=6)
    assert np.array_equal(a.dv, b.dv) and np.array_equal(a.dtheta, b.dtheta)
    assert not np.allclose(a.dv, c.dv)


def test_band_above_nyquist_is_refused():
    with pytest.raises(ValueError, match="Nyquist|inside"):
        vibration_motion(SPECTRUM, 1.0, 400.0, C_REST, LAT, LON, HEIGHT, GRAVITY, seed=1)


def test_imu_errors_are_undone_by_the_true_coefficients(record):
    imu = ImuModel(AccelerometerModel([3e-3, -2e-3, 5e-3], np.array([[150, 40, -25], [-30, -120, 60], [20, -45, 210]]) * 1e-6),
                   GyroModel(np.array([2.5, -1.2, 3.8]) * DEG_PER_HOUR, np.array([[180, 35, -50], [-20, -90, 70], [45, -30, 260]]) * 1e-6,
                             np.full((3, 3), 0.5 * DEG_PER_HOUR / G0)))
    truth = Truth("t", "", imu, "increments", SensorNoise(), SensorNoise(), None, {}, {}, True, 0.0, None)
    dtheta_raw, dv_raw = imu_increments(record, truth, seed=1, noise=False)
    assert np.max(np.abs(dv_raw - record.dv)) > 1e-6  # the errors are there ...
    dtheta, dv = corrected_increments(imu, dtheta_raw, dv_raw, record.dt)
    assert dv == pytest.approx(record.dv, abs=1e-15)  # ... and the inverse model removes them
    assert dtheta == pytest.approx(record.dtheta, abs=1e-17)
    noisy = imu_increments(record, Truth("t", "", imu, "increments", SensorNoise(white=1e-3), SensorNoise(white=1e-6),
                                         None, {}, {}, True, 0.0, None), seed=1)
    residual = noisy[1] - dv_raw
    assert np.std(residual) == pytest.approx(1e-3 * math.sqrt(record.dt), rel=0.02)


def _series_exp(matrix: np.ndarray, shift: int = 0, terms: int = 12) -> np.ndarray:
    """sum_k M^k / (k + shift)!: exp(M) for shift 0, (exp(M) - I) M^-1 for shift 1 (a power series, without
    the closed forms vibration.py uses)."""
    total, power = np.zeros((3, 3)), np.eye(3)
    for k in range(terms):
        total = total + power / math.factorial(k + shift)
        power = power @ matrix
    return total


def test_increments_are_the_plain_formulas_at_random_intervals(record):
    """The compiled Simpson remainders against the module doc's formulas evaluated independently: the
    multisines summed tone by tone from the seed's phases, exp(-[theta x]) and J_r as power series,
    at 150 random intervals; to rounding (1e-12 of each series' largest value)."""
    rng = np.random.default_rng(7)  # the record's seed: linear phases, then angular phases
    n, dt = record.n, record.dt
    fine, duration = 2 * n, n * dt

    def tones(psd, band):
        bins = np.arange(fine // 2 + 1)
        bins = bins[(bins / duration >= band[0]) & (bins / duration <= band[1]) & (bins > 0) & (2 * bins < fine)]
        return bins, math.sqrt(2.0 * psd / duration), rng.uniform(0.0, 2.0 * math.pi, (3, bins.size))

    acc_tones = tones(SPECTRUM.accel_psd_g2_hz * G0**2, SPECTRUM.accel_band_hz)
    rate_tones = tones(SPECTRUM.angular_psd_rad2_s2_hz, SPECTRUM.angular_band_hz)

    def at_node(j, bins, amplitude, phases):
        """(signal, its integral) per axis at fine node j: sum A cos(w t + p), sum A / w sin(w t + p);
        w t from the integer (m j) mod 2n, so that its rounding does not grow with t."""
        angle = 2.0 * math.pi * ((bins * j) % fine) / fine + phases
        omega = 2.0 * math.pi * bins / duration
        return amplitude * np.cos(angle).sum(axis=1), (amplitude / omega * np.sin(angle)).sum(axis=1)

    w_ie_n = earth.earth_rate_ned(LAT)
    g_n = np.array([0.0, 0.0, GRAVITY])
    w_ie_rest = C_REST @ w_ie_n

    def remainders(j):
        """Coriolis, f_B - f_R, w_B - theta' (in B) and f_B * f_B at node j, and (v, theta) there."""
        a_n, v_n = at_node(j, *acc_tones)
        theta_dot, theta = at_node(j, *rate_tones)
        coriolis = C_REST @ (2.0 * np.cross(w_ie_n, v_n))
        f_rest = C_REST @ (a_n - g_n) + coriolis
        k = np.array([[0.0, -theta[2], theta[1]], [theta[2], 0.0, -theta[0]], [-theta[1], theta[0], 0.0]])
        rotation = _series_exp(-k)
        f_body = rotation @ f_rest
        w_extra = _series_exp(-k, 1) @ theta_dot - theta_dot + (rotation - np.eye(3)) @ w_ie_rest
        return np.concatenate([coriolis, f_body - f_rest, w_extra, f_body * f_body]), v_n, theta

    dv_error, dtheta_error, square_error = [], [], []
    for k in rng.integers(0, n, 150):
        (start, v0, t0), (middle, _, _), (end, v1, t1) = (remainders(j) for j in (2 * k, 2 * k + 1, 2 * k + 2))
        simpson = (start + 4.0 * middle + end) * dt / 6.0
        dv = C_REST @ (v1 - v0) - C_REST @ g_n * dt + simpson[0:3] + simpson[3:6]
        dtheta = t1 - t0 + w_ie_rest * dt + simpson[6:9]
        dv_error.append(np.abs(dv - record.dv[k]))
        dtheta_error.append(np.abs(dtheta - record.dtheta[k]))
        square_error.append(np.abs(simpson[9:12] - record.f_squared[k]))
    assert np.max(dv_error) < 1e-12 * np.max(np.abs(record.dv))
    assert np.max(dtheta_error) < 1e-12 * np.max(np.abs(record.dtheta))
    assert np.max(square_error) < 1e-12 * np.max(np.abs(record.f_squared))
    # The non-linear remainders matter at this tolerance: without them the increments are off by far more.
    assert np.max(np.abs(record.dtheta - (np.diff(record.theta, axis=0) + w_ie_rest * dt))) > 1e3 * np.max(dtheta_error)


def test_compiled_calibration_of_increments_is_imu_model_apply(record):
    """corrected_increments (compiled, row by row) equals ImuModel.apply of the interval-mean rates to rounding,
    with and without K2 and G."""
    rng = np.random.default_rng(11)
    dtheta_raw = record.dtheta + 1e-7 * rng.standard_normal(record.dtheta.shape)
    dv_raw = record.dv + 1e-4 * rng.standard_normal(record.dv.shape)
    acc_k, gyro_k = 1e-4 * rng.standard_normal((3, 3)), 1e-4 * rng.standard_normal((3, 3))
    for k2, g in ((None, None), (np.array([30.0, -20.0, 50.0]) * 1e-6, 1e-5 * rng.standard_normal((3, 3)))):
        model = ImuModel(AccelerometerModel([2e-3, -1e-3, 4e-3], acc_k, k2), GyroModel([1e-5, -2e-5, 3e-5], gyro_k, g))
        f, w = model.apply(dv_raw / record.dt, dtheta_raw / record.dt)
        dtheta, dv = corrected_increments(model, dtheta_raw, dv_raw, record.dt)
        np.testing.assert_allclose(dv, f * record.dt, rtol=1e-13, atol=1e-15 * np.max(np.abs(dv)))
        np.testing.assert_allclose(dtheta, w * record.dt, rtol=1e-13, atol=1e-15 * np.max(np.abs(dtheta)))


def test_compiled_rotation_coefficients_on_both_sides_of_the_series_switch():
    """The compiled sin(t)/t, (1 - cos t)/t^2, (t - sin t)/t^3 against their Taylor series summed to
    convergence, for vibration angles (series branch, < 1e-2) and beyond (closed forms, to 2 rad)."""
    from fixturegen.navigation.vibration_loop import _rotation_coefficients

    for angle in (0.0, 3e-5, 9.9e-3, 1e-2, 0.3, 2.0):
        series = [sum((-1.0) ** k * angle ** (2 * k) / math.factorial(2 * k + shift) for k in range(15))
                  for shift in (1, 2, 3)]
        # the closed forms lose ~ulp(1)/t^2 to cancellation just above the switch
        assert _rotation_coefficients(angle) == pytest.approx(series, rel=1e-11, abs=0.0)
