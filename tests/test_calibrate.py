"""The estimator: sufficient statistics = stacked least squares, Cramer-Rao efficiency, apply."""

from pathlib import Path

import numpy as np
import pytest

from oracles import stacked_lstsq
from fixturegen.calibration.estimator import (TRIADS, CalibrationError, CalibrationModel, accumulate, calibrate,
                                  parameter_vector, regressors, solve)

from .synthetic import (INDUSTRIAL_NOISE, PlannedTest, StatisticsSimulator, plan_for, simulate_segments,
                        station_functions, typical_truth)

FULL = CalibrationModel(accelerometer_K2=True, gyroscope_G=True)
FS_SAMPLES = 50.0  # per-sample tests: a low rate keeps them fast; the estimator does not care


def short_plan(name):
    return plan_for(name, dwell=20.0, rate_deg_s=20.0, turns=1)


@pytest.mark.parametrize("station", ["flat", "special45"])
def test_sufficient_statistics_equal_stacked_lstsq(station):
    functions = station_functions(station)
    segments = simulate_segments(functions, short_plan(station), typical_truth(), INDUSTRIAL_NOISE, FS_SAMPLES,
                                 np.random.default_rng(11))
    # Small blocks: the accumulation is then many partial sums, as in a streaming accumulator.
    result = solve([accumulate(s, block=977) for s in segments], FULL, INDUSTRIAL_NOISE)
    naive = stacked_lstsq(segments, FULL, INDUSTRIAL_NOISE)
    for triad in TRIADS:
        values = result.solutions[triad].values
        np.testing.assert_allclose(values, naive[triad], rtol=1e-9, atol=1e-9 * np.max(np.abs(naive[triad])))


@pytest.mark.parametrize("station", ["flat", "special45"])
def test_every_coefficient_within_4_sigma_of_truth(station):
    functions = station_functions(station)
    truth = typical_truth()
    segments = simulate_segments(functions, short_plan(station), truth, INDUSTRIAL_NOISE, FS_SAMPLES,
                                 np.random.default_rng(5))
    for noise in (INDUSTRIAL_NOISE, None):  # given densities, and densities from the residuals
        result = calibrate(segments, FULL, noise)
        for triad in TRIADS:
            solution = result.solutions[triad]
            error = (solution.values - parameter_vector(truth, FULL, triad)) / solution.sigma
            assert np.all(np.abs(error) < 4), (triad, dict(zip(solution.names, np.round(error, 2))))


def test_noise_density_from_residuals_matches_truth():
    functions = station_functions("special45")
    segments = simulate_segments(functions, short_plan("special45"), typical_truth(), INDUSTRIAL_NOISE, FS_SAMPLES,
                                 np.random.default_rng(8))
    result = calibrate(segments, FULL)
    for triad in TRIADS:
        ratio = result.solutions[triad].noise_density / INDUSTRIAL_NOISE.density(triad)
        # ~31000 samples per axis: the variance estimate is good to ~1%.
        np.testing.assert_allclose(ratio, 1.0, atol=0.03)


@pytest.mark.parametrize("station", ["flat", "special45"])
def test_monte_carlo_reaches_predicted_sigma(station):
    """Acceptance 1: over 200 seeds the spread of every coefficient is its predicted sigma within 20%."""
    functions = station_functions(station)
    truth = typical_truth()
    plan = plan_for(station, dwell=60.0, rate_deg_s=10.0, turns=2)
    simulator = StatisticsSimulator(functions, plan, truth, INDUSTRIAL_NOISE, fs=100.0)
    rng = np.random.default_rng(2024)
    seeds = 200
    estimates = {triad: [] for triad in TRIADS}
    for _ in range(seeds):
        result = solve(simulator.draw(rng), FULL, INDUSTRIAL_NOISE)
        for triad in TRIADS:
            estimates[triad].append(result.solutions[triad].values)
    for triad in TRIADS:
        predicted = result.solutions[triad].sigma  # same plan and weights every seed: same covariance
        values = np.array(estimates[triad])
        spread = values.std(axis=0, ddof=1)
        ratio = spread / predicted
        names = result.solutions[triad].names
        assert np.all(np.abs(ratio - 1) < 0.2), (triad, dict(zip(names, np.round(ratio, 3))))
        bias = (values.mean(axis=0) - parameter_vector(truth, FULL, triad)) / (predicted / np.sqrt(seeds))
        assert np.all(np.abs(bias) < 4), (triad, dict(zip(names, np.round(bias, 2))))


