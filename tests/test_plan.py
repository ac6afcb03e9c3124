"""Test plans: loading, table angles, shipped plans' shape and observability, and every bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from conftest import PLANS, STATIONS, write
from fixturegen.errors import FixtureError
from fixturegen.model.plan import load_plan
from fixturegen.calibration.reference import ReferenceModel
from fixturegen.calibration.segments import reference_models
from fixturegen.derivation.derive import derive_mounting

DEG = math.pi / 180


# --- loading and table angles ----------------------------------------------------------------

def test_small_plan_loads_in_si(small_plan_path):
    plan = load_plan(small_plan_path)
    assert plan.sample_rate_hz == 200.0
    assert plan.test_ids == [1, 2, 3, 4, 5]
    rate = plan.test(3)
    assert (rate.type, rate.axis, rate.turns) == ("rate", "index", 1)
    assert rate.rate_rad_s == pytest.approx(90 * DEG, rel=1e-15)
    assert rate.tilt == pytest.approx(45 * DEG, rel=1e-15) and rate.index == 0.0  # start of the turning axis
    assert rate.duration_s == pytest.approx(4.0, rel=1e-15)
    assert plan.n_samples(rate) == 800
    assert plan.test(5).tilt == pytest.approx(10 * DEG) and plan.test(5).duration_s == 1.5


def test_table_angles_follow_the_commanded_motion(small_plan_path):
    plan = load_plan(small_plan_path)
    tilt, index = plan.table_angles(plan.test(4))
    t = np.arange(800) / 200.0
    np.testing.assert_allclose(tilt, -90 * DEG * t, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(index, np.full(800, 90 * DEG))
    tilt, index = plan.table_angles(plan.test(2))
    assert tilt.shape == (400,) and np.all(tilt == 90 * DEG) and np.all(index == 90 * DEG)
    assert plan.table_rates(plan.test(4)) == (-90 * DEG, 0.0)
    assert plan.table_rates(plan.test(1)) == (0.0, 0.0)


def test_paper_plan_has_the_papers_shape():
    plan = load_plan(PLANS / "paper_special45.yaml")
    first = plan.tests[:12]
    assert all(t.type == "static" for t in first)
    assert [round(t.tilt / DEG, 9) for t in first] == [0, 18, 36, 54, 72, 90] * 2
    assert [round(t.index / DEG, 9) for t in first] == [0] * 6 + [180] * 6
    # Fig. 8: in tests 6 and 12 (90 deg tilt) the X accelerometer reads zero for any deviation.
    derivation = derive_mounting(plan)
    for deviations in ({}, {"alpha2": 0.3 * DEG, "alpha3": -0.2 * DEG}, None):
        model = ReferenceModel(derivation, deviations)
        f, _ = model.static([plan.test(6).tilt, plan.test(12).tilt], [plan.test(6).index, plan.test(12).index])
        np.testing.assert_allclose(f[:, 0], 0.0, atol=1e-12)
    # ... and not in the other tilt tests, when the fixture deviates.
    f, _ = ReferenceModel(derivation).static([plan.test(3).tilt], [plan.test(3).index])
    assert abs(f[0, 0]) > 1e-3


# --- observability: the rank of the stacked design --------------------------------------------

def _rows(bias_and_blocks: list[np.ndarray]) -> np.ndarray:
    """Rows of `out_i = b_i + sum_j X[i][j] u_j` for each input block u (n, 3), as (3n, 3 + 9 * blocks)."""
    n = bias_and_blocks[0].shape[0]
    H = np.zeros((n, 3, 3 + 9 * len(bias_and_blocks)))
    for i in range(3):
        H[:, i, i] = 1.0
        for b, u in enumerate(bias_and_blocks):
            H[:, i, 3 + 9 * b + 3 * i:3 + 9 * b + 3 * i + 3] = u
    return H.reshape(3 * n, -1)


def _rank(H: np.ndarray) -> int:
    norms = np.linalg.norm(H, axis=0)
    H = H / np.where(norms > 0, norms, 1.0)  # engineering scaling; an all-zero column stays zero
    s = np.linalg.svd(H, compute_uv=False)
    return int(np.sum(s > 1e-9 * s[0]))


def _design(plan, tests, earth=True, every=50):
    """Ranks of the stacked Jacobians of the accelerometer (b_a, K_a) and gyro (b_g, K_g, G) models at
    the plan's reference values, one row block per sample (every `every`-th)."""
    models = reference_models(plan)
    f_all, w_all = [], []
    for test in tests:
        model = models[test.mounting or "default"]
        tilt, index = plan.table_angles(test, plan.sample_times(test)[::every])
        f, w_earth = model.static(tilt, index)
        f_all.append(f)
        w_all.append(model.rates(tilt, index, *plan.table_rates(test)) + (w_earth if earth else 0.0))
    f, w = np.vstack(f_all), np.vstack(w_all)
    return _rank(_rows([f])), _rank(_rows([w, f]))


