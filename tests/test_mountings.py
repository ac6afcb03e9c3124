"""Identifiability and joint estimation across mountings: the INS turned on the fixture between tests.

A constant fixture rotation phi appears in the sensor frame as phi in the default mounting and as C_X^S phi
in a turned one; one full K absorbs it only along the turn axis. The tests check the analysis against that
rotation-vector argument, computed independently from the fixture's C_B^X, run a Monte Carlo of the joint
estimator on bin means drawn with their exact white-noise distribution, and the CLI end to end.
"""

import json
import re

import numpy as np
import pytest

from conftest import ROOT
from fixturegen.calibration.estimator import TRIADS, CalibrationModel, NoiseDensities, parameter_vector
from fixturegen.cli.main import main
from fixturegen.attitude import skew
from fixturegen.calibration.observability import (JointProblem, PlanFunctions, analyse, bins_from_plan,
                                                  estimate_jointly_from_bins, prior_mask, rotation_vector)
from fixturegen.model.plan import load_plan
from fixturegen.calibration.simulate import gauss_markov, load_truth
from fixturegen.units import ARCSEC, DEG

from .synthetic import INDUSTRIAL_NOISE, typical_truth

FULL = CalibrationModel(accelerometer_K2=True, gyroscope_G=True)
PLAN = "fixtures/plans/two_mountings_special45.yaml"
TRUTH = "fixtures/truth/two_mountings_special45.yaml"
UNSTABLE_TRUTH = "tests/data/two_mountings_bias_instability.yaml"  # TRUTH with paper_special45's instability


@pytest.fixture(scope="module")
def plan():
    return load_plan(PLAN)


@pytest.fixture(scope="module")
def functions(plan):
    return PlanFunctions.from_plan(plan)


@pytest.fixture(scope="module")
def bins(plan):
    return bins_from_plan(plan)


def rotation(axis: str, degrees: float) -> np.ndarray:
    """Passive elementary rotation (the fixture convention), C_X^S for the INS turned about a body axis."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    k = "xyz".index(axis)
    i, j = [a for a in range(3) if a != k]
    R = np.eye(3)
    R[i, i] = R[j, j] = c
    R[i, j], R[j, i] = s, -s
    return R


def turned(functions, R):
    """The shipped plan's two mountings with another turn of the second one (same fixture, same deviations)."""
    station = functions.mountings["default"]
    return PlanFunctions({"default": (station, np.eye(3), "default"), "turned": (station, R, "default")})


def body_rotation_per_deviation(functions):
    """Independent of identifiability.py: d phi / d alpha_k (3 x d) from the fixture's sympy C_B^X by central
    differences, C(p + h) C(p - h)^T = exp(-[2h dphi x])."""
    station = functions.mountings["default"]
    symbols = station.parameter_symbols[:-1]
    base = station.measured[:-1]
    out = np.zeros((3, len(symbols)))
    for k in range(len(symbols)):
        h = np.zeros_like(base)
        h[k] = 1e-6
        C = [np.array(station.derivation.fixture.C_B_X.subs(dict(zip(symbols, base + sign * h))).evalf(), dtype=float)
             for sign in (+1, -1)]
        out[:, k] = rotation_vector(C[0] @ C[1].T) / 2e-6
    return out


def hidden_deviation_combinations(dphi, axis):
    """Deviation combinations d whose body rotation dphi d lies along the turn axis (no axis: all of them):
    the null space of the part of dphi perpendicular to the axis."""
    if axis is None:  # one mounting: a full K absorbs every constant rotation
        return np.eye(dphi.shape[1])
    projector = np.eye(3) - np.outer(axis, axis)
    _, s, vt = np.linalg.svd(projector @ dphi)
    rank = int(np.sum(s > 1e-9 * max(np.abs(dphi).max(), 1)))
    return vt[rank:]


def coefficient_block(vector, triad):
    """The 3x3 K of a coefficient vector (estimator order, FULL model)."""
    out = np.zeros((3, 3))
    for value, (i, j) in zip(vector, FULL.parameter_entries(triad)):
        if 1 <= j <= 3:
            out[i, j - 1] = value
    return out


