"""One deviation name is one angle: a fixture's deviations may not share a name with the table's (turntable and
station files), neither in a station nor in a plan mounting on another fixture. Before, a plan mounting's
clash merged the two angles silently into one entry (and one symbol of the derivation)."""

from pathlib import Path

import pytest

from fixturegen.errors import FixtureError
from fixturegen.model.documents import load
from fixturegen.model.plan import load_plan

from conftest import FIXTURES

TABLE = (FIXTURES / "turntables" / "two_axis_nonorthogonal.yaml").resolve()
STATION = (FIXTURES / "stations" / "flat_nonorthogonal.yaml").resolve()
FLAT = (FIXTURES / "fixtures" / "flat.yaml").resolve()


def line_of(path: Path, start: str) -> int:
    return next(i for i, line in enumerate(path.read_text().splitlines(), 1) if line.startswith(start))


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """Files written here show as bare names in messages; the shipped ones by their absolute paths."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def renamed_fixture(folder: Path, name: str) -> Path:
    """The flat fixture with its deviation `alpha` renamed (chain included), as `other.yaml`."""
    path = folder / "other.yaml"
    path.write_text(FLAT.read_text().replace("name: flat\n", "name: other\n").replace("alpha", name))
    return path


def plan_with_mounting(folder: Path, fixture: str = "other.yaml") -> Path:
    path = folder / "plan.yaml"
    path.write_text(f"kind: plan\nname: clash\nstation: {STATION}\nsample_rate: 100 Hz\nmountings:\n"
                    f"  - name: second\n    fixture: {fixture}\n"
                    "tests:\n  - {id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s}\n"
                    "  - {id: 2, type: static, tilt: 0 deg, index: 0 deg, duration: 1 s, mounting: second}\n")
    return path


def error_of(loader, path: Path) -> str:
    with pytest.raises(FixtureError) as caught:
        loader(path)
    return caught.value.format()


def test_mounting_fixture_deviation_named_like_the_turntables(folder):
    renamed_fixture(folder, "nonorth")
    plan = plan_with_mounting(folder)
    other = folder / "other.yaml"
    assert error_of(load_plan, plan) == (
        f"plan.yaml:7:14: mountings[0].fixture: deviation 'nonorth' of fixture 'other' "
        f"(other.yaml:{line_of(other, '  - name: nonorth')}:5) has the name of a deviation of turntable "
        f"'two_axis_nonorthogonal' ({TABLE}:{line_of(TABLE, '  - name: nonorth')}:5): the mounting would merge two "
        "angles into one; rename the deviation in the fixture file other.yaml (and where its chain or correction "
        "uses it)")


def test_mounting_fixture_deviation_named_like_the_stations(folder):
    renamed_fixture(folder, "level_e")
    plan = plan_with_mounting(folder)
    assert error_of(load_plan, plan) == (
        f"plan.yaml:7:14: mountings[0].fixture: deviation 'level_e' of fixture 'other' "
        f"(other.yaml:{line_of(folder / 'other.yaml', '  - name: level_e')}:5) has the name of a deviation of station "
        f"'flat_nonorthogonal' ({STATION}:{line_of(STATION, '  - name: level_e')}:5): the mounting would merge two "
        "angles into one; rename the deviation in the fixture file other.yaml (and where its chain or correction "
        "uses it)")


def test_distinct_names_keep_every_angle(folder):
    """The control: renamed apart, the mounting has the table's three deviations and its fixture's own, each with
    its file's value."""
    renamed_fixture(folder, "beta")
    plan = load_plan(plan_with_mounting(folder))
    arcsec = 3.141592653589793 / 180 / 3600
    assert plan.mounting("second").deviations == pytest.approx(
        {"nonorth": 12 * arcsec, "level_n": 8 * arcsec, "level_e": -5 * arcsec, "beta": 7200 * arcsec})


def test_cli_refuses_the_clash_with_exit_2_and_writes_nothing(folder, run_cli):
    renamed_fixture(folder, "level_n")
    plan = plan_with_mounting(folder)
    status, out, err = run_cli("simulate", plan, "--truth", FIXTURES / "truth" / "industrial.yaml", "--out", "run")
    assert status == 2 and out == "" and "Traceback" not in err
    assert "plan.yaml:7:14: mountings[0].fixture: deviation 'level_n' of fixture 'other'" in err
    assert not (folder / "run").exists()


def station_with(folder: Path, text: str) -> Path:
    path = folder / "station.yaml"
    path.write_text(text.replace("../", f"{STATION.parents[1]}/"))
    return path


def test_station_fixture_deviation_named_like_the_turntables(folder):
    renamed_fixture(folder, "nonorth")
    station = station_with(folder, STATION.read_text().replace("fixture: ../fixtures/flat.yaml",
                                                               f"fixture: {folder / 'other.yaml'}"))
    assert error_of(load, station) == (
        f"other.yaml:{line_of(folder / 'other.yaml', '  - name: nonorth')}:5: deviations[0]: deviation 'nonorth' of "
        f"fixture 'other' has the name of a deviation of turntable 'two_axis_nonorthogonal' "
        f"(at {TABLE}:{line_of(TABLE, '  - name: nonorth')}:5): one name cannot stand for two angles; rename one of "
        f"them in its file (other.yaml or {TABLE}); the turntable's, the station's and the fixture's deviations need "
        "distinct names")