@pytest.mark.parametrize("name", ["standard_flat", "standard_special45", "paper_special45"])
def test_plans_make_every_coefficient_observable(name):
    plan = load_plan(PLANS / f"{name}.yaml")
    # 12 accelerometer terms (bias, full K), 21 gyro terms (bias, full K, full G) ...
    assert _design(plan, plan.tests) == (12, 21)
    # ... and the gyro K from the table rates alone: earth rate cannot carry it for an industrial INS.
    assert _design(plan, plan.tests, earth=False) == (12, 21)


@pytest.mark.parametrize("name", ["standard_flat", "standard_special45"])
def test_standard_plans_turn_both_axes_both_ways_and_put_every_axis_up_and_down(name):
    plan = load_plan(PLANS / f"{name}.yaml")
    rates = {(t.axis, math.copysign(1, t.rate_rad_s)) for t in plan.tests if t.type == "rate" and t.turns}
    assert rates == {("tilt", 1), ("tilt", -1), ("index", 1), ("index", -1)}
    statics = [t for t in plan.tests if t.type == "static"]
    f, w = ReferenceModel(derive_mounting(plan)).static([t.tilt for t in statics], [t.index for t in statics])
    g = np.linalg.norm(f[0])
    assert np.all(f.max(axis=0) > 0.7 * g) and np.all(f.min(axis=0) < -0.7 * g)
    assert np.all(w.max(axis=0) > 0) and np.all(w.min(axis=0) < 0)


def test_the_rank_check_fails_for_a_plan_without_rate_tests():
    plan = load_plan(PLANS / "standard_flat.yaml")
    statics = [t for t in plan.tests if t.type == "static"]
    assert _design(plan, statics) == (12, 21)  # earth rate makes K_g observable, but only just
    assert _design(plan, statics, earth=False) == (12, 12)  # without it, the 9 K_g terms are lost


# --- mountings ----------------------------------------------------------------------------------

def test_mountings_turn_the_ins_and_declare_deviations(tmp_path):
    path = write(tmp_path / "m.yaml", f"""
        kind: plan
        name: mounted
        station: {STATIONS / 'flat.yaml'}
        sample_rate: 100 Hz
        mountings:
          - name: turned
            description: INS turned 180 deg about its z axis on the fixture, refitted
            rotation:
              - z: 180 deg
            deviations: {{alpha: 1.5 deg}}
        tests:
          - {{id: 1, type: static, tilt: 90 deg, index: 30 deg, duration: 1 s}}
          - {{id: 2, type: static, tilt: 90 deg, index: 30 deg, duration: 1 s, mounting: turned}}
        """)
    plan = load_plan(path)
    assert plan.test(2).mounting == "turned" and plan.test(1).mounting is None
    np.testing.assert_allclose(plan.mounting("turned").rotation, np.diag([-1.0, -1.0, 1.0]), atol=1e-15)
    assert plan.mounting("turned").deviations == {"alpha": pytest.approx(1.5 * DEG)}
    assert plan.mounting(None).deviations == {"alpha": pytest.approx(2 * DEG)}
    models = reference_models(plan)
    f0, _ = models["default"].static(90 * DEG, 30 * DEG)
    f1, _ = models["turned"].static(90 * DEG, 30 * DEG)
    f_same, _ = ReferenceModel(derive_mounting(plan), {"alpha": 1.5 * DEG}).static(90 * DEG, 30 * DEG)
    np.testing.assert_allclose(f1, f_same * [-1, -1, 1], atol=1e-12)
    assert not np.allclose(f0, f_same)


# --- bad input: one test per case -----------------------------------------------------------------

HEAD = f"""kind: plan
name: bad
station: {STATIONS / 'special45.yaml'}
sample_rate: 200 Hz
"""


def _error(tmp_path, text: str) -> FixtureError:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(FixtureError) as caught:
        load_plan(path)
    return caught.value


