"""Stationary alignment against exact static data, white-noise Monte Carlo and closed-form error formulas.

Closed forms used (misalignment e about N, E, D, C_est = C_true (I - [e x]); docs/navigation.md):
levelling error e_E = b_N/g, e_N = -b_E/g; heading error e_D = -eps_E/(Omega cos lat) + tan(lat) b_E/g;
with white noise of per-sample sigma s_f, s_w over n samples: sigma(e_N) = sigma(e_E) = s_f/(g sqrt n),
sigma(e_D) = sqrt((s_w/(Omega cos lat))^2 + (tan(lat) s_f/g)^2)/sqrt n.
"""

import math

import numpy as np
import pytest

import wgs84

from fixturegen.navigation.alignment import (
    DEG_PER_HOUR,
    coarse_alignment,
    fine_alignment,
    heading_error_effect,
    heading_error_from_east_gyro_bias,
    misalignment_between,
)
from fixturegen.attitude import dcm_from_euler, rot_y, rotation_angle_between
from fixturegen.navigation.static_references import local_gravity, static_body_references
from fixturegen.units import ARCMIN, DEG

LAT = 35.7 * DEG
HEIGHT = 1200.0
G = local_gravity(LAT, HEIGHT)
OMEGA_COS_LAT = wgs84.OMEGA_IE * math.cos(LAT)


def wrap(angle):
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def exact_means(c_n_b, gyro_bias_n=(0.0, 0.0, 0.0), accel_bias_n=(0.0, 0.0, 0.0)):
    omega_b, f_b = static_body_references(c_n_b, LAT, HEIGHT)
    return omega_b + c_n_b @ np.asarray(gyro_bias_n), f_b + c_n_b @ np.asarray(accel_bias_n)


def noisy_record(c_n_b, n, sigma_gyro, sigma_accel, rng):
    omega_b, f_b = exact_means(c_n_b)
    return (omega_b + sigma_gyro * rng.standard_normal((n, 3)),
            f_b + sigma_accel * rng.standard_normal((n, 3)))


def test_coarse_alignment_recovers_random_attitudes_from_exact_data():
    rng = np.random.default_rng(20240601)
    for _ in range(20):
        roll, heading = rng.uniform(-math.pi, math.pi, 2)
        pitch = rng.uniform(-80.0, 80.0) * DEG
        c_n_b = dcm_from_euler(roll, pitch, heading)
        omega_b, f_b = exact_means(c_n_b)
        result = coarse_alignment(np.tile(omega_b, (50, 1)), np.tile(f_b, (50, 1)))
        assert abs(wrap(result.roll - roll)) < 1e-9
        assert abs(result.pitch - pitch) < 1e-9
        assert abs(wrap(result.heading - heading)) < 1e-9
        assert rotation_angle_between(result.c_n_b, c_n_b) < 1e-9


def test_coarse_alignment_works_with_a_vertical_axis_where_euler_angles_are_singular():
    # Eq. (3) of the paper: the INS x axis along the table axis, here vertical.
    c_n_b = rot_y(90.0 * DEG) @ dcm_from_euler(0.0, 0.0, 0.7)
    omega_b, f_b = exact_means(c_n_b)
    assert rotation_angle_between(coarse_alignment(omega_b, f_b).c_n_b, c_n_b) < 1e-9


