"""Deviations of the turntable (axis non-orthogonality) and of the station (the base's level), in the
shipped example two_axis_nonorthogonal + flat_nonorthogonal: verified, their axes shown and proved,
generated as arguments, and identified and estimated like the fixture's."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from rotations import rx, ry, rz
from conftest import FIXTURES, ROOT, write
from fixturegen.calibration.estimator import CalibrationModel
from fixturegen.errors import FixtureError
from fixturegen.calibration.observability import analyse, bins_from_segments, estimate_jointly
from fixturegen.model.documents import load
from fixturegen.units import ARCSEC, DEG

from .synthetic import INDUSTRIAL_NOISE, plan_for, simulate_segments, station_functions, typical_truth

STATION = FIXTURES / "stations" / "flat_nonorthogonal.yaml"
TABLE = FIXTURES / "turntables" / "two_axis_nonorthogonal.yaml"
OMEGA = 7.292115e-5


def passive(axis: str, q: float) -> np.ndarray:
    return {"x": rx, "y": ry, "z": rz}[axis](q)


def model_dcm(tilt, index, azimuth, nonorth, level_n, level_e, alpha):
    """C_N^X written from the files' descriptions: base level (x then y), azimuth, tilt, the index axis
    error about y of T, then the flat fixture: Ry(90 deg) Rz(index + alpha)."""
    table = passive("y", nonorth) @ passive("x", tilt) @ passive("z", azimuth) @ passive("y", level_e) \
        @ passive("x", level_n)
    return passive("y", np.pi / 2) @ passive("z", index + alpha) @ table


def test_the_shipped_example_verifies_with_its_axis_invariants(run_cli):
    status, out, err = run_cli("verify", TABLE, STATION)
    assert status == 0, out + err
    assert "invariant 'non-orthogonality turns T about its y axis' (exact) -- first-order axis of nonorth in T: " \
           "[0, 1, 0]" in out
    assert "turntable error C_N_T (C_N_T at zero)^T collapses to I at zero deviations (proof)" in out
    assert "invariant 'the base level turns the table about a horizontal axis of T' (exact)" in out


def test_eval_of_the_example_matches_the_independent_model(run_cli):
    status, out, err = run_cli("eval", STATION, "--set", "tilt=40deg", "--set", "index=110deg",
                               "--set", "nonorth=-30arcsec", "--json")
    assert status == 0, err
    data = json.loads(out)
    c = model_dcm(40 * DEG, 110 * DEG, 12.5 * DEG, -30 * ARCSEC, 8 * ARCSEC, -5 * ARCSEC, 2 * DEG)
    assert np.abs(np.array(data["C_N_X"]) - c).max() < 1e-15
    assert np.abs(np.array(data["f_B"]) + data["g"] * c[:, 2]).max() < 1e-14


def test_metrics_shows_each_deviation_axis_in_B_and_T(run_cli):
    status, out, err = run_cli("metrics", STATION, "--json")
    assert status == 0, err
    axes = json.loads(out)["axes"]
    assert list(axes) == ["nonorth", "level_n", "level_e", "alpha"]  # turntable, station, fixture
    assert axes["nonorth"]["T"] == [0.0, 1.0, 0.0]
    assert axes["nonorth"]["B"] == [0.0, "cos(index)", "sin(index)"]  # turns with the index table
    assert axes["alpha"]["T"] == [0.0, 0.0, 1.0] and axes["alpha"]["B"] == [-1.0, 0.0, 0.0]
    # level_n is a turn about North: in T, C_N^T e_North = Rx(tilt) Rz(A) (1, 0, 0).
    assert axes["level_n"]["T"] == ["cos(A)", "-sin(A)*cos(tilt)", "sin(A)*sin(tilt)"]


def test_a_wrong_declared_axis_fails(run_cli, tmp_path):
    text = TABLE.read_text().replace("    axis: [0, 1, 0]", "    axis: [1, 0, 0]")
    status, out, _ = run_cli("verify", write(tmp_path / "table.yaml", text))
    assert status == 1
    assert "[FAIL] invariant 'non-orthogonality turns T about its y axis'" in out
    assert "the first-order axis of nonorth in T is [0, 1, 0], not as declared (element(s) [1, 2])" in out


def test_deviation_names_must_differ_across_the_station_files(tmp_path):
    text = STATION.read_text().replace("level_n", "alpha").replace("../", f"{FIXTURES}/")
    with pytest.raises(FixtureError) as caught:
        load(write(tmp_path / "s.yaml", text))
    assert "deviation 'alpha' of fixture 'flat' has the name of a deviation of station 'flat_nonorthogonal' (at " \
        in str(caught.value) and "s.yaml:" in str(caught.value)


def test_an_axis_in_B_is_not_derived_for_a_turntable(tmp_path):
    text = TABLE.read_text().replace("axis_in: T", "axis_in: B")
    with pytest.raises(FixtureError, match="frame 'B' is not derived for this file; valid here: T"):
        load(write(tmp_path / "t.yaml", text))


def test_generated_functions_take_every_deviation():
    path = ROOT / "generated" / "flat_nonorthogonal" / "python" / "flat_nonorthogonal.py"
    spec = importlib.util.spec_from_file_location("gen_flat_nonorthogonal", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert tuple(module.DEVIATIONS) == ("nonorth", "level_n", "level_e", "alpha")
    rng = np.random.default_rng(3)
    for _ in range(20):
        tilt, index, azimuth = rng.uniform(-np.pi, np.pi, 3)
        deviations = rng.uniform(-1e-3, 1e-3, 4)
        lat, g = 0.6, 9.79
        c = model_dcm(tilt, index, azimuth, *deviations)
        assert np.abs(module.dcm(tilt, index, azimuth, deviations) - c).max() < 1e-15
        f, w = module.reference(tilt, index, azimuth, lat, g, deviations)
        assert np.abs(f + g * c[:, 2]).max() < 1e-14
        assert np.abs(w - OMEGA * c @ [np.cos(lat), 0, -np.sin(lat)]).max() < 1e-19


FULL = CalibrationModel(accelerometer_K2=True, gyroscope_G=True)
LOWER = CalibrationModel(accelerometer_K="lower", accelerometer_K2=True, gyroscope_G=True)


def test_non_orthogonality_is_observable_where_the_fixture_azimuth_is_absorbed():
    """A full K absorbs any constant rotation of the body (the fixture's alpha); the table's error turns
    with the index table in B ([0, cos(index), sin(index)]), so no constant K can take it up."""
    functions = station_functions("flat_nonorthogonal")
    assert functions.parameter_names == ["nonorth", "level_n", "level_e", "alpha", "A"]
    segments = simulate_segments(functions, plan_for("flat", dwell=20.0, rate_deg_s=20.0, turns=1), typical_truth(),
                                 None, 50.0, np.random.default_rng(0))
    report = analyse(functions, bins_from_segments(segments), FULL, INDUSTRIAL_NOISE)
    verdicts = {f.name: f.verdict for f in report.findings}
    assert verdicts["alpha"] == "absorbed" and verdicts["nonorth"] == "observable", verdicts


def test_joint_estimation_recovers_the_table_deviations():
    functions = station_functions("flat_nonorthogonal")
    truth = typical_truth(accelerometer_lower=True)
    # The truth is 3 measurement sigmas from the files' values in the table's deviations.
    true_parameters = functions.measured + np.array([6.0, 3.0, -3.0, 0.0, 0.0]) * ARCSEC
    segments = simulate_segments(functions, plan_for("flat", dwell=20.0, rate_deg_s=20.0, turns=1), truth,
                                 INDUSTRIAL_NOISE, 50.0, np.random.default_rng(41), true_parameters=true_parameters,
                                 used_parameters=functions.measured)
    joint = estimate_jointly(segments, functions, LOWER, INDUSTRIAL_NOISE)
    error = (joint.parameters - true_parameters) / joint.parameter_sigma
    assert np.all(np.abs(error) < 4), error
    assert joint.parameter_sigma[0] < 0.5 * joint.prior_sigma[0]  # nonorth from the data, not the prior


def test_eval_and_metrics_of_a_turntable_file(run_cli):
    status, out, err = run_cli("eval", TABLE, "--set", "tilt=30deg", "--set", "A=10deg", "--json")
    assert status == 0, err
    expected = passive("y", 12 * ARCSEC) @ passive("x", 30 * DEG) @ passive("z", 10 * DEG)
    assert np.abs(np.array(json.loads(out)["C_N_T"]) - expected).max() < 1e-15
    status, _, err = run_cli("eval", TABLE, "--set", "tilt=30deg")
    assert status == 2 and "test variable(s) A not set" in err
    status, out, err = run_cli("metrics", TABLE, "--json")
    assert status == 0 and json.loads(out)["axes"] == {"nonorth": {"T": [0.0, 1.0, 0.0]}}, err
    status, _, err = run_cli("metrics", TABLE, "--sweep", "nonorth=-1arcmin:1arcmin")
    assert status == 2 and "a turntable file has no correction to sweep" in err
