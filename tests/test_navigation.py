"""Strapdown navigation against exact static data and the textbook small-error solutions.

Reference solutions (NED, errors small, the INS at rest, attitude error psi of the computed nav frame):

- Schuler loop of the north channel: d(dv_N)/dt = b_N + g psi_E, d(psi_E)/dt = -eps_E - dv_N/(R_N + h),
  omega_s^2 = g/(R_N + h). A north accelerometer bias b gives dx_N = b/omega_s^2 (1 - cos omega_s t); an
  east gyro bias eps gives dx_N = -(R_N + h) eps (t - sin(omega_s t)/omega_s) (the east gyro tilts the
  computed frame nose-up about East, so the sensed g leaks into -North).
- Coriolis coupling of that north velocity into East: d(dv_E)/dt = 2 Omega sin(lat) dv_N - g psi_N with the
  east Schuler loop closing psi_N; for dv_N = (b/omega_s) sin(omega_s t) the resonant solution is
  dx_E = Omega sin(lat) b/omega_s^2 (sin(omega_s t)/omega_s - t cos(omega_s t)).
- Free vertical channel: d^2(dh)/dt^2 = k dh + b_up with k = -dg/dh of normal gravity, so
  dh = b_up/k (cosh(sqrt(k) t) - 1).

Neglected in these formulas: earth-rate coupling of the attitude error (relative size (Omega t)^2 ~ 5e-4
over 300 s) and the variation of gravity and radii with the displacement (~1e-6). The tolerances are 1e-3,
tighter than the brief's 1 %, because the pure-integration formulas b t^2/2 and g eps t^3/6 differ from the
Schuler solutions by 1.2 % and 0.7 % at 300 s: a navigator without transport rate must fail these tests.
"""

import math

import numpy as np
import pytest

import wgs84

from fixturegen import earth
from fixturegen.attitude import (
    dcm_from_euler,
    dcm_from_quaternion,
    quaternion_conjugate,
    quaternion_from_dcm,
    quaternion_from_rotation_vector,
    quaternion_multiply,
    coning_corrected_rotation_vectors,
    rotation_angle_between,
    sculling_corrected_velocity_increments,
    skew,
)
from fixturegen.navigation.strapdown import InitialState, navigate
from fixturegen.navigation.static_references import local_gravity, static_body_references
from fixturegen.units import DEG

LAT = 35.7 * DEG
LON = 51.4 * DEG
HEIGHT = 1200.0
ATTITUDE = dcm_from_euler(0.3, -0.4, 2.1)  # C_N^B, arbitrary so that no axis is special
DEG_PER_HOUR = DEG / 3600.0


def static_record(c_n_b, seconds, rate_hz, gyro_bias_n=(0.0, 0.0, 0.0), accel_bias_n=(0.0, 0.0, 0.0),
                  gravity=None):
    """Exact rates and specific forces of an IMU at rest, plus constant biases given in N axes."""
    omega_b, f_b = static_body_references(c_n_b, LAT, HEIGHT, gravity)
    n = int(round(seconds * rate_hz))
    gyro = np.tile(omega_b + c_n_b @ np.asarray(gyro_bias_n), (n, 1))
    accel = np.tile(f_b + c_n_b @ np.asarray(accel_bias_n), (n, 1))
    return gyro, accel, 1.0 / rate_hz


def schuler_frequency():
    g = wgs84.normal_gravity(LAT, HEIGHT)
    r_n, _ = earth.radii_of_curvature(LAT)
    return math.sqrt(g / (r_n + HEIGHT)), r_n + HEIGHT


