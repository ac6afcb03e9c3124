"""What the plan and model observe of the fixture; compensated vs uncompensated; joint estimation."""

import numpy as np
import pytest

from fixturegen.calibration.estimator import TRIADS, CalibrationModel, calibrate, parameter_vector
from fixturegen.attitude import skew
from fixturegen.calibration.observability import analyse, bins_from_segments, estimate_jointly, rotation_vector
from fixturegen.units import ARCSEC

from .synthetic import INDUSTRIAL_NOISE, plan_for, simulate_segments, station_functions, typical_truth

FULL = CalibrationModel(accelerometer_K2=True, gyroscope_G=True)
LOWER = CalibrationModel(accelerometer_K="lower", accelerometer_K2=True, gyroscope_G=True)
FS = 50.0


def short_plan(name):
    return plan_for(name, dwell=20.0, rate_deg_s=20.0, turns=1)


def correction_matrix(functions, parameters):
    """C_B^X at the given deviations (numeric)."""
    fixture = functions.derivation.fixture
    values = dict(zip(functions.parameter_symbols[:-1], parameters[:-1]))
    return np.array(fixture.C_B_X.subs(values).evalf(), dtype=float)


def coefficient_block(vector, model, triad, block):
    """The 3x3 K (or G) of a coefficient vector in the estimator's order, unestimated entries zero."""
    out = np.zeros((3, 3))
    offset = 1 if block == "K" else 4
    for value, (i, j) in zip(vector, model.parameter_entries(triad)):
        if offset <= j < offset + 3:
            out[i, j - offset] = value
    return out