def _check(error: FixtureError, line: int, column: int | str, problem: str, hint: str = ""):
    """The error's place (line, and column or the text that starts there), problem and hint."""
    assert error.location.line == line, error.format()
    if isinstance(column, str):
        text = Path(error.location.path).read_text().splitlines()[line - 1]
        assert text[error.location.column - 1:].startswith(column), (error.format(), text)
    else:
        assert error.location.column == column, error.format()
    assert error.problem == problem, error.format()
    assert hint in error.valid, error.format()


def test_unknown_top_level_key(tmp_path):
    error = _error(tmp_path, HEAD + "sample_rat: 100 Hz\ntests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, "
                   "duration: 1 s}\n")
    _check(error, 5, 1, "unknown key 'sample_rat'", "valid keys here: description, kind, model, mountings")


def test_unknown_key_in_a_test(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duraton: 1 s}\n")
    _check(error, 6, "duraton", "unknown key 'duraton'; did you mean 'duration'?", "valid keys here: angle, axis, description, duration")


def test_rate_keys_in_a_static_test(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s, "
                   "axis: tilt}\n")
    _check(error, 6, "axis: tilt", "key 'axis' is not valid in a static test", "valid keys of a static test")


def test_bad_duration_unit(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 60 sec}\n")
    _check(error, 6, "60 sec", "unknown unit 'sec' for duration", "valid units: s, ms, min, h")


def test_duration_without_unit(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 60}\n")
    _check(error, 6, "60}", "duration without unit: '60'", "valid units: s")


def test_angle_without_unit(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: static, tilt: 45, index: 0 deg, duration: 1 s}\n")
    _check(error, 6, "45,", "angle without unit in '45'", "e.g. '45 deg'")


def test_bad_sample_rate_unit(tmp_path):
    error = _error(tmp_path, HEAD.replace("200 Hz", "200 1/s") + "tests:\n  - {id: 1, type: static, tilt: 0 deg, "
                   "index: 0 deg, duration: 1 s}\n")
    _check(error, 4, 14, "unknown unit '1/s' for sample rate", "valid units: Hz, kHz")


def test_duplicate_ids(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 3, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s}\n"
                   "  - {id: 3, type: static, tilt: 90 deg, index: 0 deg, duration: 1 s}\n")
    _check(error, 7, "3, type", "duplicate test id 3 (first at line 6)", "give every test its own id")


def test_non_integer_id(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1.5, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s}\n")
    assert (error.location.line, error.problem) == (6, "expected integer, got number"), error.format()


@pytest.mark.parametrize("duration", ["0 s", "-5 s"])
def test_non_positive_duration(tmp_path, duration):
    error = _error(tmp_path, HEAD + f"tests:\n  - {{id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: {duration}}}\n")
    _check(error, 6, duration, f"duration must be positive, got '{duration}'")


def test_duration_shorter_than_two_samples(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 5 ms}\n")
    _check(error, 6, "5 ms", "test 1 lasts 0.005 s, less than two samples at 200 Hz")


def test_static_test_without_duration(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg}\n")
    _check(error, 6, 5, "static test 1: missing key 'duration'")


def test_static_test_without_index(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: static, tilt: 0 deg, duration: 1 s}\n")
    _check(error, 6, 5, "static test 1: missing key 'index'")


def test_rate_test_without_rate(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: rate, axis: index, turns: 2, tilt: 0 deg}\n")
    _check(error, 6, 5, "rate test 1: missing key 'rate'", "e.g. 'rate: 10 deg/s'")


def test_rate_test_without_duration_or_turns(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: rate, axis: index, rate: 10 deg/s, tilt: 0 deg}\n")
    _check(error, 6, 5, "rate test 1: give either 'duration' or 'turns'", "'turns: 2'")


def test_rate_test_with_duration_and_turns(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: rate, axis: index, rate: 10 deg/s, turns: 2, "
                   "duration: 72 s, tilt: 0 deg}\n")
    _check(error, 6, "turns: 2", "rate test 1: give either 'duration' or 'turns', not both")


def test_rate_test_without_the_fixed_angle(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: rate, axis: index, rate: 10 deg/s, turns: 2}\n")
    _check(error, 6, 5, "rate test 1: missing key 'tilt'")


def test_zero_rate(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: rate, axis: index, rate: 0 deg/s, turns: 2, tilt: 0 deg}\n")
    _check(error, 6, "0 deg/s", "a rate test needs a non-zero rate")