@pytest.mark.parametrize("turn", [None, ("x", 180), ("x", 90), ("y", 180), ("z", 180), ("z", 90)])
def test_rank_and_null_space_follow_the_turn_axis(functions, bins, plan, turn):
    dphi = body_rotation_per_deviation(functions)
    if turn is None:
        single = PlanFunctions.from_plan(load_plan("fixtures/plans/standard_special45.yaml"))
        report = analyse(single, bins_from_plan(load_plan("fixtures/plans/standard_special45.yaml")), FULL,
                         INDUSTRIAL_NOISE)
        axis = None
    else:
        report = analyse(turned(functions, rotation(*turn)), bins, FULL, INDUSTRIAL_NOISE)
        axis = np.eye(3)["xyz".index(turn[0])]
    expected = hidden_deviation_combinations(dphi, axis)
    n_coefficients = len(report.coefficient_names)
    assert report.rank == n_coefficients + 3 - len(expected)
    assert len(report.null_vectors) == len(expected)
    deviations = slice(n_coefficients, n_coefficients + 2)
    if len(expected):
        # The null space's deviation part spans exactly the combinations whose rotation is along the axis ...
        found = np.array([v[deviations] for v in report.null_vectors])
        assert np.linalg.matrix_rank(np.vstack([found, expected]), tol=1e-6) == len(expected)
        for vector in report.null_vectors:
            rotation_of = dphi @ vector[deviations]
            # ... and the coefficients move by +[dphi x] in both triads' K (the residuals stay: the gauge), A not at all.
            for triad, rows in (("accelerometer", slice(0, 15)), ("gyroscope", slice(15, 36))):
                K = coefficient_block(vector[rows], triad)
                np.testing.assert_allclose(K, skew(rotation_of), atol=1e-6)
            assert abs(vector[-1]) < 1e-9
        for finding in report.findings[:2]:
            assert np.isfinite(finding.joint_sigma) == (np.linalg.norm(expected[:, report.findings.index(finding)]) < 1e-6)
    else:
        for finding in report.findings[:2]:
            assert finding.verdict == "observable" and finding.joint_sigma < 1 * ARCSEC, finding
    text = report.text()
    if turn is None:
        assert all(f.verdict == "absorbed" for f in report.findings[:2])
        assert "one mounting" in text
    elif len(expected):
        assert "along the turn axis" in text and "unobservable" in text and "alpha3" in text
        assert report.findings[1].verdict == "absorbed" and report.findings[0].verdict == "observable"
    else:
        assert "No direction is unobservable" in text and "Mountings (2" in text


def quoted_turn_sigmas() -> dict[tuple[str, int], list[float]]:
    """The table of sigmas the shipped plan file quotes in its comments (arcsec), as a reader sees it:
    '#   z 180 / 90   39   0.392 / 0.522   0.268 / 0.381' -> {('z', 180): [0.392, 0.268], ('z', 90): ...}."""
    quoted = {}
    for axis, rank, a2_180, a2_90, a3_180, a3_90 in re.findall(
            r"^#\s+([xyz]) 180 / 90\s+(\d+)\s+([\d.]+) / ([\d.]+)\s+([\d.]+) / ([\d.]+)", (ROOT / PLAN).read_text(), re.M):
        quoted[(axis, 180)] = [float(a2_180), float(a3_180)]
        quoted[(axis, 90)] = [float(a2_90), float(a3_90)]
    return quoted