def test_station_deviation_named_like_the_turntables(folder):
    station = station_with(folder, STATION.read_text().replace("level_n", "nonorth"))
    assert error_of(load, station) == (
        f"station.yaml:{line_of(station, '  - name: nonorth')}:5: deviations[0]: deviation 'nonorth' of station "
        f"'flat_nonorthogonal' has the name of a deviation of turntable 'two_axis_nonorthogonal' "
        f"(at {TABLE}:{line_of(TABLE, '  - name: nonorth')}:5): one name cannot stand for two angles; rename one of "
        f"them in its file (station.yaml or {TABLE}); the turntable's, the station's and the fixture's deviations "
        "need distinct names")


def test_a_mounting_on_another_fixture_shares_the_tables_deviations(folder):
    """The mirror image of the clash: the table's deviations are one set of angles for every mounting (one table),
    so the identifiability and the joint estimate have one parameter each, not one per mounting (before:
    `second.nonorth`, `second.level_n`, `second.level_e` besides `nonorth`, `level_n`, `level_e`)."""
    import numpy as np

    from fixturegen.calibration.observability import PlanFunctions
    from fixturegen.calibration.reference import ReferenceModel
    from fixturegen.derivation.derive import derive_mounting

    renamed_fixture(folder, "beta")
    plan = load_plan(plan_with_mounting(folder))
    functions = PlanFunctions.from_plan(plan)
    assert functions.parameter_names == ["nonorth", "level_n", "level_e", "alpha", "second.beta", "A"]
    # Moving a table deviation moves both mountings' references as their own derivations say.
    rng = np.random.default_rng(5)
    tilt, index = rng.uniform(-3, 3, (2, 50))
    step = functions.measured.copy()
    step[0] += 40 * 3.141592653589793 / 180 / 3600  # nonorth + 40 arcsec
    for name, own in (("default", "alpha"), ("second", "beta")):
        values = dict(zip(["nonorth", "level_n", "level_e", own], functions.local(step, name)[:-1]))
        want, _ = ReferenceModel(derive_mounting(plan, name), values, functions="lambdify").static(tilt, index)
        got, _ = functions.references(tilt, index, 0.0, 0.0, step, mounting=name)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_the_truths_table_deviations_hold_on_another_fixture(folder):
    """The simulator's side: a truth's `station.deviations` of the table (here nonorth) apply to a mounting on
    another fixture too; before, that mounting kept the measured 12 arcsec while the default one had the truth's."""
    from fixturegen.calibration.simulate import load_truth, true_deviations

    renamed_fixture(folder, "beta")
    plan = load_plan(plan_with_mounting(folder))
    truth = folder / "truth.yaml"
    truth.write_text((FIXTURES / "truth" / "industrial.yaml").read_text().rstrip("\n")
                     + "\nstation:\n  deviations: {nonorth: 20 arcsec, alpha: 2.1 deg}\n")
    truth = load_truth(truth)
    arcsec = 3.141592653589793 / 180 / 3600
    assert true_deviations(plan, truth, "default")["nonorth"] == pytest.approx(20 * arcsec)
    second = true_deviations(plan, truth, "second")
    assert second["nonorth"] == pytest.approx(20 * arcsec) and second["level_n"] == pytest.approx(8 * arcsec)
    assert "alpha" not in second and second["beta"] == pytest.approx(7200 * arcsec)  # its fixture's own: declared


def test_a_table_deviation_a_mounting_declares_anew_is_its_own(folder):
    """A plan that declares a table deviation for a mounting (the base re-levelled between mountings) says it
    differs there: that mounting gets its own parameter with the declared value; the others stay shared."""
    from fixturegen.calibration.observability import PlanFunctions

    renamed_fixture(folder, "beta")
    path = plan_with_mounting(folder)
    path.write_text(path.read_text().replace("    fixture: other.yaml\n",
                                             "    fixture: other.yaml\n    deviations: {level_n: 3 arcsec}\n"))
    functions = PlanFunctions.from_plan(load_plan(path))
    assert functions.parameter_names == ["nonorth", "level_n", "level_e", "alpha", "second.level_n", "second.beta",
                                         "A"]
    arcsec = 3.141592653589793 / 180 / 3600
    assert functions.measured[1] == pytest.approx(8 * arcsec) and functions.measured[4] == pytest.approx(3 * arcsec)


def test_a_table_deviation_declared_anew_keeps_its_value_in_the_simulator(folder):
    from fixturegen.calibration.simulate import load_truth, true_deviations

    renamed_fixture(folder, "beta")
    path = plan_with_mounting(folder)
    path.write_text(path.read_text().replace("    fixture: other.yaml\n",
                                             "    fixture: other.yaml\n    deviations: {level_n: 3 arcsec}\n"))
    plan = load_plan(path)
    truth = folder / "truth.yaml"
    truth.write_text((FIXTURES / "truth" / "industrial.yaml").read_text().rstrip("\n")
                     + "\nstation:\n  deviations: {level_n: 9 arcsec, level_e: -6 arcsec}\n")
    truth = load_truth(truth)
    arcsec = 3.141592653589793 / 180 / 3600
    default, second = (true_deviations(plan, truth, name) for name in ("default", "second"))
    assert default["level_n"] == pytest.approx(9 * arcsec) and second["level_n"] == pytest.approx(3 * arcsec)
    assert default["level_e"] == second["level_e"] == pytest.approx(-6 * arcsec)