def test_east_gyro_bias_gives_exactly_the_predicted_heading_error():
    c_n_b = dcm_from_euler(0.02, -0.03, 1.2)
    eps_east = 0.05 * DEG_PER_HOUR
    omega_b, f_b = exact_means(c_n_b, gyro_bias_n=(0.0, eps_east, 0.0))
    fine = fine_alignment(np.tile(omega_b, (10, 1)), np.tile(f_b, (10, 1)), LAT, HEIGHT)
    predicted = -eps_east / OMEGA_COS_LAT
    assert heading_error_from_east_gyro_bias(eps_east, LAT) == pytest.approx(predicted, rel=1e-15)
    assert fine.heading_error_for_east_gyro_bias(eps_east) == pytest.approx(predicted, rel=1e-15)
    # Exact answer is atan(eps/(Omega cos lat)): the linear form is right to (eps/Omega cos lat)^2/3 ~ 4e-6.
    assert misalignment_between(c_n_b, fine.c_n_b) == pytest.approx([0.0, 0.0, predicted], rel=1e-5, abs=1e-12)
    assert wrap(fine.heading - 1.2) == pytest.approx(predicted, rel=1e-5)
    # The east bias is absorbed into heading; all it leaves on the observable gyro errors is the
    # second-order growth of the horizontal rate, hypot(Omega cos lat, eps) - Omega cos lat.
    assert fine.gyro_error_north == pytest.approx(math.hypot(OMEGA_COS_LAT, eps_east) - OMEGA_COS_LAT, rel=1e-4)
    assert abs(fine.gyro_error_down) < 1e-12 * wgs84.OMEGA_IE


def test_horizontal_accelerometer_bias_is_absorbed_as_tilt_and_heading():
    c_n_b = dcm_from_euler(-0.1, 0.05, -2.0)
    b_north, b_east = 300e-6 * G, -200e-6 * G
    omega_b, f_b = exact_means(c_n_b, accel_bias_n=(b_north, b_east, 0.0))
    e = misalignment_between(c_n_b, coarse_alignment(omega_b, f_b).c_n_b)
    expected = [-b_east / G, b_north / G, math.tan(LAT) * b_east / G]
    np.testing.assert_allclose(e, expected, rtol=2e-3)


def test_fine_alignment_reports_the_observable_errors():
    c_n_b = dcm_from_euler(0.2, 0.1, 0.4)
    b_down, eps_north, eps_down = 250e-6 * G, 0.3 * DEG_PER_HOUR, -0.7 * DEG_PER_HOUR
    omega_b, f_b = exact_means(c_n_b, gyro_bias_n=(eps_north, 0.0, eps_down), accel_bias_n=(0.0, 0.0, b_down))
    fine = fine_alignment(np.tile(omega_b, (10, 1)), np.tile(f_b, (10, 1)), LAT, HEIGHT)
    assert rotation_angle_between(fine.c_n_b, c_n_b) < 1e-12
    assert fine.accel_error_down == pytest.approx(b_down, rel=1e-9)
    assert fine.gyro_error_north == pytest.approx(eps_north, rel=1e-9)
    assert fine.gyro_error_down == pytest.approx(eps_down, rel=1e-9)
    np.testing.assert_allclose(fine.gyro_residual_body, c_n_b @ [eps_north, 0.0, eps_down], rtol=0, atol=1e-18)
    np.testing.assert_allclose(fine.accel_residual_body, c_n_b @ [0.0, 0.0, b_down], rtol=0, atol=1e-15)


def test_fine_alignment_attitude_is_the_triad_solution_of_the_whole_record():
    rng = np.random.default_rng(7)
    c_n_b = dcm_from_euler(0.3, -0.2, 2.5)
    gyro, accel = noisy_record(c_n_b, 500, 1e-5, 1e-3, rng)
    assert rotation_angle_between(fine_alignment(gyro, accel, LAT, HEIGHT).c_n_b,
                                  coarse_alignment(gyro, accel).c_n_b) < 1e-12