def test_shipped_turn_numbers(functions, bins):
    """The numbers the plan file quotes are what the analysis gives (the sigmas themselves are checked
    against the Monte Carlo spread in test_joint_estimation_is_unbiased_with_the_predicted_spread)."""
    quoted = quoted_turn_sigmas()
    assert set(quoted) == {("y", 180), ("y", 90), ("z", 180), ("z", 90)}
    sigmas = {}
    for turn in [("x", 180), *quoted]:
        report = analyse(turned(functions, rotation(*turn)), bins, FULL, INDUSTRIAL_NOISE)
        sigmas[turn] = [f.joint_sigma / ARCSEC for f in report.findings[:2]]
    for turn, values in quoted.items():
        np.testing.assert_allclose(sigmas[turn], values, rtol=0.01, err_msg=str(turn))
    # A turn about y is a turn about z seen from the other plate (the plan's comment); a 90 deg turn moves
    # the perpendicular part by sqrt 2 against 2 for 180 deg, so its sigmas are larger.
    np.testing.assert_allclose(sigmas[("y", 180)], sigmas[("z", 180)], rtol=0.01)
    assert all(n > h for n, h in zip(sigmas[("z", 90)], sigmas[("z", 180)]))
    assert sigmas[("x", 180)][1] == np.inf
    # The shipped plan is the z 180 deg turn.
    np.testing.assert_allclose(functions.rotations["turned"], rotation("z", 180), atol=1e-15)


def clean_bin_means(functions, bins, imu, parameters):
    """Noise-free bin means of the raw outputs: ImuModel.forward at every node, averaged with the node weights."""
    acc, gyr = np.zeros((bins.test_id.size, 3)), np.zeros((bins.test_id.size, 3))
    for name in functions.mountings:
        rows = bins.mounting == name
        f, w = functions.references(bins.node_tilt[rows], bins.node_index[rows], bins.node_tilt_rate[rows],
                                    bins.node_index_rate[rows], parameters, mounting=name)
        weight = bins.node_weight[rows][..., None]
        acc[rows] = (imu.accelerometer.forward(f.reshape(-1, 3)).reshape(f.shape) * weight).sum(1)
        gyr[rows] = (imu.gyroscope.forward(w.reshape(-1, 3), f.reshape(-1, 3)).reshape(w.shape) * weight).sum(1)
    return acc, gyr


@pytest.mark.slow
def test_joint_estimation_is_unbiased_with_the_predicted_spread(functions):
    """30 seeds of bin means with their exact white-noise distribution (N / sqrt(bin duration)); the fixture
    is 16 and 4 measurement sigmas from its station file, deviations estimated from the data alone."""
    truth = typical_truth()
    bins = bins_from_plan(load_plan(PLAN), np.radians(30.0))  # 312 bins: 3-point Gauss-Legendre over 30 deg
    true_parameters = functions.parameters({"alpha2": -0.300 * DEG, "alpha3": -0.020 * DEG})
    acc0, gyr0 = clean_bin_means(functions, bins, truth, true_parameters)
    scale = 1 / np.sqrt(bins.duration)[:, None]
    errors, sigmas = [], []
    problem = JointProblem(bins, functions, FULL, INDUSTRIAL_NOISE, prior_mask(functions, ["A"]))
    for seed in range(30):
        rng = np.random.default_rng(seed)
        bins.acc_mean = acc0 + rng.standard_normal(acc0.shape) * INDUSTRIAL_NOISE.accelerometer * scale
        bins.gyr_mean = gyr0 + rng.standard_normal(gyr0.shape) * INDUSTRIAL_NOISE.gyroscope * scale
        joint = estimate_jointly_from_bins(bins, functions, FULL, INDUSTRIAL_NOISE, use_priors=["A"],
                                           problem=problem)
        errors.append(joint.parameters[:2] - true_parameters[:2])
        sigmas.append(joint.parameter_sigma[:2])
        coefficient_error = (joint.coefficients["accelerometer"] - parameter_vector(truth, FULL, "accelerometer"))
        assert np.all(np.abs(coefficient_error) < 5 * joint.coefficient_sigma["accelerometer"])
    errors, sigma = np.array(errors), np.mean(sigmas, axis=0)
    # The joint estimate's own sigmas are the Cramer-Rao sigmas of the analysis of the same bins.
    predicted = [f.joint_sigma for f in analyse(functions, bins, FULL, INDUSTRIAL_NOISE).findings[:2]]
    np.testing.assert_allclose(sigma, predicted, rtol=0.02)
    mean, spread = errors.mean(0), errors.std(0, ddof=1)
    assert np.all(np.abs(mean) < 3 * sigma / np.sqrt(len(errors))), mean / sigma
    assert np.all(np.abs(spread / sigma - 1) < 0.3), spread / sigma