def test_quaternion_conventions_match_the_dcm_conventions():
    rng = np.random.default_rng(3)
    for phi in [*rng.normal(size=(20, 3)), np.array([math.pi, 0.0, 0.0]), np.array([0.0, 0.0, -math.pi]),
                np.array([0.0, 1e-9, 0.0])]:
        angle = np.linalg.norm(phi)
        k = skew(phi / angle)
        rodrigues = np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * k @ k  # exp([phi x])
        q = quaternion_from_rotation_vector(phi)
        np.testing.assert_allclose(dcm_from_quaternion(q), rodrigues, atol=1e-15)
        back = quaternion_from_dcm(rodrigues)
        assert min(np.max(np.abs(back - q)), np.max(np.abs(back + q))) < 1e-14
        # q_a (x) q_b composes like C_a C_b, and the conjugate inverts.
        other = quaternion_from_rotation_vector(rng.normal(size=3))
        np.testing.assert_allclose(dcm_from_quaternion(quaternion_multiply(q, other)),
                                   rodrigues @ dcm_from_quaternion(other), atol=1e-14)
        np.testing.assert_allclose(quaternion_multiply(q, quaternion_conjugate(q)), [1.0, 0.0, 0.0, 0.0], atol=1e-15)
    # Passive elementary rotations compose heading, pitch, roll into C_N^B (docs/conventions.md).
    np.testing.assert_allclose(dcm_from_euler(0.0, 0.0, 0.3) @ [1.0, 0.0, 0.0], [math.cos(0.3), -math.sin(0.3), 0.0])


@pytest.mark.parametrize("increments", [False, True], ids=["rates", "increments"])
@pytest.mark.parametrize("hold_height", [True, False], ids=["height-held", "free-vertical"])
def test_perfect_imu_at_rest_stays_at_rest_for_300_s(increments, hold_height):
    gyro, accel, dt = static_record(ATTITUDE, 300.0, 200.0)
    if increments:
        gyro, accel = gyro * dt, accel * dt
    result = navigate(InitialState(LAT, LON, HEIGHT, ATTITUDE), gyro, accel, dt,
                      increments=increments, hold_height=hold_height)

    assert result.time[-1] == pytest.approx(300.0)
    assert np.max(np.abs(result.position_error_ned())) < 1e-6
    assert np.max(np.abs(result.v_ned)) < 1e-9
    final_c_n_b = dcm_from_quaternion(result.quaternion[-1]).T
    assert rotation_angle_between(final_c_n_b, ATTITUDE) < 1e-12


@pytest.mark.parametrize("hold_height", [True, False], ids=["height-held", "free-vertical"])
def test_steady_motion_along_a_parallel_is_reproduced_exactly(hold_height):
    # Moving East at constant speed along the parallel, with constant attitude to N, is a steady state:
    # the nav frame turns at w_in = w_ie + w_en, w_en = v_E/(R_E + h) [1, 0, -tan(lat)], and the sensed
    # specific force is f_N = -g_N + (2 w_ie + w_en) x v. Both are constant, so the exact outputs are too.
    speed = 50.0  # m/s East
    _, r_e = earth.radii_of_curvature(LAT)
    transport = speed / (r_e + HEIGHT) * np.array([1.0, 0.0, -math.tan(LAT)])
    w_ie = earth.earth_rate_ned(LAT)
    v_ned = np.array([0.0, speed, 0.0])
    f_n = -np.array([0.0, 0.0, local_gravity(LAT, HEIGHT)]) + np.cross(2.0 * w_ie + transport, v_ned)
    n, dt = 30000, 0.01
    gyro = np.tile(ATTITUDE @ (w_ie + transport), (n, 1))
    accel = np.tile(ATTITUDE @ f_n, (n, 1))
    result = navigate(InitialState(LAT, LON, HEIGHT, ATTITUDE, v_ned=tuple(v_ned)), gyro, accel, dt,
                      hold_height=hold_height)

    expected_lon = LON + speed * result.time / ((r_e + HEIGHT) * math.cos(LAT))
    metres_per_rad_east = (r_e + HEIGHT) * math.cos(LAT)
    assert np.max(np.abs(result.lon - expected_lon)) * metres_per_rad_east < 1e-6
    assert np.max(np.abs(result.delta_lat)) * r_e < 1e-6
    assert np.max(np.abs(result.height - HEIGHT)) < 1e-6
    assert np.max(np.abs(result.v_ned - v_ned)) < 1e-9
    assert rotation_angle_between(dcm_from_quaternion(result.quaternion[-1]).T, ATTITUDE) < 1e-12


