"""The table azimuth when the references leave out the earth rate (`earth_rate: false`, or an azimuth sigma of
30 deg or more): the gyros then see only the table's turns and the accelerometers gravity, along the vertical
the azimuth turns about, so nothing depends on A. Before, the identifiability analysis and the joint estimate
kept the earth rate in their references: A came out "observable" (a Cramer-Rao sigma of ~8000 arcsec on the
hand-held example) and the joint estimate moved it by degrees while inflating the gyro sigmas ~8x. Also the
joint estimate of that example's hand turns, which the earth-rate fix brought to light."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from fixturegen.calibration.estimator import CalibrationModel, NoiseDensities
from fixturegen.calibration.observability import (PlanFunctions, StationFunctions, analyse, bins_from_plan,
                                                  estimate_jointly_from_bins)
from fixturegen.derivation.derive import derive_station
from fixturegen.model.documents import load_station
from fixturegen.model.plan import load_plan
from fixturegen.model.symbols import AZIMUTH
from fixturegen.units import ARCSEC

from conftest import PLANS, STATIONS
from test_real_data import EXAMPLE, write_session

EARTH_RATE = 7.292115e-5  # rad/s, WGS-84
NOISE = NoiseDensities(np.full(3, 0.03 / 60), np.full(3, math.radians(0.05) / 60))  # VRW 0.03 m/s/sqrt(h), ARW 0.05 deg/sqrt(h)
LOWER = CalibrationModel(accelerometer_K="lower")


def station_variant(folder: Path, name: str, earth_rate: bool = True, azimuth_sigma: str = "5 arcsec") -> Path:
    """A shipped station with its file references made absolute, optionally `earth_rate: false` and another
    azimuth sigma."""
    text = (STATIONS / f"{name}.yaml").read_text().replace("../", f"{STATIONS.parent}/")
    text = text.replace("  height: 1200 m\n", "  height: 1200 m\n" + ("" if earth_rate else "  earth_rate: false\n"))
    text = text.replace("  sigma: 5 arcsec\n  description: Tilt", f"  sigma: {azimuth_sigma}\n  description: Tilt")
    path = folder / f"{name}.yaml"
    path.write_text(text)
    return path


def plan_variant(folder: Path, plan: str, station: Path) -> Path:
    text = (PLANS / plan).read_text()
    text = "\n".join(f"station: {station}" if line.startswith("station:") else line for line in text.splitlines())
    path = folder / plan
    path.write_text(text + "\n")
    return path


def functions_of(station: Path) -> StationFunctions:
    return StationFunctions(derive_station(load_station(station)))


@pytest.mark.parametrize("name", ["flat", "special45"])
def test_references_of_a_level_station_are_free_of_the_azimuth_without_the_earth_rate(name):
    """The symbolic proof: specific force and table-rate axes do not contain A; only the earth rate does."""
    derivation = derive_station(load_station(STATIONS / f"{name}.yaml"))
    for expression in [*derivation.f_B, *derivation.rate_axes["tilt"], *derivation.rate_axes["index"]]:
        assert AZIMUTH not in expression.free_symbols
    assert all(AZIMUTH in e.free_symbols for e in derivation.w_B)


@pytest.mark.parametrize("name", ["flat", "special45"])
def test_azimuth_column_is_zero_without_the_earth_rate_and_omega_cos_lat_with_it(tmp_path, name):
    """At 500 random table states, rates and station parameters: without the earth rate d(f, w)/dA is exactly
    zero; with it d f/dA is zero and |d w/dA| is the earth rate's horizontal part, Omega cos(lat), which the
    azimuth turns about the vertical."""
    rng = np.random.default_rng(7)
    states = rng.uniform(-4, 4, (4, 500))
    for earth_rate in (False, True):
        functions = functions_of(station_variant(tmp_path, name, earth_rate))
        parameters = functions.measured + rng.normal(0, 1e-2, functions.measured.size)
        df, dw = functions.reference_jacobian(*states, parameters)
        assert np.all(df[..., -1] == 0)
        expected = EARTH_RATE * math.cos(math.radians(35.7)) if earth_rate else 0.0
        np.testing.assert_allclose(np.linalg.norm(dw[..., -1], axis=-1), expected, rtol=1e-12, atol=0)


def test_identifiability_leaves_the_azimuth_out_and_says_why(tmp_path):
    plan = load_plan(plan_variant(tmp_path, "standard_flat.yaml", station_variant(tmp_path, "flat", earth_rate=False)))
    functions = PlanFunctions.from_plan(plan)
    report = analyse(functions, bins_from_plan(plan), LOWER, NOISE)
    alpha, azimuth = report.findings
    assert azimuth.name == "A" and azimuth.verdict == "unobservable, left out of the analysis"
    assert azimuth.crb_sigma == azimuth.joint_sigma == np.inf
    # The lower-triangular accelerometer K ties the body frame: alpha stays observable, A is not a column.
    assert alpha.verdict == "observable" and alpha.joint_sigma < 5 * ARCSEC
    assert report.rank == len(report.coefficient_names) + 1 and not report.null_directions
    text = report.text()
    assert "and station parameters alpha; left out, as nothing in the data depends on them: A." in text
    assert f"Rank of the whitened Jacobian: {report.rank} of {report.rank}." in text
    assert ("- A: unobservable, left out of the analysis: the station's site says `earth_rate: false`, so the "
            "references leave out the earth rate; without it nothing the INS senses depends on the table azimuth: "
            "the gyros see only the table's turns, the accelerometers only gravity, which lies along the axis the "
            "azimuth turns the table about (the vertical, where the base is level). It keeps the station's value "
            "(measured to 5 arcsec); a joint estimate holds it there.") in text


@pytest.mark.parametrize("sigma, left_out", [("29 deg", False), ("30 deg", True)])
def test_an_unknown_azimuth_is_left_out_from_30_deg(tmp_path, sigma, left_out):
    plan = load_plan(plan_variant(tmp_path, "standard_flat.yaml", station_variant(tmp_path, "flat", azimuth_sigma=sigma)))
    report = analyse(PlanFunctions.from_plan(plan), bins_from_plan(plan), LOWER, NOISE)
    azimuth = report.findings[-1]
    assert bool(azimuth.unobservable_because) is left_out
    if left_out:
        assert azimuth.unobservable_because.startswith("the station's azimuth sigma (30 deg) leaves its direction "
                                                       "unknown, so the references leave out the earth rate")
    else:  # with the earth rate the gyros see A: a sigma far above a gyrotheodolite's, far below 29 deg
        assert azimuth.verdict == "observable" and 100 * ARCSEC < azimuth.crb_sigma < math.radians(1)


def test_a_base_that_is_not_level_lets_gravity_see_the_azimuth(tmp_path):
    """flat_nonorthogonal's base is tilted by (8, -5) arcsec: the azimuth turns the table about that tilted axis,
    so d f/dA = g |level| at every state, and A stays in the analysis, with a note on how it is seen."""
    station = station_variant(tmp_path, "flat_nonorthogonal", earth_rate=False)
    functions = functions_of(station)
    states = np.random.default_rng(3).uniform(-4, 4, (4, 200))
    df, dw = functions.reference_jacobian(*states, functions.measured)
    g = load_station(station).site.g
    np.testing.assert_allclose(np.linalg.norm(df[..., -1], axis=-1), g * math.hypot(8, 5) * ARCSEC, rtol=1e-6)
    assert np.all(dw[..., -1] == 0)
    plan = load_plan(plan_variant(tmp_path, "standard_flat.yaml", station))
    report = analyse(PlanFunctions.from_plan(plan), bins_from_plan(plan), LOWER, NOISE)
    assert not report.findings[-1].unobservable_because
    assert ("- Without the earth rate (the station's site says `earth_rate: false`), A reaches the references only "
            "through the specific force") in report.text()
    # At a level base (the uncompensated analysis point: every deviation zero) nothing depends on A again.
    level = analyse(PlanFunctions.from_plan(plan), bins_from_plan(plan), LOWER, NOISE,
                    functions.parameters(compensated=False))
    assert level.findings[-1].unobservable_because


def test_joint_estimate_holds_the_azimuth_even_without_priors(tmp_path):
    """use_priors=False: the azimuth keeps its prior anyway (without it the problem is singular there and the
    pseudo-inverse reported a sigma of zero); the lower-triangular K observes alpha from the data alone."""
    plan = load_plan(plan_variant(tmp_path, "standard_flat.yaml", station_variant(tmp_path, "flat", earth_rate=False)))
    functions = PlanFunctions.from_plan(plan)
    bins = bins_from_plan(plan)
    means_f, means_w = [], []
    for name in dict.fromkeys(bins.mounting):  # noise-free means of a sensor with no errors, from the references
        rows = bins.mounting == name
        f, w = functions.references(bins.node_tilt[rows], bins.node_index[rows], bins.node_tilt_rate[rows],
                                    bins.node_index_rate[rows], functions.measured, mounting=name)
        means_f.append((f * bins.node_weight[rows][..., None]).sum(1))
        means_w.append((w * bins.node_weight[rows][..., None]).sum(1))
    bins.acc_mean, bins.gyr_mean = np.vstack(means_f), np.vstack(means_w)
    result = estimate_jointly_from_bins(bins, functions, LOWER, NOISE, use_priors=False)
    assert list(result.held) == ["A"] and list(result.prior_used) == [False, True]
    assert result.parameters[-1] == functions.measured[-1]
    assert result.parameter_sigma[-1] == pytest.approx(functions.prior_sigma[-1], rel=1e-9)
    assert result.parameters[0] == pytest.approx(functions.measured[0], abs=1e-3 * ARCSEC)
    assert 0 < result.parameter_sigma[0] < 5 * ARCSEC
    assert "| A | 45000.00 arcsec | not estimated: held at the measured value | - | 5 arcsec | - |" in result.text()


def test_calibrate_estimate_deviations_holds_the_azimuth(tmp_path, run_cli):
    """The hand-held example (earth_rate: false), turns at a constant rate with encoders, data without the earth
    rate: --estimate-deviations says on stderr and in the report that A is held, calibration.json has it under
    `joint.held` with A at its prior exactly, and the gyro test means scatter as white noise (before: A moved by
    3.8 deg and the gyro sigma scale was 7.6, the joint references carrying an earth rate the data lack)."""
    log = write_session(tmp_path, hand=0.0, encoders=True)
    assert run_cli("import", log, "--columns", tmp_path / "columns.yaml", "--out", tmp_path / "recording.npz")[0] == 0
    status, out, err = run_cli("calibrate", EXAMPLE / "plan.yaml", tmp_path / "recording.npz", "--out", tmp_path / "cal",
                               "--estimate-deviations")
    assert status == 0, err
    assert ("fixturegen: --estimate-deviations: A is held at the station's value, not estimated: the station's site "
            "says `earth_rate: false`, so the references leave out the earth rate;") in err
    joint = json.loads((tmp_path / "cal" / "calibration.json").read_text())["joint"]
    assert list(joint["held"]) == ["A"] and joint["parameter_names"] == ["alpha", "A"]
    assert joint["parameters"][1] == joint["prior"][1] == 0.0
    assert joint["sigma"][1] == pytest.approx(math.pi, rel=1e-9)  # the station's 180 deg
    assert joint["sigma_scale"] == {"accelerometer": 1.0, "gyroscope": 1.0}
    report = (tmp_path / "cal" / "report.md").read_text()
    assert "| A | 0.00 arcsec | not estimated: held at the measured value | - | 6.48e+05 arcsec | - |" in report
    assert "A is not estimated: the station's site says `earth_rate: false`" in report
    assert "left out, as nothing in the data depends on them: A." in report


def test_the_compiled_plan_says_the_same(tmp_path, run_cli):
    """The second calibrate reads the compiled plan (a StationSummary, no sympy): the same report, with the
    earth-rate note and the azimuth left out."""
    from fixturegen.calibration.compiled import entry_path

    log = write_session(tmp_path, hand=0.0, encoders=True)
    assert run_cli("import", log, "--columns", tmp_path / "columns.yaml", "--out", tmp_path / "recording.npz")[0] == 0
    reports = []
    for out in ("first", "second"):
        status, _, err = run_cli("calibrate", EXAMPLE / "plan.yaml", tmp_path / "recording.npz", "--out", tmp_path / out)
        assert status == 0, err
        assert entry_path(EXAMPLE / "plan.yaml").is_file()
        reports.append((tmp_path / out / "report.md").read_text())
    assert reports[0] == reports[1]
    assert "**Note:** the station's site says `earth_rate: false`: the references leave out the earth rate" in reports[1]
    assert "left out, as nothing in the data depends on them: A." in reports[1]


@pytest.mark.parametrize("encoders", [True, False])
def test_joint_estimate_of_hand_turns(tmp_path, run_cli, encoders):
    """Turns by hand at a rate varying by +-80 %, gyro G estimated. With encoder angles each bin's gyro reference
    takes the bin's own mean rate; without, the turn's samples are placed at a uniform rate and only the test
    mean is right, so the joint estimate fits each turn's test mean (Bins.residual_rows), as the linear estimator
    does. Before, both fitted every bin at the turn's mean rate: whitened data cost ~1.1e10 for 669 degrees of
    freedom, gyro test-mean chi^2 ~1.3e9, sigma scale ~1.2e4. Now the gyro coefficients are within 4 sigma of
    the truth (no G), the scale is 1 and the data cost is within its degrees of freedom."""
    from fixturegen.calibration.estimator import CalibrationModel as Model, parameter_vector
    from test_real_data import TRUTH

    log = write_session(tmp_path, hand=0.8, encoders=encoders)
    assert run_cli("import", log, "--columns", tmp_path / "columns.yaml", "--out", tmp_path / "recording.npz")[0] == 0
    status, _, err = run_cli("calibrate", EXAMPLE / "plan.yaml", tmp_path / "recording.npz", "--out", tmp_path / "cal",
                             "--estimate-deviations", "--G")
    assert status == 0, err
    joint = json.loads((tmp_path / "cal" / "calibration.json").read_text())["joint"]
    assert joint["sigma_scale"] == {"accelerometer": 1.0, "gyroscope": 1.0}
    truth = parameter_vector(TRUTH, Model(gyroscope_G="full"), "gyroscope")
    error = (np.array(joint["coefficients"]["gyroscope"]) - truth) / np.array(joint["coefficient_sigma"]["gyroscope"])
    assert np.all(np.abs(error) < 4), np.round(error, 2)
    cost, dof = map(float, re.search(r"whitened data cost ([\d.]+) for (\d+) degrees of freedom",
                                     (tmp_path / "cal" / "report.md").read_text()).groups())
    assert cost < 2 * dof, (cost, dof)
    if not encoders:  # rows with data: 6 statics x 6 axes, 3 turns x 3 gyro axes; less 12 + 21 coefficients
        assert dof == 6 * 6 + 3 * 3 - 33


def test_a_mean_only_tests_bins_give_one_residual_row():
    """Bins.residual_rows: a mean_only test's bins merge into one row at its first bin, with weights
    sqrt(d_b / T) (orthonormal rows: the whitened test mean keeps unit variance), the others stay."""
    from fixturegen.calibration.observability import Bins

    count = np.array([100.0, 50.0, 30.0, 20.0, 80.0])
    bins = Bins(np.array([1, 2, 2, 2, 3]), count, np.full(5, 100.0), np.zeros((5, 3)), np.zeros((5, 3)),
                np.zeros((5, 3)), np.zeros((5, 3)), np.zeros((5, 3)), np.zeros((5, 3)), np.full((5, 3), 1 / 3),
                mean_only=np.array([False, True, True, True, False]))
    merge, duration, tests = bins.residual_rows()
    np.testing.assert_allclose(merge, [[1, 0, 0, 0, 0], [0, 0.5 ** 0.5, 0.3 ** 0.5, 0.2 ** 0.5, 0], [0, 0, 0, 0, 1]])
    np.testing.assert_allclose(merge @ merge.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(duration, [1.0, 1.0, 0.8])
    assert [t for _, t in tests] == [1, 2, 3]
    assert Bins(*(getattr(bins, f) for f in ("test_id", "count", "rate_hz", "acc_mean", "gyr_mean", "node_tilt",
                                               "node_index", "node_tilt_rate", "node_index_rate", "node_weight"))
                ).residual_rows()[0] is None