def bin_instability(plan, bins, sensor, rng, step=0.25, transition=10.0):
    """Bin means (B, 3) of the truth's Gauss-Markov bias instability on the plan's timeline (tests in order,
    `transition` s between them, as fixturegen.calibration.simulate runs it), sampled every `step` s: each bin averages the
    process over its own span of its test."""
    out = np.zeros((bins.test_id.size, 3))
    state = rng.standard_normal(3) * sensor.instability_sigma
    for number, test in enumerate(plan.tests):
        if number:
            _, state = gauss_markov(rng, 1, transition, sensor.instability_sigma, sensor.correlation_time, state)
        rows = np.flatnonzero(bins.test_id == test.id)
        edges = np.concatenate([[0.0], np.cumsum(bins.duration[rows])])
        n = int(np.ceil(edges[-1] / step))
        values, state = gauss_markov(rng, n, step, sensor.instability_sigma, sensor.correlation_time, state)
        time = (np.arange(n) + 0.5) * step
        for row, start, stop in zip(rows, edges[:-1], edges[1:]):
            inside = (time >= start) & (time < stop)
            out[row] = values[inside].mean(0) if inside.any() else values[min(int(start / step), n - 1)]
    return out


@pytest.mark.slow
def test_joint_sigmas_include_the_scatter_of_bias_instability(functions):
    """The joint estimate's sigmas with bias instability (paper_special45's: 15 micro-g / 300 s, 0.2 deg/h / 600 s):
    bin means drawn with their white noise plus the Gauss-Markov process averaged over each bin, 12 seeds,
    deviations from the data alone. The white-noise sigmas are overconfident (normalised errors RMS ~2); scaled by
    the per-triad Birge ratio of the test-mean residuals they are honest (RMS ~1). With white noise alone the
    scale stays 1 in most seeds and the sigmas stay honest."""
    plan = load_plan(PLAN)
    truth = load_truth(UNSTABLE_TRUTH)
    noise = NoiseDensities(truth.accelerometer_noise.white, truth.gyroscope_noise.white)
    bins = bins_from_plan(plan, np.radians(30.0))
    true_parameters = functions.parameters(truth.deviations)
    acc0, gyr0 = clean_bin_means(functions, bins, truth.imu, true_parameters)
    scale = 1 / np.sqrt(bins.duration)[:, None]
    problem = JointProblem(bins, functions, FULL, noise, prior_mask(functions, ["A"]))
    seeds = range(12)
    for unstable in (True, False):
        scaled, white, scales = [], [], []
        for seed in seeds:
            rng = np.random.default_rng(seed)
            bins.acc_mean = acc0 + rng.standard_normal(acc0.shape) * noise.accelerometer * scale
            bins.gyr_mean = gyr0 + rng.standard_normal(gyr0.shape) * noise.gyroscope * scale
            if unstable:
                bins.acc_mean += bin_instability(plan, bins, truth.accelerometer_noise, rng)
                bins.gyr_mean += bin_instability(plan, bins, truth.gyroscope_noise, rng)
            joint = estimate_jointly_from_bins(bins, functions, FULL, noise, use_priors=["A"], problem=problem)
            error = joint.parameters[:2] - true_parameters[:2]
            scaled.append(error / joint.parameter_sigma[:2])
            white.append(error / joint.white_parameter_sigma[:2])
            scales.append([joint.sigma_scale[t] for t in TRIADS])
            # The scale is the square root of chi^2 / dof where it applies; dof ~ 3 x 36 tests - the fitted share.
            for triad in TRIADS:
                chi2, dof = joint.scatter[triad]
                assert 80 < dof < 3 * 36
                assert joint.sigma_scale[triad] in (1.0, pytest.approx(np.sqrt(chi2 / dof)))
        rms_scaled, rms_white = np.sqrt(np.mean(np.square(scaled))), np.sqrt(np.mean(np.square(white)))
        scales = np.array(scales)
        assert 0.7 < rms_scaled < 1.35, (unstable, rms_scaled)
        if unstable:
            # Instability 15 micro-g against 6.6 micro-g of white noise in a 60 s mean: every seed scales the
            # accelerometers (by ~2), and the white-noise sigmas are overconfident by about as much.
            assert np.all(scales[:, 0] > 1.5), scales
            assert rms_white > 1.6 and rms_white > 1.5 * rms_scaled, (rms_white, rms_scaled)
            quoted = [float(v) for v in re.findall(r"sigma scale (\d+\.\d+)", joint.text())]
            assert quoted and all(1.5 < v < 3.0 for v in quoted), (quoted, joint.text())
            assert "include the scatter of the accelerometer" in joint.text()
        else:
            assert np.mean(np.all(scales == 1.0, axis=1)) >= 0.8, scales
            np.testing.assert_allclose(rms_white, rms_scaled, rtol=0.05)


