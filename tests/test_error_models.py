"""The error-model options: K none / scale / lower / symmetric / full, G none / diagonal / full, and the
refusal of coefficients a plan cannot determine."""

import numpy as np
import pytest

from oracles import stacked_lstsq
from fixturegen.calibration.estimator import (TRIADS, CalibrationError, CalibrationModel, accumulate, calibrate,
                                  parameter_vector, solve, undetermined)
from fixturegen.calibration.imu_model import AccelerometerModel, GyroModel, ImuModel

from .synthetic import (INDUSTRIAL_NOISE, PlannedTest, StatisticsSimulator, plan_for, simulate_segments,
                        station_functions, typical_truth)

FS = 50.0
SYMMETRIC = CalibrationModel(accelerometer_K="symmetric", gyroscope_K="symmetric")


def symmetric_truth() -> ImuModel:
    truth = typical_truth(with_K2=False, with_G=False)
    acc, gyr = truth.accelerometer, truth.gyroscope
    return ImuModel(AccelerometerModel(acc.bias, (acc.K + acc.K.T) / 2), GyroModel(gyr.bias, (gyr.K + gyr.K.T) / 2))


def short_plan():
    return plan_for("flat", dwell=20.0, rate_deg_s=20.0, turns=1)


def test_parameter_names_of_each_form():
    names = {form: CalibrationModel(accelerometer_K=form).parameter_names("accelerometer")
             for form in ("none", "scale", "lower", "symmetric", "full")}
    bias = ["bias_x", "bias_y", "bias_z"]
    assert names["none"] == bias
    assert names["scale"] == bias + ["K_xx", "K_yy", "K_zz"]
    assert names["lower"] == bias + ["K_xx", "K_yx", "K_yy", "K_zx", "K_zy", "K_zz"]
    assert names["symmetric"] == bias + ["K_xx", "K_xy", "K_xz", "K_yy", "K_yz", "K_zz"]
    assert len(names["full"]) == 12
    gyro = {form: CalibrationModel(gyroscope_K="none", gyroscope_G=form).parameter_names("gyroscope")
            for form in ("none", "diagonal", "full")}
    assert gyro["diagonal"] == bias + ["G_xx", "G_yy", "G_zz"]
    assert gyro["full"][3:] == [f"G_{i}{j}" for i in "xyz" for j in "xyz"] and gyro["none"] == bias


def test_symmetric_basis_gives_a_symmetric_K():
    model = CalibrationModel(accelerometer_K="symmetric")
    values = np.random.default_rng(0).standard_normal(len(model.parameter_names("accelerometer")))
    theta = (model.basis("accelerometer") @ values).reshape(3, 7)
    np.testing.assert_array_equal(theta[:, 1:4], theta[:, 1:4].T)
    assert np.count_nonzero(theta[:, 4:]) == 0 and np.all(theta[:, 0] == values[:3])


def test_boolean_G_is_read_as_none_or_full_and_bad_forms_are_named():
    assert CalibrationModel(gyroscope_G=True).gyroscope_G == "full"
    assert CalibrationModel(gyroscope_G=False).gyroscope_G == "none"
    with pytest.raises(CalibrationError, match="gyroscope_G must be one of none, diagonal, full, got 'diag'"):
        CalibrationModel(gyroscope_G="diag")
    with pytest.raises(CalibrationError, match="gyroscope_K must be one of none, scale, lower, symmetric, full"):
        CalibrationModel(gyroscope_K="upper")


def test_symmetric_K_equals_stacked_least_squares_and_recovers_the_truth():
    """The coupled normal equations (one coefficient K_ij = K_ji in two sensor axes' equations) against
    numpy lstsq of every sample's rows of all three axes; and the estimate within 4 sigma of the truth."""
    truth = symmetric_truth()
    segments = simulate_segments(station_functions("flat"), short_plan(), truth, INDUSTRIAL_NOISE, FS,
                                 np.random.default_rng(1))
    result = solve([accumulate(s, block=501) for s in segments], SYMMETRIC, INDUSTRIAL_NOISE)
    naive = stacked_lstsq(segments, SYMMETRIC, INDUSTRIAL_NOISE)
    for triad in TRIADS:
        solution = result.solutions[triad]
        np.testing.assert_allclose(solution.values, naive[triad], rtol=1e-8, atol=1e-9 * np.abs(naive[triad]).max())
        error = (solution.values - parameter_vector(truth, SYMMETRIC, triad)) / solution.sigma
        assert np.all(np.abs(error) < 4), (triad, dict(zip(solution.names, np.round(error, 2))))
    K = result.imu_model().gyroscope.K
    np.testing.assert_array_equal(K, K.T)


