"""Compiled plans (calibration/compiled.py): calibrating from the cached plan gives the same calibration as
from the YAML, needs no sympy, and is never used once a file it was made from has changed."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT
from fixturegen.calibration.compiled import entry_path, load_plan_for_calibration
from fixturegen.calibration.estimator import CalibrationModel
from fixturegen.calibration.recording import write_recording
from fixturegen.calibration.run import calibrate_plan
from fixturegen.calibration.simulate import load_truth, simulate
from fixturegen.model.plan import load_plan

FULL = CalibrationModel(accelerometer_K2=True, gyroscope_G=True)


def copy_tree(tmp_path: Path) -> Path:
    """The shipped fixtures folder, copied (the tests edit files in it)."""
    target = tmp_path / "fixtures"
    for path in (ROOT / "fixtures").rglob("*.yaml"):
        out = target / path.relative_to(ROOT / "fixtures")
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(path.read_bytes())
    return target


def other_fixture_plan(fixtures: Path) -> Path:
    """standard_special45 with its first four tests repeated on the flat fixture (a mounting on another
    fixture: lambdify's functions, no generated code)."""
    text = (fixtures / "plans" / "standard_special45.yaml").read_text()
    text = text.replace("name: standard_special45", "name: other_fixture")
    extra = "".join(f"  - {{id: {100 + k}, type: static, tilt: 0 deg, index: {90 * k} deg, duration: 30 s, "
                    "mounting: flat_plate}\n" for k in range(4))
    text = text.replace("tests:\n", "mountings:\n  - name: flat_plate\n    fixture: ../fixtures/flat.yaml\n"
                        "    rotation:\n      - z: 90 deg\ntests:\n", 1) + extra
    path = fixtures / "plans" / "other_fixture.yaml"
    path.write_text(text)
    return path


def results_equal(a, b) -> None:
    for triad in ("accelerometer", "gyroscope"):
        assert np.array_equal(a.solutions[triad].theta, b.solutions[triad].theta), triad
        assert np.array_equal(a.solutions[triad].covariance, b.solutions[triad].covariance), triad


@pytest.mark.parametrize("name", ["standard_flat", "two_mountings_special45", "other_fixture"])
def test_the_cached_plan_calibrates_as_the_yaml_does(tmp_path, name):
    fixtures = copy_tree(tmp_path)
    path = other_fixture_plan(fixtures) if name == "other_fixture" else fixtures / "plans" / f"{name}.yaml"
    plan = load_plan(path)
    truth = load_truth(ROOT / "fixtures" / "truth" / "industrial.yaml")
    recording = simulate(plan, truth, 7, progress=False)

    first = load_plan_for_calibration(path)  # compiles and writes the entry
    assert entry_path(path).is_file()
    cached = load_plan_for_calibration(path)
    assert type(cached.station).__name__ == "StationSummary"  # from the cache, not the YAML
    assert cached.station.source_hash() == plan.station.source_hash()
    assert [t.id for t in cached.tests] == plan.test_ids
    for variant in (True, False):
        want = calibrate_plan(plan, recording, FULL, compensation=variant, progress=False)
        for got in (calibrate_plan(first, recording, FULL, compensation=variant, progress=False),
                    calibrate_plan(cached, recording, FULL, compensation=variant, progress=False)):
            results_equal(got.result, want.result)
            results_equal(got.comparison, want.comparison)
            assert got.identifiability.text() == want.identifiability.text()
            assert got.hashes == want.hashes


def test_an_edited_file_is_compiled_again(tmp_path):
    fixtures = copy_tree(tmp_path)
    path = fixtures / "plans" / "standard_flat.yaml"
    before = load_plan_for_calibration(path)
    measured = before.__dict__["_compiled"].reference_models["measured"]["default"].deviations["alpha"]
    fixture = fixtures / "fixtures" / "flat.yaml"
    text = fixture.read_text()
    assert "    value: 2 deg\n" in text  # the shipped measurement of alpha
    fixture.write_text(text.replace("    value: 2 deg\n", "    value: 0.5 deg\n", 1))
    after = load_plan_for_calibration(path)
    assert type(after.station).__name__ == "Station"  # loaded from the YAML again
    changed = after.__dict__["_compiled"].reference_models["measured"]["default"].deviations["alpha"]
    assert changed == pytest.approx(np.radians(0.5), abs=1e-15) and measured == pytest.approx(np.radians(2))
    again = load_plan_for_calibration(path)
    assert type(again.station).__name__ == "StationSummary"
    assert again.__dict__["_compiled"].reference_models["measured"]["default"].deviations["alpha"] == changed


def test_a_broken_entry_is_replaced(tmp_path):
    fixtures = copy_tree(tmp_path)
    path = fixtures / "plans" / "standard_flat.yaml"
    load_plan_for_calibration(path)
    entry = entry_path(path)
    for garbage in (b"not a pickle", pickle.dumps({"code": "another fixturegen"}), b""):
        entry.write_bytes(garbage)
        plan = load_plan_for_calibration(path)
        assert type(plan.station).__name__ == "Station"
        assert type(pickle.loads(entry.read_bytes())["plan"].station).__name__ == "StationSummary"


def test_bad_input_is_still_reported_with_its_line(tmp_path):
    fixtures = copy_tree(tmp_path)
    path = fixtures / "plans" / "standard_flat.yaml"
    load_plan_for_calibration(path)
    path.write_text(path.read_text().replace("sample_rate: 200 Hz", "sample_rate: fast"))
    from fixturegen.errors import FixtureError

    with pytest.raises(FixtureError) as error:
        load_plan_for_calibration(path)
    assert error.value.location.line == next(i for i, line in enumerate(path.read_text().splitlines(), 1)
                                             if line.startswith("sample_rate"))


def test_calibrate_from_the_cache_imports_no_sympy(tmp_path):
    """The second `fixturegen calibrate` of a plan runs without sympy and the YAML reader."""
    fixtures = copy_tree(tmp_path)
    path = fixtures / "plans" / "standard_flat.yaml"
    recording = simulate(load_plan(path), load_truth(ROOT / "fixtures" / "truth" / "industrial.yaml"), 3,
                         progress=False)
    npz = tmp_path / "recording.npz"
    write_recording(npz, recording)
    script = ("import sys\nfrom fixturegen.cli import main\n"
              f"code = main(['calibrate', {str(path)!r}, {str(npz)!r}, '--out', sys.argv[1]])\n"
              "print(__import__('json').dumps({'code': code, 'loaded': sorted(m for m in ('sympy', 'ruamel', "
              "'casadi', 'jinja2') if m in sys.modules)}))\n")
    env = dict(os.environ, FIXTUREGEN_CACHE_DIR=str(tmp_path / "cache"))
    runs = [json.loads(subprocess.run([sys.executable, "-c", script, str(tmp_path / f"out{k}")], env=env,
                                      capture_output=True, text=True, check=True, cwd=ROOT).stdout.splitlines()[-1])
            for k in range(2)]
    assert runs[0]["code"] == 0 and {"ruamel", "sympy"} <= set(runs[0]["loaded"])  # it loads and derives
    assert runs[1] == {"code": 0, "loaded": []}
    first, second = (json.loads((tmp_path / f"out{k}" / "calibration.json").read_text()) for k in range(2))
    for document in (first, second):
        document.pop("created")
    assert first == second


def test_an_entry_of_another_fixturegen_is_removed(tmp_path, monkeypatch):
    """An upgrade (another code hash) leaves one entry per plan file, not one per version."""
    from fixturegen.calibration import compiled

    monkeypatch.setenv("FIXTUREGEN_CACHE_DIR", str(tmp_path / "cache"))  # this test's entries only
    fixtures = copy_tree(tmp_path)
    path = fixtures / "plans" / "standard_flat.yaml"
    load_plan_for_calibration(path)
    old = entry_path(path)
    other_plan = fixtures / "plans" / "standard_special45.yaml"
    load_plan_for_calibration(other_plan)
    monkeypatch.setattr(compiled, "code_hash", lambda: "f" * 64)  # the next version of fixturegen
    load_plan_for_calibration(path)
    assert not old.exists() and entry_path(path).is_file() and entry_path(path) != old
    assert sorted(p.name.split("-")[0] for p in old.parent.glob("*.pickle")) == ["standard_flat", "standard_special45"]



def test_a_cache_that_cannot_be_written_costs_time_only(tmp_path, monkeypatch):
    blocked = tmp_path / "not-a-folder"
    blocked.write_text("a file where the cache folder would be")
    monkeypatch.setenv("FIXTUREGEN_CACHE_DIR", str(blocked))
    fixtures = copy_tree(tmp_path)
    path = fixtures / "plans" / "standard_flat.yaml"
    for _ in range(2):
        plan = load_plan_for_calibration(path)
        assert type(plan.station).__name__ == "Station" and "_compiled" in plan.__dict__
    assert blocked.read_text() == "a file where the cache folder would be"


# --- the other variant's references, turned ---------------------------------------------------------

def test_the_flat_fixture_turns_its_body_by_alpha_about_x():
    """Without compensation the flat fixture's references are those with it, turned by alpha (2 deg in the
    fixture file) about body x: C_T^B = Ry(90) Rz(index + alpha), so the turn is Ry(90) Rz(-alpha) Ry(90)^T."""
    from rotations import rx, ry, rz

    from fixturegen.calibration.segments import constant_turn, reference_models

    plan = load_plan(ROOT / "fixtures" / "plans" / "standard_flat.yaml")
    measured, zero = reference_models(plan, "measured"), reference_models(plan, "zero")
    alpha = np.radians(2.0)
    want = ry(np.pi / 2) @ rz(-alpha) @ ry(np.pi / 2).T
    assert np.allclose(want, rx(alpha), atol=1e-15) or np.allclose(want, rx(-alpha), atol=1e-15)
    np.testing.assert_allclose(constant_turn(measured["default"], zero["default"]), want, atol=1e-14)
    np.testing.assert_allclose(constant_turn(zero["default"], measured["default"]), want.T, atol=1e-14)


def test_table_deviations_are_not_a_turn(tmp_path):
    """A turntable's axis errors change the references differently at each table angle: no constant turn,
    and the other variant is evaluated (flat_nonorthogonal: non-orthogonal axes and a tilted base)."""
    from fixturegen.calibration.segments import constant_turn, reference_models

    fixtures = copy_tree(tmp_path)
    path = fixtures / "plans" / "standard_flat.yaml"
    path.write_text(path.read_text().replace("stations/flat.yaml", "stations/flat_nonorthogonal.yaml"))
    plan = load_plan(path)
    assert constant_turn(reference_models(plan, "measured")["default"], reference_models(plan, "zero")["default"]) is None


@pytest.mark.parametrize("name", ["standard_flat", "two_mountings_special45"])
def test_the_turned_comparison_is_the_evaluated_one(name):
    """calibrate_plan's other variant (turned references) against segments evaluated without deviations."""
    from fixturegen.calibration.estimator import calibrate
    from fixturegen.calibration.segments import reference_models, segments

    plan = load_plan(ROOT / "fixtures" / "plans" / f"{name}.yaml")
    recording = simulate(plan, load_truth(ROOT / "fixtures" / "truth" / "industrial.yaml"), 11, progress=False)
    for compensation in (True, False):
        run = calibrate_plan(plan, recording, FULL, compensation=compensation, progress=False)
        direct = calibrate(segments(plan, recording, reference_models(plan, "zero" if compensation else "measured")),
                           FULL, progress=False)
        for triad in ("accelerometer", "gyroscope"):
            got, want = run.comparison.solutions[triad], direct.solutions[triad]
            np.testing.assert_allclose(got.theta, want.theta, rtol=1e-9, atol=1e-9 * np.abs(want.theta).max())
            np.testing.assert_allclose(got.sigma, want.sigma, rtol=1e-9)
        assert run.comparison.mean_absolute_error().keys() == direct.mean_absolute_error().keys()
        for triad, values in direct.mean_absolute_error().items():
            np.testing.assert_allclose(run.comparison.mean_absolute_error()[triad], values, rtol=1e-9)