def test_measured_gravity_is_used_where_the_imu_senses_it():
    measured = local_gravity(LAT, HEIGHT) + 5e-4  # a 50 mgal anomaly
    gyro, accel, dt = static_record(ATTITUDE, 100.0, 100.0, gravity=measured)
    result = navigate(InitialState(LAT, LON, HEIGHT, ATTITUDE), gyro, accel, dt, hold_height=False,
                      gravity=measured)
    assert np.max(np.abs(result.position_error_ned())) < 1e-6
    # Without it the 5e-4 m/s^2 mismatch drives the free vertical channel by ~b t^2 / 2 = 2.5 m.
    wrong = navigate(InitialState(LAT, LON, HEIGHT, ATTITUDE), gyro, accel, dt, hold_height=False)
    assert abs(wrong.position_error_ned()[-1, 2]) > 1.0


def test_north_accelerometer_bias_follows_the_schuler_solution():
    omega_s, _ = schuler_frequency()
    bias = 100e-6 * wgs84.normal_gravity(LAT, HEIGHT)  # 100 micro-g along North
    gyro, accel, dt = static_record(ATTITUDE, 300.0, 100.0, accel_bias_n=(bias, 0.0, 0.0))
    result = navigate(InitialState(LAT, LON, HEIGHT, ATTITUDE), gyro, accel, dt)
    t = result.time
    north = result.position_error_ned()[:, 0]
    expected = bias / omega_s**2 * (1.0 - np.cos(omega_s * t))
    assert expected[-1] == pytest.approx(43.57, abs=0.01)  # the size we test at
    np.testing.assert_allclose(north, expected, rtol=0, atol=1e-3 * expected[-1])


def test_north_velocity_error_couples_into_east_through_coriolis():
    omega_s, _ = schuler_frequency()
    bias = 100e-6 * wgs84.normal_gravity(LAT, HEIGHT)
    gyro, accel, dt = static_record(ATTITUDE, 300.0, 100.0, accel_bias_n=(bias, 0.0, 0.0))
    result = navigate(InitialState(LAT, LON, HEIGHT, ATTITUDE), gyro, accel, dt)
    t = result.time
    east = result.position_error_ned()[:, 1]
    omega_sin_lat = wgs84.OMEGA_IE * math.sin(LAT)
    expected = omega_sin_lat * bias / omega_s**2 * (np.sin(omega_s * t) / omega_s - t * np.cos(omega_s * t))
    # Earth-rate coupling of the attitude error adds a relative (omega_s t)^2/40-order term: 1 %.
    np.testing.assert_allclose(east, expected, rtol=0, atol=1e-2 * expected[-1])


def test_east_gyro_drift_follows_the_schuler_solution():
    omega_s, radius = schuler_frequency()
    eps = 0.01 * DEG_PER_HOUR  # along East
    gyro, accel, dt = static_record(ATTITUDE, 300.0, 100.0, gyro_bias_n=(0.0, eps, 0.0))
    result = navigate(InitialState(LAT, LON, HEIGHT, ATTITUDE), gyro, accel, dt)
    t = result.time
    north = result.position_error_ned()[:, 0]
    expected = -radius * eps * (t - np.sin(omega_s * t) / omega_s)
    assert expected[-1] == pytest.approx(-2.122, abs=0.001)
    np.testing.assert_allclose(north, expected, rtol=0, atol=1e-3 * abs(expected[-1]))