def test_symmetric_K_sigmas_match_a_monte_carlo():
    """The covariance of the coupled solve: spread over 150 seeds within 25 % of the predicted sigma."""
    simulator = StatisticsSimulator(station_functions("flat"), plan_for("flat", 30.0, 10.0, 1), symmetric_truth(),
                                    INDUSTRIAL_NOISE, 100.0)
    rng = np.random.default_rng(77)
    draws = {triad: [] for triad in TRIADS}
    for _ in range(150):
        result = solve(simulator.draw(rng), SYMMETRIC, INDUSTRIAL_NOISE)
        for triad in TRIADS:
            draws[triad].append(result.solutions[triad].values)
    for triad in TRIADS:
        ratio = np.std(draws[triad], axis=0, ddof=1) / result.solutions[triad].sigma
        assert np.all(np.abs(ratio - 1) < 0.25), (triad, np.round(ratio, 3))


@pytest.mark.parametrize("k_form", ["none", "scale"])
def test_restricted_K_recovers_a_truth_of_that_form(k_form):
    truth = typical_truth(with_K2=False, with_G=False)
    keep = (lambda K: np.zeros((3, 3))) if k_form == "none" else (lambda K: np.diag(np.diag(K)))
    truth = ImuModel(AccelerometerModel(truth.accelerometer.bias, keep(truth.accelerometer.K)),
                     GyroModel(truth.gyroscope.bias, keep(truth.gyroscope.K)))
    model = CalibrationModel(accelerometer_K=k_form, gyroscope_K=k_form)
    segments = simulate_segments(station_functions("flat"), short_plan(), truth, INDUSTRIAL_NOISE, FS,
                                 np.random.default_rng(5))
    result = calibrate(segments, model, INDUSTRIAL_NOISE)
    for triad in TRIADS:
        solution = result.solutions[triad]
        assert np.all(np.abs(solution.values - parameter_vector(truth, model, triad)) < 4 * solution.sigma)
    K = result.imu_model().accelerometer.K
    assert np.all(K - np.diag(np.diag(K)) == 0)


def test_diagonal_G_recovers_a_diagonal_truth():
    truth = typical_truth(with_K2=False)
    truth.gyroscope.G = np.diag(np.diag(truth.gyroscope.G)) * 20  # large enough to see in a short plan
    model = CalibrationModel(gyroscope_G="diagonal")
    segments = simulate_segments(station_functions("flat"), short_plan(), truth, INDUSTRIAL_NOISE, FS,
                                 np.random.default_rng(6))
    solution = calibrate(segments, model, INDUSTRIAL_NOISE).solutions["gyroscope"]
    error = (solution.values - parameter_vector(truth, model, "gyroscope")) / solution.sigma
    assert solution.names[-3:] == ["G_xx", "G_yy", "G_zz"] and np.all(np.abs(error) < 4)
    assert np.all(np.abs(solution.values[-3:]) > 5 * solution.sigma[-3:])  # it does see them


def statics_only_segments(seed=1):
    """16 one-second static positions: the gyros see only the earth rate (15 deg/h), so a gyro K is not
    determined (sigma ~0.1 with industrial noise), the accelerometer K and both biases are."""
    statics = [t for t in plan_for("flat", dwell=1.0) if t.type == "static"]
    return simulate_segments(station_functions("flat"), statics, typical_truth(with_K2=False, with_G=False),
                             INDUSTRIAL_NOISE, 200.0, np.random.default_rng(seed))