@pytest.mark.slow
def test_cli_end_to_end_recovers_the_true_deviations(tmp_path, capsys):
    truth = load_truth(TRUTH)
    true = np.array([truth.deviations["alpha2"], truth.deviations["alpha3"]])
    assert main(["simulate", PLAN, "--truth", TRUTH, "--out", str(tmp_path / "sim"), "--seed", "3"]) == 0
    recording = str(tmp_path / "sim" / "recording.npz")
    for flags in ([], ["--no-deviation-priors"]):
        out = tmp_path / ("cal" + "".join(flags))
        assert main(["calibrate", PLAN, recording, "--out", str(out), "--estimate-deviations", "--K2", "--G",
                     *flags]) == 0
        joint = json.loads((out / "calibration.json").read_text())["joint"]
        assert joint["parameter_names"] == ["alpha2", "alpha3", "A"]
        assert joint["prior_used"] == ([False, False, True] if flags else [True, True, True])
        # White noise: the accelerometer test means scatter as predicted; seed 3 is one of the 1 % false alarms of
        # the gyros (chi^2 ~123 for 89 degrees of freedom, just above the 99 % point), a scale of ~1.18.
        assert joint["sigma_scale"]["accelerometer"] == 1.0, joint["sigma_scale"]
        assert 1.0 <= joint["sigma_scale"]["gyroscope"] < 1.25, joint["sigma_scale"]
        estimate, sigma = np.array(joint["parameters"][:2]), np.array(joint["sigma"][:2])
        measured = np.array(joint["prior"][:2])
        assert np.all(np.abs(true - measured) > 3 * sigma)  # the measurement is off by far more than the data's sigma
        # Data alone: within its predicted sigma (seed 3: 0.02 and 0.44 sigma). With the wrong priors, the
        # pull of (sigma / prior sigma)^2 x 115 arcsec = 0.36 arcsec (0.9 sigma) adds to alpha2.
        limit = 1.0 if flags else 1.5
        assert np.all(np.abs(estimate - true) < limit * sigma), (estimate - true) / sigma
        report = (out / "report.md").read_text()
        assert "Rank of the whitened Jacobian: 39 of 39" in report and "turned: INS turned 180 deg" in report
        if not flags:
            assert "16 measurement sigmas" in report


def test_cli_refuses_data_only_deviations_on_a_single_mounting(tmp_path, capsys):
    single = "fixtures/plans/standard_special45.yaml"
    assert main(["simulate", single, "--truth", TRUTH, "--out", str(tmp_path / "sim")]) == 0
    code = main(["calibrate", single, str(tmp_path / "sim" / "recording.npz"), "--out", str(tmp_path / "cal"),
                 "--estimate-deviations", "--no-deviation-priors"])
    assert code == 2
    assert "alpha2, alpha3 cannot be estimated" in capsys.readouterr().err