def test_free_vertical_channel_diverges_as_documented_and_hold_height_stops_it():
    up_bias = 1e-4  # m/s^2 along Up
    gyro, accel, dt = static_record(ATTITUDE, 300.0, 100.0, accel_bias_n=(0.0, 0.0, -up_bias))
    # Gravity gradient of the normal field, by a central difference over +-1 m.
    k = -(wgs84.normal_gravity(LAT, HEIGHT + 1.0) - wgs84.normal_gravity(LAT, HEIGHT - 1.0)) / 2.0
    free = navigate(InitialState(LAT, LON, HEIGHT, ATTITUDE), gyro, accel, dt, hold_height=False)
    t = free.time
    height_error = free.height - HEIGHT
    expected = up_bias / k * (np.cosh(math.sqrt(k) * t) - 1.0)
    np.testing.assert_allclose(height_error, expected, rtol=0, atol=1e-3 * expected[-1])

    held = navigate(InitialState(LAT, LON, HEIGHT, ATTITUDE), gyro, accel, dt)
    assert np.all(held.height == HEIGHT) and np.all(held.v_ned[:, 2] == 0.0)


# Classical coning: body-to-nav quaternion [cos(b/2), 0, sin(b/2) cos(Wt), sin(b/2) sin(Wt)].
CONE_HALF_ANGLE = 1.0 * DEG
CONE_RATE = 2.0 * math.pi * 5.0  # rad/s


def coning_quaternion(t):
    t = np.asarray(t, dtype=float)
    s, c = math.sin(CONE_HALF_ANGLE / 2.0), math.cos(CONE_HALF_ANGLE / 2.0)
    return np.stack([np.full_like(t, c), np.zeros_like(t), s * np.cos(CONE_RATE * t), s * np.sin(CONE_RATE * t)], -1)


def coning_body_rate(t):
    """w_nb^B = 2 vec(q* dq/dt) of coning_quaternion, worked out by hand."""
    b, w = CONE_HALF_ANGLE, CONE_RATE
    return np.array([-2.0 * w * math.sin(b / 2.0) ** 2, -w * math.sin(b) * math.sin(w * t), w * math.sin(b) * math.cos(w * t)])


def coning_increments(rate_hz, seconds):
    """Exact angle and velocity increments of the coning motion at rest on the earth.

    The coning part of the angle increment is integrated analytically; the earth-rate part
    (C_N^B(t) w_ie^N) and the specific force (-C_N^B(t) g_N) by 6-point Gauss-Legendre per interval.
    """
    dt = 1.0 / rate_hz
    n = int(round(seconds * rate_hz))
    t0 = np.arange(n) * dt
    t1 = t0 + dt
    b, w = CONE_HALF_ANGLE, CONE_RATE
    coning = np.column_stack([np.full(n, -2.0 * w * math.sin(b / 2.0) ** 2 * dt),
                              math.sin(b) * (np.cos(w * t1) - np.cos(w * t0)),
                              math.sin(b) * (np.sin(w * t1) - np.sin(w * t0))])
    nodes, weights = np.polynomial.legendre.leggauss(6)
    times = t0[:, None] + 0.5 * dt * (nodes[None, :] + 1.0)
    c_n_b = np.swapaxes(dcm_from_quaternion(coning_quaternion(times)), -1, -2)
    g_n = np.array([0.0, 0.0, local_gravity(LAT, HEIGHT)])
    earth_part = 0.5 * dt * np.einsum("k,nkij,j->ni", weights, c_n_b, earth.earth_rate_ned(LAT))
    dv = 0.5 * dt * np.einsum("k,nkij,j->ni", weights, c_n_b, -g_n)
    return coning + earth_part, dv, dt


def coning_attitude_error(rate_hz, seconds, coning):
    dtheta, dv, dt = coning_increments(rate_hz, seconds)
    result = navigate(InitialState(LAT, LON, HEIGHT, coning_quaternion(0.0)), dtheta, dv, dt,
                      increments=True, coning=coning)
    truth = dcm_from_quaternion(coning_quaternion(result.time[-1]))
    return rotation_angle_between(dcm_from_quaternion(result.quaternion[-1]), truth)