def test_a_coefficient_the_plan_cannot_determine_is_refused_by_name_unless_forced():
    segments = statics_only_segments()
    with pytest.raises(CalibrationError, match=r"the plan does not determine gyroscope K_xx: sigma 0\.\d+ > 0\.05"):
        calibrate(segments, CalibrationModel(), INDUSTRIAL_NOISE)
    forced = calibrate(segments, CalibrationModel(), INDUSTRIAL_NOISE, force=True)
    refused = {name for triad, name, _, _ in undetermined(forced) if triad == "gyroscope"}
    assert {"K_xx", "K_yy", "K_zz"} <= refused
    assert not any(triad == "accelerometer" for triad, *_ in undetermined(forced))
    # Bias only for the gyros: nothing left to refuse; the gyro bias is the mean minus the earth rate.
    result = calibrate(segments, CalibrationModel(gyroscope_K="none"), INDUSTRIAL_NOISE)
    assert result.solutions["gyroscope"].names == ["bias_x", "bias_y", "bias_z"]


def test_rank_deficiency_is_refused_even_when_forced():
    plan = [PlannedTest(0, "static", None, 0.0, 0.0, 0.0, 10.0), PlannedTest(1, "static", None, np.pi, 0.0, 0.0, 10.0)]
    segments = simulate_segments(station_functions("flat"), plan, typical_truth(), INDUSTRIAL_NOISE, FS,
                                 np.random.default_rng(1))
    with pytest.raises(CalibrationError, match="not observable|no test excites"):
        calibrate(segments, CalibrationModel(accelerometer_K="symmetric"), INDUSTRIAL_NOISE, force=True)


def test_model_options_layer_plan_then_command_line():
    model = CalibrationModel.from_options({"gyroscope_K": "none", "gyroscope_G": "diagonal"},
                                          {"gyroscope_K": "scale", "accelerometer_K": None})
    assert (model.accelerometer_K, model.gyroscope_K, model.gyroscope_G) == ("full", "scale", "diagonal")


def statics_plan_file(tmp_path, model_section=""):
    from pathlib import Path

    station = (Path(__file__).resolve().parents[1] / "fixtures" / "stations" / "flat.yaml").as_posix()
    positions = [(t, i) for t in (0, 90, 180, 270) for i in (0, 90, 180, 270)]
    tests = "\n".join(f"  - {{id: {k + 1}, type: static, tilt: {t} deg, index: {i} deg, duration: 1 s}}"
                      for k, (t, i) in enumerate(positions))
    path = tmp_path / "statics.yaml"
    path.write_text(f"kind: plan\nname: statics\nstation: {station}\nsample_rate: 200 Hz\n{model_section}"
                    f"tests:\n{tests}\n")
    return path


def test_cli_refuses_an_undetermined_gyro_K_and_the_plan_model_section_fixes_it(tmp_path, capsys):
    from pathlib import Path

    from fixturegen.cli.main import main

    truth = Path(__file__).resolve().parents[1] / "fixtures" / "truth" / "industrial.yaml"
    plan = statics_plan_file(tmp_path)
    assert main(["simulate", str(plan), "--truth", str(truth), "--out", str(tmp_path / "sim")]) == 0
    recording = str(tmp_path / "sim" / "recording.npz")
    capsys.readouterr()
    assert main(["calibrate", str(plan), recording, "--out", str(tmp_path / "refused")]) == 2
    error = capsys.readouterr().err
    assert f"{plan}: model: the plan does not determine gyroscope K_xx: sigma" in error
    assert "or --force" in error and not (tmp_path / "refused" / "calibration.json").exists()
    assert main(["calibrate", str(plan), recording, "--out", str(tmp_path / "forced"), "--force"]) == 0
    bias_only = statics_plan_file(tmp_path, "model: {gyroscope_K: none, accelerometer_K: symmetric}\n")
    assert main(["calibrate", str(bias_only), recording, "--out", str(tmp_path / "ok")]) == 0
    import json

    document = json.loads((tmp_path / "ok" / "calibration.json").read_text())
    assert document["model"]["gyroscope_K"] == "none" and document["model"]["accelerometer_K"] == "symmetric"
    assert np.all(np.array(document["gyroscope"]["K"]) == 0)
    # The command line overrides the plan.
    assert main(["calibrate", str(bias_only), recording, "--out", str(tmp_path / "cli"), "--gyroscope-K", "full"]) == 2