def test_fast_statistics_have_the_per_sample_distribution():
    """The Monte Carlo generator draws the noise sums with their exact law: its residual noise estimate
    averages to the true density (a check of S_ee, which the weighted solution alone does not use)."""
    functions = station_functions("flat")
    simulator = StatisticsSimulator(functions, short_plan("flat"), typical_truth(), INDUSTRIAL_NOISE, FS_SAMPLES)
    rng = np.random.default_rng(3)
    densities = np.array([[solve(simulator.draw(rng), FULL).solutions[t].noise_density for t in TRIADS]
                          for _ in range(50)])
    expected = np.array([INDUSTRIAL_NOISE.accelerometer, INDUSTRIAL_NOISE.gyroscope])
    np.testing.assert_allclose(densities.mean(axis=0) / expected, 1.0, atol=0.005)


def test_apply_turns_raw_outputs_into_references():
    """Acceptance 3: the calibrated model's `apply` reproduces the references within the noise."""
    functions = station_functions("special45")
    truth = typical_truth()
    segments = simulate_segments(functions, short_plan("special45"), truth, INDUSTRIAL_NOISE, FS_SAMPLES,
                                 np.random.default_rng(21))
    estimated = calibrate(segments, FULL, INDUSTRIAL_NOISE).imu_model()
    per_sample = {"accelerometer": INDUSTRIAL_NOISE.accelerometer * np.sqrt(FS_SAMPLES),
                  "gyroscope": INDUSTRIAL_NOISE.gyroscope * np.sqrt(FS_SAMPLES)}
    squares = {t: 0.0 for t in TRIADS}
    count = 0
    for segment in segments:
        f, w = estimated.apply(segment.acc, segment.gyr)
        errors = {"accelerometer": f - segment.f_ref, "gyroscope": w - segment.w_ref}
        raw = {"accelerometer": segment.acc - segment.f_ref, "gyroscope": segment.gyr - segment.w_ref}
        duration = segment.time[-1] + segment.time[1]
        for triad in TRIADS:
            mean_sigma = INDUSTRIAL_NOISE.density(triad) / np.sqrt(duration)
            # Test means: noise of the mean plus the (smaller) estimation error of the coefficients.
            assert np.all(np.abs(errors[triad].mean(axis=0)) < 5 * mean_sigma), (segment.test_id, triad)
            squares[triad] = squares[triad] + (errors[triad] ** 2).sum(axis=0)
        count += segment.time.shape[0]
        # Uncalibrated the same means are far outside the noise (the test can fail).
        assert np.any(np.abs(raw["accelerometer"].mean(axis=0)) > 20 * INDUSTRIAL_NOISE.accelerometer / np.sqrt(duration))
    for triad in TRIADS:
        np.testing.assert_allclose(np.sqrt(squares[triad] / count) / per_sample[triad], 1.0, atol=0.03)


def test_residuals_and_mean_absolute_error_from_the_samples():
    """Per-test residual means and RMS from the sums equal those computed sample by sample."""
    functions = station_functions("flat")
    segments = simulate_segments(functions, short_plan("flat"), typical_truth(), INDUSTRIAL_NOISE, FS_SAMPLES,
                                 np.random.default_rng(4))
    result = calibrate(segments, FULL, INDUSTRIAL_NOISE)
    model = result.imu_model()
    means = []
    for segment, residual in zip(segments, result.residuals):
        assert residual.test_id == segment.test_id
        direct = {"accelerometer": segment.acc - model.accelerometer.forward(segment.f_ref),
                  "gyroscope": segment.gyr - model.gyroscope.forward(segment.w_ref, segment.f_ref)}
        for triad in TRIADS:
            np.testing.assert_allclose(residual.mean[triad], direct[triad].mean(axis=0), rtol=1e-6,
                                       atol=1e-9 * np.abs(direct[triad]).max())
            np.testing.assert_allclose(residual.rms[triad], np.sqrt((direct[triad] ** 2).mean(axis=0)), rtol=1e-6)
        means.append(np.abs(direct["gyroscope"].mean(axis=0)))
    np.testing.assert_allclose(result.mean_absolute_error()["gyroscope"], np.mean(means, axis=0), rtol=1e-6)