def test_coning_rate_formula_matches_the_quaternion_motion():
    for t in (0.0137, 0.25, 1.9):
        h = 1e-6
        q, dq = coning_quaternion(t), (coning_quaternion(t + h) - coning_quaternion(t - h)) / (2.0 * h)
        rate = 2.0 * (q[0] * dq[1:] - dq[0] * q[1:] - np.cross(q[1:], dq[1:]))  # 2 vec(q* dq)
        np.testing.assert_allclose(rate, coning_body_rate(t), rtol=0, atol=1e-7)


def test_coning_correction_removes_the_coning_drift():
    seconds = 20.0
    uncorrected = coning_attitude_error(200.0, seconds, coning=False)
    corrected = coning_attitude_error(200.0, seconds, coning=True)
    # First-order algorithm under coning drifts at W (1 - cos b)(1 - sin(W h)/(W h)) (Titterton & Weston).
    wh = CONE_RATE / 200.0
    textbook_drift = CONE_RATE * (1.0 - math.cos(CONE_HALF_ANGLE)) * (1.0 - math.sin(wh) / wh) * seconds
    assert uncorrected == pytest.approx(textbook_drift, rel=0.02)
    assert corrected < uncorrected / 100.0
    # The two-sample correction leaves a 4th-order error in W h: halving h divides it by ~16,
    # where the uncorrected (2nd-order) error only falls by 4.
    assert coning_attitude_error(400.0, seconds, coning=True) < corrected / 12.0
    assert coning_attitude_error(400.0, seconds, coning=False) == pytest.approx(uncorrected / 4.0, rel=0.05)


def test_rejects_bad_inputs():
    gyro, accel, dt = static_record(ATTITUDE, 1.0, 100.0)
    initial = InitialState(LAT, LON, HEIGHT, ATTITUDE)
    with pytest.raises(ValueError):
        navigate(initial, gyro, accel[:-1], dt)
    with pytest.raises(ValueError):
        navigate(initial, gyro, accel, 0.0)
    with pytest.raises(ValueError):
        navigate(InitialState(LAT, LON, HEIGHT, 2.0 * ATTITUDE), gyro, accel, dt)


# Classical sculling: angular oscillation about body x in phase with a specific force along body y.
SCULL_ANGLE, SCULL_FORCE, SCULL_RATE = 1.0 * DEG, 1.0, 2.0 * math.pi * 5.0  # rad, m/s^2, rad/s


def sculling_velocity_error(rate_hz, seconds, sculling):
    """Error of the body-frame velocity increments, chained with the exact attitude, in a fixed frame.

    Attitude C_B^I(t) is the active rotation by theta(t) = A sin(W t) about x; f_B = [0, F sin(W t), 0];
    so f_I,z = F sin(W t) sin(theta(t)) rectifies to a mean of about F A / 2 (the sculling effect).
    The exact velocity is integrated by 8-point Gauss-Legendre per interval.
    """
    dt = 1.0 / rate_hz
    n = int(round(seconds * rate_hz))
    t0 = np.arange(n) * dt
    t1 = t0 + dt
    a, f, w = SCULL_ANGLE, SCULL_FORCE, SCULL_RATE
    dtheta = np.column_stack([a * (np.sin(w * t1) - np.sin(w * t0)), np.zeros(n), np.zeros(n)])
    dv = np.column_stack([np.zeros(n), f * (np.cos(w * t0) - np.cos(w * t1)) / w, np.zeros(n)])
    increments = sculling_corrected_velocity_increments(dtheta, dv, sculling)
    theta = a * np.sin(w * t0)
    computed_z = np.sum(np.sin(theta) * increments[:, 1] + np.cos(theta) * increments[:, 2])
    nodes, weights = np.polynomial.legendre.leggauss(8)
    times = t0[:, None] + 0.5 * dt * (nodes[None, :] + 1.0)
    exact_z = np.sum(0.5 * dt * weights * f * np.sin(w * times) * np.sin(a * np.sin(w * times)))
    return computed_z - exact_z, exact_z


