"""Weights from the data: each test's own noise level, `use:` per test, scatter per group, noisy tests flagged."""

import numpy as np
import pytest

from fixturegen.calibration.estimator import TRIADS, CalibrationModel, accumulate, calibrate, parameter_vector, solve

from .synthetic import (INDUSTRIAL_NOISE, StatisticsSimulator, plan_for, simulate_segments, station_functions,
                        typical_truth)

FS = 50.0
MODEL = CalibrationModel()
TRUTH = typical_truth(with_K2=False, with_G=False)


def segments_with_noisy_rate_tests(factor=30.0, seed=2):
    """The flat plan with the rate tests' outputs `factor` times noisier than the statics (a hand turning)."""
    segments = simulate_segments(station_functions("flat"), plan_for("flat", 20.0, 20.0, 1), TRUTH, INDUSTRIAL_NOISE,
                                 FS, np.random.default_rng(seed))
    rng = np.random.default_rng(seed + 100)
    for segment in segments:
        if segment.type == "rate":
            shape = segment.acc.shape
            scale = np.sqrt(FS) * factor
            segment.acc = segment.acc + rng.standard_normal(shape) * INDUSTRIAL_NOISE.accelerometer * scale
            segment.gyr = segment.gyr + rng.standard_normal(shape) * INDUSTRIAL_NOISE.gyroscope * scale
    return segments


def test_each_test_is_weighted_by_its_own_noise_level():
    segments = segments_with_noisy_rate_tests()
    per_test = calibrate(segments, MODEL)
    pooled = calibrate(segments, MODEL, weighting="pooled")
    rate = np.array([s.type == "rate" for s in segments])
    for triad in TRIADS:
        solution = per_test.solutions[triad]
        true_density = INDUSTRIAL_NOISE.density(triad)
        # Each test's level from its own samples: ~1000 samples, a few percent.
        np.testing.assert_allclose(solution.test_density[~rate] / true_density, 1.0, atol=0.1)
        np.testing.assert_allclose(solution.test_density[rate] / (true_density * np.hypot(1, 30)), 1.0, atol=0.1)
        error = (solution.values - parameter_vector(TRUTH, MODEL, triad)) / solution.sigma
        assert np.all(np.abs(error) < 4), (triad, np.round(error, 2))
    # Pooled, the noisy turns inflate the accelerometer sigmas (which the statics determine) many times.
    assert np.all(pooled.solutions["accelerometer"].sigma[:3] > 5 * per_test.solutions["accelerometer"].sigma[:3])


def test_sigmas_with_noise_levels_from_the_data_match_a_monte_carlo():
    """The Monte Carlo check of the sigmas with the weights estimated per test (not given)."""
    simulator = StatisticsSimulator(station_functions("flat"), plan_for("flat", 30.0, 10.0, 1), TRUTH,
                                    INDUSTRIAL_NOISE, 100.0)
    rng = np.random.default_rng(99)
    draws = {triad: [] for triad in TRIADS}
    sigmas = {triad: [] for triad in TRIADS}
    for _ in range(150):
        result = solve(simulator.draw(rng), MODEL)
        for triad in TRIADS:
            draws[triad].append(result.solutions[triad].values)
            sigmas[triad].append(result.solutions[triad].sigma)
    for triad in TRIADS:
        ratio = np.std(draws[triad], axis=0, ddof=1) / np.median(sigmas[triad], axis=0)
        assert np.all(np.abs(ratio - 1) < 0.25), (triad, np.round(ratio, 3))
        bias = (np.mean(draws[triad], axis=0) - parameter_vector(TRUTH, MODEL, triad)) / (
            np.median(sigmas[triad], axis=0) / np.sqrt(150))
        assert np.all(np.abs(bias) < 4.5), (triad, np.round(bias, 2))