def test_lower_triangular_accelerometer_model():
    functions = station_functions("flat")
    truth = typical_truth(accelerometer_lower=True)
    model = CalibrationModel(accelerometer_K="lower", accelerometer_K2=True, gyroscope_G=True)
    segments = simulate_segments(functions, short_plan("flat"), truth, INDUSTRIAL_NOISE, FS_SAMPLES,
                                 np.random.default_rng(9))
    result = calibrate(segments, model, INDUSTRIAL_NOISE)
    solution = result.solutions["accelerometer"]
    assert len(solution.names) == 3 + 6 + 3 and "K_xy" not in solution.names
    error = (solution.values - parameter_vector(truth, model, "accelerometer")) / solution.sigma
    assert np.all(np.abs(error) < 4)
    assert np.all(np.triu(result.imu_model().accelerometer.K, 1) == 0)


def test_a_plan_that_cannot_separate_coefficients_says_which():
    functions = station_functions("flat")
    # Only tilt 0 and 180 deg at index 0: the force is always along body x, so no sensor axis can separate
    # its bias, its x-coefficients and K2 (f_x^2 = g^2 in both), nor see y or z at all; the error must say so.
    plan = [PlannedTest(0, "static", None, 0.0, 0.0, 0.0, 10.0), PlannedTest(1, "static", None, np.pi, 0.0, 0.0, 10.0)]
    segments = simulate_segments(functions, plan, typical_truth(), INDUSTRIAL_NOISE, FS_SAMPLES,
                                 np.random.default_rng(1))
    with pytest.raises(CalibrationError, match="not observable|no test excites"):
        calibrate(segments, FULL, INDUSTRIAL_NOISE)


def test_regressors_layout():
    f = np.array([[1.0, 2.0, 3.0]])
    w = np.array([[0.1, 0.2, 0.3]])
    np.testing.assert_array_equal(regressors("accelerometer", f, w), [[1, 1, 2, 3, 1, 4, 9]])
    np.testing.assert_array_equal(regressors("gyroscope", f, w), [[1, 0.1, 0.2, 0.3, 1, 2, 3]])
    assert FULL.parameter_names("accelerometer")[:4] == ["bias_x", "bias_y", "bias_z", "K_xx"]
    assert FULL.parameter_names("gyroscope")[-1] == "G_zz" and len(FULL.parameter_names("gyroscope")) == 21


def test_calibration_json_and_report(tmp_path):
    import json

    from fixturegen.calibration.imu_model import ImuModel
    from fixturegen.calibration.report import write_calibration_json, write_report

    functions = station_functions("flat")
    segments = simulate_segments(functions, short_plan("flat"), typical_truth(), INDUSTRIAL_NOISE, FS_SAMPLES,
                                 np.random.default_rng(6))
    result = calibrate(segments, FULL)
    hashes = {"station": "a" * 64, "plan": "b" * 64, "recording": "c" * 64}
    write_calibration_json(tmp_path / "calibration.json", result, hashes, compensation=True)
    document = json.loads((tmp_path / "calibration.json").read_text())
    assert document["hashes"] == hashes and document["schema"] == "fixturegen.calibration/1"
    loaded = ImuModel.from_dict(document)
    np.testing.assert_array_equal(loaded.gyroscope.G, result.imu_model().gyroscope.G)
    np.testing.assert_array_equal(loaded.accelerometer.K2, result.imu_model().accelerometer.K2)
    assert np.array(document["accelerometer"]["sigma"]["K"]).shape == (3, 3)
    assert document["gyroscope"]["sigma"]["bias"] == result.solutions["gyroscope"].sigma[:3].tolist()
    assert len(document["residuals"]) == len(segments)
    path = write_report(tmp_path, result, hashes, compensation=True)
    text = path.read_text()
    assert "| accelerometer | K_xy |" in text and "deg/h" in text and "Table 1" in text
    for triad in TRIADS:  # the report shows its SVG plots (their content: tests/test_svg_plot.py)
        assert f"![residuals_{triad}](residuals_{triad}.svg)" in text
        assert (tmp_path / f"residuals_{triad}.svg").read_text().startswith("<?xml")