def test_sculling_correction_removes_the_sculling_error():
    seconds = 20.0
    uncorrected, rectified = sculling_velocity_error(200.0, seconds, sculling=False)
    corrected, _ = sculling_velocity_error(200.0, seconds, sculling=True)
    assert rectified == pytest.approx(SCULL_FORCE * SCULL_ANGLE / 2.0 * seconds, rel=1e-3)
    # Rotation-term-only algorithm: error -(F A / 2)(1 - sin(W h)/(W h)) t, the dual of the coning drift.
    wh = SCULL_RATE / 200.0
    assert uncorrected == pytest.approx(-SCULL_FORCE * SCULL_ANGLE / 2.0 * (1.0 - math.sin(wh) / wh) * seconds, rel=0.02)
    assert abs(corrected) < abs(uncorrected) / 100.0
    assert abs(sculling_velocity_error(400.0, seconds, sculling=True)[0]) < abs(corrected) / 12.0


def test_compiled_loop_is_the_interpreted_loop(monkeypatch):
    """numba compiles navigation.loop.integrate without fastmath: on a moving, free-vertical record the
    compiled navigator agrees with the same loop run by Python to rounding (1e-12 relative)."""
    from fixturegen.navigation import loop as navigation_loop

    rng = np.random.default_rng(7)
    n = 2000
    gyro = 0.05 * rng.standard_normal((n, 3))
    accel = np.array([0.5, -0.3, -9.8]) + 2.0 * rng.standard_normal((n, 3))
    initial = InitialState(LAT, LON, HEIGHT, ATTITUDE, v_ned=(20.0, -5.0, 1.0))
    kwargs = dict(hold_height=False, gravity=9.79)
    compiled = navigate(initial, gyro, accel, 0.01, **kwargs)
    monkeypatch.setattr(navigation_loop, "integrate", navigation_loop.integrate.py_func)
    monkeypatch.setattr(navigation_loop, "body_increments", navigation_loop.body_increments.py_func)
    interpreted = navigate(initial, gyro, accel, 0.01, **kwargs)
    for name in ("delta_lat", "delta_lon", "delta_height", "v_ned", "quaternion"):
        a, b = getattr(compiled, name), getattr(interpreted, name)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(b)), err_msg=name)
    assert np.max(np.abs(interpreted.delta_height)) > 1.0  # the record really moves


@pytest.mark.parametrize("coning, sculling", [(True, True), (False, True), (True, False), (False, False)])
def test_compiled_body_increments_are_the_attitude_formulas(coning, sculling):
    """navigation.loop.body_increments (one compiled pass) against the vectorised formulas of
    fixturegen.attitude: coning-corrected rotation vectors and their quaternions, sculling-corrected
    velocity increments, to rounding, from tiny angles (1e-9 rad) to large ones (0.3 rad)."""
    from fixturegen.navigation.loop import body_increments

    rng = np.random.default_rng(5)
    scale = 10.0 ** rng.uniform(-9.0, -0.5, (400, 1))
    dtheta, dv = scale * rng.standard_normal((400, 3)), 0.1 * rng.standard_normal((400, 3))
    steps, dv_body = body_increments(dtheta, dv, coning, sculling)
    phi = coning_corrected_rotation_vectors(dtheta, coning)
    q = quaternion_from_rotation_vector(phi)
    angle = np.linalg.norm(phi, axis=1)
    np.testing.assert_allclose(steps[:, 1:], q[:, 1:], rtol=1e-14, atol=0.0)
    # cos(|phi|/2) - 1, without the cancellation of forming it from the cosine: -2 sin^2(|phi|/4).
    np.testing.assert_allclose(steps[:, 0], -2.0 * np.sin(angle / 4.0) ** 2, rtol=1e-14, atol=0.0)
    np.testing.assert_allclose(steps[:, 0] + 1.0, q[:, 0], rtol=0.0, atol=2e-16)
    np.testing.assert_allclose(dv_body, sculling_corrected_velocity_increments(dtheta, dv, sculling), rtol=1e-14, atol=1e-17)