def test_fine_alignment_sigma_matches_the_closed_form_and_the_monte_carlo_scatter():
    rng = np.random.default_rng(12345)
    c_n_b = dcm_from_euler(0.05, -0.1, 0.8)
    n, sigma_gyro, sigma_accel = 2000, 2e-5, 2e-3  # per sample: rad/s, m/s^2
    trials = 400
    normalised = np.empty((trials, 3))
    chi_square = np.empty(trials)
    for k in range(trials):
        gyro, accel = noisy_record(c_n_b, n, sigma_gyro, sigma_accel, rng)
        fine = fine_alignment(gyro, accel, LAT, HEIGHT)
        e = misalignment_between(c_n_b, fine.c_n_b)
        normalised[k] = e / fine.misalignment_sigma
        chi_square[k] = e @ np.linalg.solve(fine.covariance[:3, :3], e)
        if k == 0:
            level = sigma_accel / (G * math.sqrt(n))
            heading = math.hypot(sigma_gyro / OMEGA_COS_LAT, math.tan(LAT) * sigma_accel / G) / math.sqrt(n)
            # The prediction uses the record's sample covariance: 1/sqrt(2n) ~ 1.6 % scatter per axis.
            np.testing.assert_allclose(fine.misalignment_sigma, [level, level, heading], rtol=0.08)
            np.testing.assert_allclose(fine.error_sigma[0], sigma_accel / math.sqrt(n), rtol=0.08)
            np.testing.assert_allclose(fine.error_sigma[1:], sigma_gyro / math.sqrt(n), rtol=0.08)
    # 400 trials: the standard deviation of a unit normal's sample std is ~0.035, of its mean 0.05.
    np.testing.assert_allclose(normalised.std(axis=0), 1.0, atol=0.15)
    np.testing.assert_allclose(normalised.mean(axis=0), 0.0, atol=0.2)
    assert chi_square.mean() == pytest.approx(3.0, abs=0.4)


def test_heading_error_effect_is_the_rotated_earth_rate_and_leaves_accelerometers_alone():
    c_n_b = dcm_from_euler(0.1, 0.2, -0.6)
    d = 18.0 * ARCMIN
    effect = heading_error_effect(c_n_b, d, LAT, HEIGHT)
    expected_ned = OMEGA_COS_LAT * np.array([1.0 - math.cos(d), math.sin(d), 0.0])
    np.testing.assert_allclose(effect.gyro_residual_ned, expected_ned, rtol=0, atol=1e-20)
    np.testing.assert_allclose(effect.gyro_residual, c_n_b @ expected_ned, rtol=0, atol=1e-20)
    np.testing.assert_allclose(effect.accel_residual, 0.0, atol=1e-14)
    np.testing.assert_allclose(effect.gyro_residual_deg_per_hour, effect.gyro_residual / DEG_PER_HOUR)


def test_heading_error_effect_matches_the_gyro_z_shift_of_paper_table_2():
    # Table 2: an 18 arcmin azimuth deviation moves gyro Z by 0.0639, 0.0639, 0.0640 deg/h between the
    # original and compensated alignments (three runs, 4-decimal values). The latitude is not in the
    # paper; 35.7 deg (Tehran, the authors' city) is our assumption. With the INS z axis pointing East the
    # whole shift lands on gyro Z.
    z_east = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # rows: body x, y, z in N
    effect = heading_error_effect(z_east, 18.0 * ARCMIN, LAT, HEIGHT)
    for paper_shift in (0.0639, 0.0639, 0.0640):
        assert abs(effect.gyro_residual_deg_per_hour[2]) == pytest.approx(paper_shift, abs=2e-4)
    assert np.max(np.abs(effect.gyro_residual_deg_per_hour[:2])) < 2e-4


def test_alignment_with_an_east_gyro_bias_leaves_no_east_residual():
    # The heading error the alignment makes is the one whose rotated earth rate cancels the east bias
    # (to second order in the 8e-3 rad heading error).
    c_n_b = dcm_from_euler(0.0, 0.0, 0.3)
    eps_east = 0.1 * DEG_PER_HOUR
    omega_b, f_b = exact_means(c_n_b, gyro_bias_n=(0.0, eps_east, 0.0))
    fine = fine_alignment(np.tile(omega_b, (4, 1)), np.tile(f_b, (4, 1)), LAT, HEIGHT)
    effect = heading_error_effect(c_n_b, wrap(fine.heading - 0.3), LAT, HEIGHT)
    assert effect.gyro_residual_ned[1] + eps_east == pytest.approx(0.0, abs=1e-4 * eps_east)


def test_rejects_a_polar_record():
    with pytest.raises(ValueError):
        coarse_alignment(np.array([0.0, 0.0, -wgs84.OMEGA_IE]), np.array([0.0, 0.0, -G]))