def test_cli_simulate_then_calibrate_end_to_end(tmp_path):
    """`fixturegen simulate` then `fixturegen calibrate` on a shipped plan and truth, as a user runs them:
    calibration.json holds every coefficient within 4 sigma of the simulated truth, with hashes, and
    the report has the Table-1 comparison, the identifiability and the joint estimation sections."""
    import json

    from fixturegen.cli.main import main

    root = Path(__file__).resolve().parents[1]
    plan = root / "fixtures" / "plans" / "standard_special45.yaml"
    sim, out = tmp_path / "sim", tmp_path / "out"
    # White noise only: with bias instability the test means scatter more than white noise predicts.
    text = (root / "fixtures" / "truth" / "paper_special45.yaml").read_text()
    truth_file = tmp_path / "truth.yaml"
    truth_file.write_text("\n".join(line for line in text.splitlines() if "bias_instability" not in line) + "\n")
    assert main(["simulate", str(plan), "--truth", str(truth_file), "--out", str(sim), "--seed", "5"]) == 0
    status = main(["calibrate", str(plan), str(sim / "recording.npz"), "--G", "--estimate-deviations",
                   "--out", str(out)])
    assert status == 0
    document = json.loads((out / "calibration.json").read_text())
    truth = json.loads((sim / "truth.json").read_text())["imu"]
    assert document["compensation"] is True and document["model"]["gyroscope_G"] == "full"
    assert len(document["hashes"]["recording"]) == 64
    assert document["joint"]["parameter_names"] == ["alpha2", "alpha3", "A"]
    for triad in ("accelerometer", "gyroscope"):
        for key in ("bias", "K") + (("G",) if triad == "gyroscope" else ()):
            estimate = np.array(document[triad][key])
            sigma = np.array(document[triad]["sigma"][key])
            true = np.array(truth[triad][key])
            assert np.all(np.abs(estimate - true) <= 4 * sigma + 1e-15), (triad, key, (estimate - true) / sigma)
    report = (out / "report.md").read_text()
    assert "Original (uncompensated)" in report and "## Identifiability" in report and "## Joint estimation" in report




def test_bias_instability_scales_the_sigmas_to_the_observed_scatter(tmp_path):
    """With bias instability the test means scatter more than white noise predicts: the estimator
    says so, scales the sigmas (coefficients unchanged), and the truth is then within 4 sigma,
    where the white-noise sigmas alone would have claimed more precision than the data hold."""
    import json

    from fixturegen.cli.main import main

    root = Path(__file__).resolve().parents[1]
    plan = root / "fixtures" / "plans" / "standard_special45.yaml"
    sim, out = tmp_path / "sim", tmp_path / "out"
    assert main(["simulate", str(plan), "--truth", str(root / "fixtures" / "truth" / "paper_special45.yaml"),
                 "--out", str(sim), "--seed", "1"]) == 0
    assert main(["calibrate", str(plan), str(sim / "recording.npz"), "--G", "--out", str(out)]) == 0
    document = json.loads((out / "calibration.json").read_text())
    truth = json.loads((sim / "truth.json").read_text())["imu"]
    scales = np.array(document["accelerometer"]["sigma_scale"])
    assert np.all(scales >= 1.0) and scales.max() > 1.3
    scaled, white = [], []
    for triad in ("accelerometer", "gyroscope"):
        for key in ("bias", "K"):
            error = np.array(document[triad][key]) - np.array(truth[triad][key])
            sigma = np.array(document[triad]["sigma"][key]).reshape(error.shape)
            scaled += list((error / sigma).ravel())
            white += list((error / np.array(document[triad]["white_sigma"][key]).reshape(error.shape)).ravel())
    # Normalised errors: their RMS should be about 1 with honest sigmas (24 coefficients).
    rms_scaled, rms_white = np.sqrt(np.mean(np.square(scaled))), np.sqrt(np.mean(np.square(white)))
    assert max(np.abs(scaled)) <= 4.0
    assert rms_white > 1.4 and 0.6 < rms_scaled < 1.4
    assert "scaled by the Birge ratio" in (out / "report.md").read_text()