def test_casadi_references_equal_numpy():
    functions = station_functions("special45")
    rng = np.random.default_rng(0)
    function = functions.casadi_function()
    for _ in range(5):
        tilt, index, tilt_rate, index_rate = rng.uniform(-3, 3, 4)
        p = functions.measured + rng.normal(0, 1e-2, functions.measured.size)
        f, w = function(tilt, index, tilt_rate, index_rate, p)
        f_np, w_np = functions.references(tilt, index, tilt_rate, index_rate, p)
        np.testing.assert_allclose(np.asarray(f).ravel(), f_np, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(np.asarray(w).ravel(), w_np, rtol=1e-13, atol=1e-17)


def test_rotation_vector_of_an_elementary_rotation():
    angle = 0.3
    Rx = np.array([[1, 0, 0], [0, np.cos(angle), np.sin(angle)], [0, -np.sin(angle), np.cos(angle)]])
    np.testing.assert_allclose(rotation_vector(Rx), [angle, 0, 0], atol=1e-15)
    small = 1e-4 * np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(rotation_vector(np.eye(3) - skew(small)), small, rtol=1e-7)


@pytest.mark.parametrize("station", ["flat", "special45"])
def test_full_K_absorbs_the_fixture_rotation_as_minus_phi_cross(station):
    functions = station_functions(station)
    segments = simulate_segments(functions, short_plan(station), typical_truth(), None, FS, np.random.default_rng(0))
    report = analyse(functions, bins_from_segments(segments), FULL, INDUSTRIAL_NOISE)
    deviations = functions.parameter_names[:-1]
    assert report.rank == report.absorption.shape[0] + functions.measured.size - len(deviations)
    for k, name in enumerate(deviations):
        finding = report.findings[k]
        assert finding.verdict == "absorbed" and not np.isfinite(finding.crb_sigma), name
        # The absorbing change of K per radian of the deviation is -[dphi x], dphi the body rotation a
        # unit change of the deviation makes at the analysis point: C(p + h) C(p)^T = exp(-[h dphi x]).
        step = np.zeros_like(functions.measured)
        step[k] = 1e-6
        base = functions.measured
        increment = correction_matrix(functions, base + step) @ correction_matrix(functions, base - step).T
        dphi = rotation_vector(increment) / 2e-6
        for triad in TRIADS:
            rows = slice(0, 15) if triad == "accelerometer" else slice(15, 36)
            K = coefficient_block(report.absorption[rows, k], FULL, triad, "K")
            np.testing.assert_allclose(K, -skew(dphi), atol=1e-6 * np.abs(dphi).max())
    assert "absorb" in report.text() and report.null_directions
    azimuth = report.findings[-1]
    assert azimuth.name == "A" and azimuth.verdict != "absorbed" and azimuth.absorbed_fraction < 0.5


@pytest.mark.parametrize("station", ["flat", "special45"])
def test_lower_triangular_K_observes_the_deviations(station):
    functions = station_functions(station)
    segments = simulate_segments(functions, short_plan(station), typical_truth(), None, FS, np.random.default_rng(0))
    report = analyse(functions, bins_from_segments(segments), LOWER, INDUSTRIAL_NOISE)
    assert report.rank == report.absorption.shape[0] + functions.measured.size
    for finding in report.findings[:-1]:
        assert finding.verdict == "observable" and finding.crb_sigma < 5 * ARCSEC, finding


@pytest.mark.parametrize("station,model", [("flat", FULL), ("special45", FULL), ("flat", LOWER), ("special45", LOWER)])
def test_uncompensated_bias_is_the_predicted_one(station, model):
    """Acceptance 2: the flat fixture's 2 deg azimuth deviation, special45's measured 90.268 / 45.012 deg.
    Compensated: every coefficient within 4 sigma of the truth. Uncompensated: the coefficients move by
    the identifiability report's prediction, and for a full K the misalignments by -[phi x]."""
    functions = station_functions(station)
    truth = typical_truth(accelerometer_lower=model.accelerometer_K == "lower")
    true_parameters = functions.measured
    uncompensated = functions.parameters(compensated=False)
    rng_seed = 17
    compensated_data = simulate_segments(functions, short_plan(station), truth, INDUSTRIAL_NOISE, FS,
                                         np.random.default_rng(rng_seed))
    uncompensated_data = simulate_segments(functions, short_plan(station), truth, INDUSTRIAL_NOISE, FS,
                                           np.random.default_rng(rng_seed), used_parameters=uncompensated)
    compensated_result = calibrate(compensated_data, model, INDUSTRIAL_NOISE)
    uncompensated_result = calibrate(uncompensated_data, model, INDUSTRIAL_NOISE)
    report = analyse(functions, bins_from_segments(compensated_data), model, INDUSTRIAL_NOISE)
    predicted = report.predicted_bias(true_parameters, uncompensated, coefficients=compensated_result.imu_model())
    phi = rotation_vector(correction_matrix(functions, true_parameters))
    for triad in TRIADS:
        sigma = compensated_result.solutions[triad].sigma
        true_vector = parameter_vector(truth, model, triad)
        assert np.all(np.abs(compensated_result.solutions[triad].values - true_vector) < 4 * sigma), triad
        observed = uncompensated_result.solutions[triad].values - true_vector
        np.testing.assert_array_less(np.abs(observed - predicted[triad]), 4 * sigma)
        # Same noise in both runs: the difference of the two calibrations is the prediction almost exactly
        # when the deviation is absorbed; when it is not, the leftover reference error meets the noise
        # through different regressors, which leaves a fraction of a sigma.
        difference = uncompensated_result.solutions[triad].values - compensated_result.solutions[triad].values
        tolerance = 0.1 if model.accelerometer_K == "full" else 1.5
        np.testing.assert_array_less(np.abs(difference - predicted[triad]), tolerance * sigma)
        # The bias is large (hundreds of sigma) -- the test could not pass by accident.
        assert np.max(np.abs(predicted[triad]) / sigma) > 50
        K_form = model.accelerometer_K if triad == "accelerometer" else model.gyroscope_K
        if K_form == "full":
            K_bias = coefficient_block(observed, model, triad, "K")
            skew_part = (K_bias - K_bias.T) / 2
            # Misalignments: -[phi x] to first order in phi (phi ~ 2 deg: 1e-3 relative second order).
            np.testing.assert_allclose(skew_part, -skew(phi), atol=0.002 * np.abs(phi).max() + 4 * sigma.max())
            # Nothing else moves but the scale/misalignment block (and G by G [phi x], second order).
            assert np.all(np.abs(observed[:3]) < 4 * sigma[:3]), "biases must not absorb a rotation"
    rms_c, rms_u = compensated_result.residual_rms(), uncompensated_result.residual_rms()
    if model.accelerometer_K == "full":
        # Absorbed: the residuals do not change (the paper's "actualizes, not reduces").
        np.testing.assert_allclose(rms_u["accelerometer"], rms_c["accelerometer"], rtol=1e-3)
    else:
        # Observable: the uncompensated accelerometer residuals grow far beyond the noise.
        assert np.max(rms_u["accelerometer"] / rms_c["accelerometer"]) > 3


def test_joint_estimation_recovers_the_deviations_with_a_tied_body_frame():
    functions = station_functions("special45")
    truth = typical_truth(accelerometer_lower=True)
    # The fixture's truth differs from its measurement by ~3 measurement sigmas in each deviation.
    true_parameters = functions.measured + np.array([20.0, -25.0, 0.0]) * ARCSEC
    segments = simulate_segments(functions, short_plan("special45"), truth, INDUSTRIAL_NOISE, FS,
                                 np.random.default_rng(31), true_parameters=true_parameters,
                                 used_parameters=functions.measured)
    joint = estimate_jointly(segments, functions, LOWER, INDUSTRIAL_NOISE)
    error = (joint.parameters - true_parameters) / joint.parameter_sigma
    assert np.all(np.abs(error[:2]) < 4), error
    assert np.all(joint.parameter_sigma[:2] < 0.3 * joint.prior_sigma[:2])  # the data, not the prior
    for triad in TRIADS:
        coefficient_error = (joint.coefficients[triad] - parameter_vector(truth, LOWER, triad)) / joint.coefficient_sigma[triad]
        assert np.all(np.abs(coefficient_error) < 4), triad
    # The linear calibration at the (wrong) measured deviations is biased; the joint one is not.
    linear = calibrate(segments, LOWER, INDUSTRIAL_NOISE).solutions["accelerometer"]
    linear_error = (linear.values - parameter_vector(truth, LOWER, "accelerometer")) / linear.sigma
    assert np.max(np.abs(linear_error)) > 6
    assert joint.data_cost < 1.2 * joint.degrees_of_freedom


def test_joint_estimation_keeps_the_prior_where_deviations_are_absorbed():
    functions = station_functions("flat")
    segments = simulate_segments(functions, short_plan("flat"), typical_truth(), INDUSTRIAL_NOISE, FS,
                                 np.random.default_rng(32))
    joint = estimate_jointly(segments, functions, FULL, INDUSTRIAL_NOISE)
    # alpha: no information in the data, the posterior is the prior.
    np.testing.assert_allclose(joint.parameter_sigma[0], joint.prior_sigma[0], rtol=1e-3)
    np.testing.assert_allclose(joint.parameters[0], joint.prior[0], atol=1e-3 * joint.prior_sigma[0])