def test_a_disturbed_test_is_flagged_by_name_and_does_not_inflate_the_others():
    clean = simulate_segments(station_functions("flat"), plan_for("flat", 20.0, 20.0, 1), TRUTH, INDUSTRIAL_NOISE, FS,
                              np.random.default_rng(7))
    reference = calibrate(clean, MODEL)
    assert reference.flags == []
    disturbed = simulate_segments(station_functions("flat"), plan_for("flat", 20.0, 20.0, 1), TRUTH,
                                  INDUSTRIAL_NOISE, FS, np.random.default_rng(7))
    bumped = disturbed[5]
    bumped.acc = bumped.acc.copy()
    bumped.acc[100:150, 1] += 0.05  # a knock: 50 samples of 5 mg on y
    bumped.description = "tilt 90 index 90"
    result = calibrate(disturbed, MODEL)
    assert [str(f) for f in result.flags][0].startswith("test 5 (tilt 90 index 90): accelerometer y noise")
    assert {(f.name, f.triad, "xyz"[f.axis]) for f in result.flags} == {("test 5 (tilt 90 index 90)", "accelerometer",
                                                                          "y")}
    np.testing.assert_allclose(result.solutions["accelerometer"].sigma, reference.solutions["accelerometer"].sigma,
                               rtol=0.15)
    # Without leaving the flagged test out of the scatter test, its shifted mean would scale every y sigma.
    scatter = {(g, a): (n, scale) for g, a, n, _, _, scale in result.solutions["accelerometer"].scatter}
    assert scatter[("static", 1)] == (scatter[("static", 0)][0], 1.0)


def test_a_test_that_serves_only_the_gyros_does_not_move_the_accelerometer():
    segments = segments_with_noisy_rate_tests(factor=1.0, seed=4)
    for segment in segments:
        if segment.type == "rate":  # the hand's motion in the specific force: the accelerometer must not see it
            segment.acc = segment.acc + 0.3 * np.sin(segment.time)[:, None]
            segment.use = ("gyroscope",)
    result = calibrate(segments, MODEL)
    statics = calibrate([s for s in segments if s.type == "static"], CalibrationModel(gyroscope_K="none"))
    np.testing.assert_allclose(result.solutions["accelerometer"].values, statics.solutions["accelerometer"].values,
                               rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(result.solutions["accelerometer"].sigma, statics.solutions["accelerometer"].sigma,
                               rtol=1e-10)
    error = (result.solutions["gyroscope"].values - parameter_vector(TRUTH, MODEL, "gyroscope")) / result.solutions[
        "gyroscope"].sigma
    assert np.all(np.abs(error) < 4)
    assert sum("accelerometer" in r.use for r in result.residuals) == 16


def test_scatter_is_tested_per_group():
    """Static means shifted by 6 white-noise sigmas at random (bias instability): the static group's sigmas
    are scaled by its own ratio; a plan group pools its tests' noise level."""
    segments = simulate_segments(station_functions("flat"), plan_for("flat", 20.0, 20.0, 1), TRUTH, INDUSTRIAL_NOISE,
                                 FS, np.random.default_rng(12))
    rng = np.random.default_rng(5)
    for segment in segments:
        if segment.type == "static":
            duration = len(segment.time) / FS
            segment.acc = segment.acc + rng.standard_normal(3) * 6 * INDUSTRIAL_NOISE.accelerometer / np.sqrt(duration)
    result = calibrate(segments, MODEL)
    scatter = {(group, axis): scale for group, axis, _, _, _, scale in result.solutions["accelerometer"].scatter}
    # The rate tests inherit only the shifted statics' pull on the fit: scaled less, by their own ratio.
    assert all(scatter[("static", axis)] > 3 and scatter[("static", axis)] > 1.5 * scatter[("rate", axis)]
               for axis in range(3))
    assert np.all(result.solutions["accelerometer"].sigma > result.solutions["accelerometer"].white_sigma)
    for segment in segments:
        segment.group = "turntable"
    pooled_group = calibrate(segments, MODEL).solutions["gyroscope"]
    assert np.all(pooled_group.test_density == pooled_group.test_density[0])


def test_statistics_carry_use_and_group():
    segment = simulate_segments(station_functions("flat"), plan_for("flat", 2.0)[:1], TRUTH, None, FS,
                                np.random.default_rng(0))[0]
    segment.use, segment.group = ("gyroscope",), "hand"
    stats = accumulate(segment)
    assert stats.use == ("gyroscope",) and stats.scatter_group == "hand" and stats.name == "test 0"
    with pytest.raises(ValueError, match="no test uses the accelerometer"):
        solve([stats], MODEL)


def test_noise_free_data_give_the_truth_with_the_default_weights():
    """Without noise the per-test levels are rounding errors: equal weights then, and the exact truth."""
    segments = simulate_segments(station_functions("flat"), plan_for("flat", 2.0, 20.0, 1), TRUTH, None, FS,
                                 np.random.default_rng(0))
    result = calibrate(segments, MODEL, force=True)
    for triad in TRIADS:
        np.testing.assert_allclose(result.solutions[triad].values, parameter_vector(TRUTH, MODEL, triad),
                                   rtol=1e-7, atol=1e-12)