def test_bad_rate_unit(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: rate, axis: index, rate: 10 deg, turns: 2, tilt: 0 deg}\n")
    _check(error, 6, "10 deg,", "unknown unit 'deg' for rate", "deg/s")


def test_zero_turns(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: rate, axis: index, rate: 10 deg/s, turns: 0, tilt: 0 deg}\n")
    _check(error, 6, "0, tilt", "turns must be a positive whole number, got 0")


def test_turns_that_do_not_fill_whole_samples(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: rate, axis: index, rate: 7 deg/s, turns: 1, tilt: 0 deg}\n")
    _check(error, 6, "7 deg/s", "1 turn(s) at 7 deg/s take 51.4286 s = 10285.7 samples at 200 Hz; whole turns need a whole "
           "number of samples")


def test_unknown_axis(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: rate, axis: roll, rate: 10 deg/s, turns: 1, tilt: 0 deg}\n")
    _check(error, 6, 31, "'roll' is not valid here", "valid: tilt, index")


def test_unknown_mounting(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s, "
                   "mounting: upside}\n")
    _check(error, 6, "upside", "unknown mounting 'upside'", "defined mountings: default")


def test_mounting_with_an_unknown_deviation(tmp_path):
    error = _error(tmp_path, HEAD + "mountings:\n  - name: refit\n    deviations: {alpha: 1 deg}\n"
                   "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s}\n")
    _check(error, 7, 18, "fixture 'special45' has no deviation 'alpha'", "its deviations: alpha2, alpha3")


def test_mounting_fixture_that_is_a_station(tmp_path):
    error = _error(tmp_path, HEAD + f"mountings:\n  - name: other\n    fixture: {STATIONS / 'flat.yaml'}\n"
                   "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s}\n")
    _check(error, 7, 14, f"'{STATIONS / 'flat.yaml'}' is a station file", "refer to a fixture file")


def test_mounting_named_default(tmp_path):
    error = _error(tmp_path, HEAD + "mountings:\n  - name: default\n"
                   "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s}\n")
    _check(error, 6, 11, "duplicate mounting name 'default' ('default' is reserved)")


def test_missing_station_file(tmp_path):
    error = _error(tmp_path, "kind: plan\nname: bad\nstation: nowhere.yaml\nsample_rate: 200 Hz\n"
                   "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s}\n")
    _check(error, 3, 10, f"file not found: {tmp_path / 'nowhere.yaml'}")


def test_station_that_is_a_fixture(tmp_path):
    error = _error(tmp_path, HEAD.replace("stations/special45", "fixtures/special45") +
                   "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s}\n")
    _check(error, 3, 10, f"'{STATIONS.parent / 'fixtures' / 'special45.yaml'}' is a fixture file", "refer to a station file")


def test_wrong_kind(tmp_path):
    error = _error(tmp_path, HEAD.replace("kind: plan", "kind: station") + "tests: []\n")
    _check(error, 1, 7, "this is a 'station' file, not a plan file", "'kind: plan'")


def test_no_tests(tmp_path):
    error = _error(tmp_path, HEAD + "tests: []\n")
    _check(error, 5, 8, "empty list", "give at least one item")


def test_use_group_and_model_options(tmp_path):
    path = tmp_path / "plan.yaml"
    path.write_text(HEAD + "model: {gyroscope_K: scale, gyroscope_G: diagonal}\ntests:\n"
                    "  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s, group: bench}\n"
                    "  - {id: 2, type: rate, axis: index, rate: 10 deg/s, turns: 1, tilt: 0 deg, use: [gyroscope]}\n")
    plan = load_plan(path)
    assert plan.test(1).use == ("accelerometer", "gyroscope") and plan.test(1).group == "bench"
    assert plan.test(2).use == ("gyroscope",) and plan.test(2).group is None
    assert plan.model_options == {"gyroscope_K": "scale", "gyroscope_G": "diagonal"}


def test_use_names_only_triads(tmp_path):
    error = _error(tmp_path, HEAD + "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s, "
                   "use: [gyro]}\n")
    assert error.location.line == 6 and "gyro" in error.format() and "accelerometer" in error.format()


def test_model_forms_are_checked(tmp_path):
    error = _error(tmp_path, HEAD + "model: {gyroscope_K: upper}\ntests:\n  - {id: 1, type: static, tilt: 0 deg, "
                   "index: 0 deg, duration: 1 s}\n")
    assert error.location.line == 5 and "upper" in error.format() and "symmetric" in error.format()
