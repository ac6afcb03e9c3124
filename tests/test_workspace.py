"""A workspace in the engineer's own repository: init, commands that find it, what they do with no
paths, and what they say outside one; apply; calibration.json's provenance and schema; a fixture
with no deviations end to end."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT
from fixturegen import resources
from fixturegen.cli import main
from fixturegen.calibration.imu_model import AccelerometerModel, GyroModel, ImuModel
from fixturegen.calibration.report import validate_calibration


def run(capsys, *args):
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture
def workspace(tmp_path, monkeypatch, capsys):
    assert run(capsys, "init", tmp_path / "ws", "--example", "flat")[0] == 0
    monkeypatch.chdir(tmp_path / "ws")
    return tmp_path / "ws"


def test_init_writes_the_example_layout_a_readme_and_ci(tmp_path, capsys):
    status, out, _ = run(capsys, "init", tmp_path / "ws", "--example", "special45")
    assert status == 0 and "wrote a fixturegen workspace" in out
    files = sorted(p.relative_to(tmp_path / "ws").as_posix() for p in (tmp_path / "ws").rglob("*") if p.is_file())
    assert files == [".github/workflows/fixturegen.yml", "README.md", "ci/fixturegen-check.sh", "fixturegen.toml",
                     "fixtures/fixtures/special45.yaml", "fixtures/plans/paper_special45.yaml",
                     "fixtures/plans/standard_special45.yaml", "fixtures/plans/two_mountings_special45.yaml",
                     "fixtures/stations/special45.yaml", "fixtures/truth/paper_special45.yaml",
                     "fixtures/truth/paper_special45_k2.yaml", "fixtures/truth/two_mountings_special45.yaml",
                     "fixtures/turntables/two_axis.yaml"]
    # The example files are the repository's, byte for byte, at the same relative paths.
    for name in files:
        if name.startswith("fixtures/"):
            assert (tmp_path / "ws" / name).read_bytes() == (ROOT / name).read_bytes()
    ci = (tmp_path / "ws" / "ci" / "fixturegen-check.sh").read_text()
    assert "fixturegen verify" in ci and "fixturegen check" in ci and os.access(tmp_path / "ws" / "ci" / "fixturegen-check.sh", os.X_OK)
    assert "fixturegen check" in (tmp_path / "ws" / ".github" / "workflows" / "fixturegen.yml").read_text()


def test_init_into_an_existing_repository_keeps_what_is_there(tmp_path, capsys, monkeypatch):
    # The engineer's own repository, initialised in place: `fixturegen init .` (renaming "." cannot work).
    repo = tmp_path / "repo"
    (repo / ".git").mkdir(parents=True)
    (repo / "notes.txt").write_text("mine")
    monkeypatch.chdir(repo)
    status, out, _ = run(capsys, "init", ".", "--example", "flat")
    assert status == 0
    assert out.strip() == ("wrote a fixturegen workspace to . (12 files); next: read README.md, edit fixtures/, "
                           "then `fixturegen verify`")
    assert (repo / "notes.txt").read_text() == "mine" and (repo / ".git").is_dir()
    assert (repo / "fixtures" / "stations" / "flat.yaml").read_bytes() == (ROOT / "fixtures" / "stations" / "flat.yaml").read_bytes()
    assert os.access(repo / "ci" / "fixturegen-check.sh", os.X_OK)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["repo"]  # no staging folder beside it
    assert run(capsys, "verify", "--points", "10")[0] == 0  # a workspace commands find


def test_init_keeps_a_repositorys_readme_and_writes_its_guide_beside_it(tmp_path, capsys):
    (tmp_path / "ws").mkdir()
    (tmp_path / "ws" / "README.md").write_text("# My firmware\n")
    status, out, _ = run(capsys, "init", tmp_path / "ws", "--example", "flat")
    assert status == 0 and f"cd {tmp_path / 'ws'}, read FIXTUREGEN.md, edit fixtures/" in out
    assert (tmp_path / "ws" / "README.md").read_text() == "# My firmware\n"
    assert "fixturegen verify" in (tmp_path / "ws" / "FIXTUREGEN.md").read_text()


def test_init_refuses_to_overwrite_and_writes_nothing(tmp_path, capsys):
    (tmp_path / "ws" / "fixtures").mkdir(parents=True)
    (tmp_path / "ws" / "fixturegen.toml").write_text("mine")
    status, _, err = run(capsys, "init", tmp_path / "ws", "--example", "flat")
    assert status == 2
    assert err.strip() == (f"fixturegen: {tmp_path / 'ws'}: already holds fixturegen.toml; fixturegen init does not "
                           "overwrite; move them away first, or give a new folder name")
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == ["ws", "ws/fixturegen.toml",
                                                                                        "ws/fixtures"]
    assert (tmp_path / "ws" / "fixturegen.toml").read_text() == "mine"


def test_init_into_an_existing_folder_leaves_nothing_when_a_write_fails(tmp_path, capsys, monkeypatch):
    import fixturegen.atomic as atomic

    (tmp_path / "ws").mkdir()
    written = []
    real = atomic.atomic_write_all

    def failing(writers):
        def fail(temporary):
            raise OSError(28, "No space left on device")
        paths = list(writers)
        written.extend(paths)
        return real({**writers, paths[-1]: fail})

    monkeypatch.setattr(atomic, "atomic_write_all", failing)
    status, _, err = run(capsys, "init", tmp_path / "ws", "--example", "flat")
    assert status == 2 and written
    assert err.strip() == ("fixturegen: No space left on device; check the free space and permissions of the "
                           "folders it reads and writes")
    assert list((tmp_path / "ws").iterdir()) == []  # neither files nor the folders made for them


def test_every_example_file_belongs_to_an_example():
    from fixturegen.workspace import example_files

    shipped = {p.relative_to(resources.examples_dir()).as_posix() for p in resources.examples_dir().rglob("*.yaml")}
    assert shipped == set(example_files("all"))


def test_commands_with_no_paths_work_on_the_whole_workspace_from_a_subfolder(workspace, monkeypatch, capsys):
    monkeypatch.chdir(workspace / "fixtures" / "plans")  # found upwards
    status, out, _ = run(capsys, "verify", "--points", "10")
    assert status == 0
    assert out.count("properties hold") + out.count("hold") >= 3  # turntable, fixture, station
    assert run(capsys, "generate")[0] == 0
    assert (workspace / "generated" / "flat" / "c" / "flat.h").is_file()
    status, out, _ = run(capsys, "check", "--points", "10")
    assert status == 0 and "flat: fresh, all properties hold" in out


def test_workspace_option_and_the_folders_named_in_fixturegen_toml(tmp_path, capsys, monkeypatch):
    run(capsys, "init", tmp_path / "ws", "--example", "flat")
    (tmp_path / "ws" / "fixtures").rename(tmp_path / "ws" / "yaml")
    (tmp_path / "ws" / "fixturegen.toml").write_text('[workspace]\nfixtures = "yaml"\ngenerated = "firmware/gen"\n')
    monkeypatch.chdir(tmp_path)
    assert run(capsys, "--workspace", tmp_path / "ws", "generate")[0] == 0
    assert (tmp_path / "ws" / "firmware" / "gen" / "flat" / "c" / "flat.c").is_file()


def test_outside_a_workspace_with_no_paths_says_what_was_looked_for_where(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for command in ("verify", "generate", "check"):
        status, out, err = run(capsys, command)
        assert status == 2 and out == ""
        assert f"fixturegen: {tmp_path}: {command} with no " in err
        assert "not inside a workspace (no fixturegen.toml in this folder or any folder above it)" in err


def test_a_workspace_without_stations_is_an_error_not_silence(tmp_path, monkeypatch, capsys):
    (tmp_path / "fixturegen.toml").write_text("[workspace]\n")
    (tmp_path / "fixtures").mkdir()
    monkeypatch.chdir(tmp_path)
    for command in ("generate", "check"):
        status, _, err = run(capsys, command)
        assert status == 2 and "no station files below this folder" in err
    status, _, err = run(capsys, "verify")
    assert status == 2 and "no turntable, fixture or station files below this folder" in err


def test_bad_fixturegen_toml_names_line_and_key(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "fixturegen.toml").write_text('[workspace]\nfixtures = "fixtures"\ngenerated = \n')
    status, _, err = run(capsys, "generate")
    assert status == 2 and f"{tmp_path / 'fixturegen.toml'}:3:" in err and "not valid TOML" in err
    (tmp_path / "fixturegen.toml").write_text('[workspace]\nfixture = "fixtures"\n')
    status, _, err = run(capsys, "generate")
    assert status == 2 and "workspace.fixture: unknown key 'fixture'; valid keys: fixtures, generated" in err


def test_a_broken_file_does_not_stop_work_on_an_unrelated_named_station(workspace, capsys):
    (workspace / "fixtures" / "stations" / "broken.yaml").write_text("kind: station\nname: [unclosed\n")
    (workspace / "fixtures" / "plans" / "broken_plan.yaml").write_text("kind: plan\nname: x\nstation: nowhere.yaml\n")
    status, out, err = run(capsys, "generate", "flat")
    assert status == 0 and "generated/flat" in out
    assert "broken_plan.yaml" in err and "calibrator is left out" in err
    # The whole workspace, though, is refused while a file is broken.
    status, _, err = run(capsys, "generate")
    assert status == 2 and "broken" in err


def test_check_fails_when_a_template_changed_and_generated_was_not_regenerated(workspace, capsys, monkeypatch, tmp_path):
    assert run(capsys, "generate")[0] == 0
    edited = tmp_path / "templates"
    import shutil

    shutil.copytree(resources.templates_dir(), edited)
    header = edited / "c" / "header.h.j2"
    header.write_text(header.read_text() + "\n/* a template edit */\n")
    monkeypatch.setattr(resources, "templates_dir", lambda: edited)
    resources.templates_hash.cache_clear()
    try:
        status, out, _ = run(capsys, "check", "--points", "10")
    finally:
        resources.templates_hash.cache_clear()
    assert status == 1 and "flat: STALE" in out and "changed: c/flat.h" in out
    # Every generated file names the generator hash, which covers the edit: the numpy module too.
    assert "changed: python/flat.py" in out


# --- apply ------------------------------------------------------------------------------------------

def _model(k2: bool, g: bool) -> ImuModel:
    rng = np.random.default_rng(5)
    return ImuModel(AccelerometerModel(rng.normal(0, 3e-3, 3), rng.normal(0, 5e-4, (3, 3)),
                                       rng.normal(0, 2e-5, 3) if k2 else None),
                    GyroModel(rng.normal(0, 1e-5, 3), rng.normal(0, 5e-4, (3, 3)),
                              rng.normal(0, 1e-6, (3, 3)) if g else None))


@pytest.mark.parametrize("k2, g", [(False, False), (True, True)])
def test_apply_inverts_the_documented_forward_model(k2, g):
    """f_meas = b + (I + K) f + K2 (f*f), w_meas = b + (I + K) w + G f, written out here, then inverted."""
    model = _model(k2, g)
    rng = np.random.default_rng(2)
    f = rng.normal(0, 9.8, (200, 3))  # negative components too: f*f, not f*|f|
    w = rng.normal(0, 1.0, (200, 3))
    acc, gyr = model.accelerometer, model.gyroscope
    f_meas = acc.bias + f @ (np.eye(3) + acc.K).T + (acc.K2 * f * f if k2 else 0)
    w_meas = gyr.bias + w @ (np.eye(3) + gyr.K).T + (f @ gyr.G.T if g else 0)
    f_back, w_back = model.apply(f_meas, w_meas)
    np.testing.assert_allclose(f_back, f, rtol=0, atol=1e-12)
    np.testing.assert_allclose(w_back, w, rtol=0, atol=1e-13)


def test_apply_command_keeps_the_columns_and_formats(tmp_path, capsys, small_plan_path, noise_free_truth):
    truth = noise_free_truth(output="increments")
    assert run(capsys, "simulate", small_plan_path, "--truth", truth, "--out", tmp_path / "sim", "--seed", "1",
               "--csv")[0] == 0
    assert run(capsys, "calibrate", small_plan_path, tmp_path / "sim" / "recording.npz", "--out", tmp_path / "cal",
               "--K2", "--G")[0] == 0
    for source, target in (("recording.csv", "out.npz"), ("recording.npz", "out.csv")):
        status, out, _ = run(capsys, "apply", tmp_path / "cal" / "calibration.json", tmp_path / "sim" / source,
                             "--out", tmp_path / target)
        assert status == 0 and "calibrated samples" in out
    header = (tmp_path / "out.csv").read_text().split("\n")[0].split(",")
    assert header == (tmp_path / "sim" / "recording.csv").read_text().split("\n")[0].split(",")
    assert "dv_x" in header and "acc_x" not in header  # increments stay increments
    assert sorted(np.load(tmp_path / "out.npz").files) == sorted(header)
    status, _, err = run(capsys, "apply", tmp_path / "cal" / "calibration.json", tmp_path / "sim" / "recording.npz",
                         "--out", tmp_path / "out.txt")
    assert status == 2 and "unknown output format '.txt'; name the output file .csv or .npz" in err
    (tmp_path / "bad.json").write_text('{"schema": "fixturegen.calibration/1",\n "station": 3}')
    status, _, err = run(capsys, "apply", tmp_path / "bad.json", tmp_path / "sim" / "recording.npz", "--out",
                         tmp_path / "x.npz")
    assert status == 2 and str(tmp_path / "bad.json") in err and not (tmp_path / "x.npz").exists()
    raw = (tmp_path / "sim" / "recording.npz").read_bytes()
    for named in (tmp_path / "sim" / "recording.npz", tmp_path / "sim" / ".." / "sim" / "recording.npz"):
        status, _, err = run(capsys, "apply", tmp_path / "cal" / "calibration.json", tmp_path / "sim" / "recording.npz",
                             "--out", named)
        assert status == 2 and err.strip() == (f"fixturegen: --out: {named} is the input recording; give a new file "
                                               "name for the calibrated outputs (e.g. recording_calibrated.npz)")
    assert (tmp_path / "sim" / "recording.npz").read_bytes() == raw
    (tmp_path / "afile").write_text("")
    status, _, err = run(capsys, "apply", tmp_path / "cal" / "calibration.json", tmp_path / "sim" / "recording.npz",
                         "--out", tmp_path / "afile" / "x.npz")
    assert status == 2 and err.strip() == (f"fixturegen: --out: {tmp_path / 'afile'} is a file, not a folder; give the "
                                           "output file a path in folders (missing ones are created)")


# --- calibration.json -----------------------------------------------------------------------------

def test_calibration_json_carries_provenance_and_validates(tmp_path, capsys, small_plan_path, noise_free_truth,
                                                           monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1781000000")  # 2026-06-09T10:13:20Z
    run(capsys, "simulate", small_plan_path, "--truth", noise_free_truth(), "--out", tmp_path / "sim", "--seed", "1")
    for name, extra in (("a", ["--device-id", "SN-0042"]), ("b", [])):
        assert run(capsys, "calibrate", small_plan_path, tmp_path / "sim" / "recording.npz", "--out",
                   tmp_path / name, *extra)[0] == 0
    a = json.loads((tmp_path / "a" / "calibration.json").read_text())
    b = json.loads((tmp_path / "b" / "calibration.json").read_text())
    assert (a["station"], a["plan"], a["created"], a["device_id"]) == ("special45", "small", "2026-06-09T10:13:20Z",
                                                                      "SN-0042")
    assert b["device_id"] is None and a["fixturegen_version"] == __import__("fixturegen").__version__
    validate_calibration(a)
    schema = json.loads((resources.schema_dir() / "calibration.json").read_text())
    assert set(schema["required"]) <= set(a)
    import jsonschema

    # The writer's check (fastjsonschema) and the reader's (jsonschema, apply.load_calibration) agree.
    reader = jsonschema.Draft202012Validator(schema)
    assert reader.is_valid(a) and reader.is_valid(b)
    validate_calibration(b)
    gyro = a["gyroscope"]
    for broken in ({**a, "created": "yesterday"}, {k: v for k, v in a.items() if k != "device_id"},
                   {**a, "accelerometer": {**a["accelerometer"], "bias": [1.0, 2.0]}},
                   {**a, "accelerometer": {**a["accelerometer"], "bias": [1.0, 2.0, "3"]}},
                   {**a, "gyroscope": {**gyro, "K": gyro["K"][:2]}}, {**a, "schema": "fixturegen.calibration/2"},
                   {**a, "hashes": {**a["hashes"], "plan": "abc"}}, {**a, "device_id": 42}, [a]):
        assert not reader.is_valid(broken)
        with pytest.raises(ValueError):
            validate_calibration(broken)
    report = (tmp_path / "a" / "report.md").read_text()
    assert "Model: accelerometer: bias + full 9-term K (scale factors and misalignments); gyroscope: bias" in report
    assert "{'accelerometer_K'" not in report


# --- a fixture with no deviations ---------------------------------------------------------------------

LYING = """kind: fixture
name: lying
description: The IMU lies flat on the inner table, axes along the table's.
chain:
  - z: index
deviations: []
"""


def test_a_fixture_without_deviations_works_end_to_end(workspace, capsys):
    fixtures = workspace / "fixtures"
    (fixtures / "fixtures" / "lying.yaml").write_text(LYING)
    station = (fixtures / "stations" / "flat.yaml").read_text().replace("name: flat", "name: lying")
    (fixtures / "stations" / "lying.yaml").write_text(station.replace("../fixtures/flat.yaml", "../fixtures/lying.yaml"))
    plan = (fixtures / "plans" / "standard_flat.yaml").read_text().replace("name: standard_flat", "name: standard_lying")
    (fixtures / "plans" / "standard_lying.yaml").write_text(plan.replace("../stations/flat.yaml", "../stations/lying.yaml"))
    # The shipped industrial truth declares no deviations (the station's as measured): it fits a fixture with none.
    assert "\n  deviations:" not in (fixtures / "truth" / "industrial.yaml").read_text()
    assert run(capsys, "verify", fixtures / "stations" / "lying.yaml")[0] == 0
    assert run(capsys, "generate", "lying")[0] == 0
    assert (workspace / "generated" / "lying" / "calibrator" / "standard_lying").is_dir()
    for command in (["simulate", fixtures / "plans" / "standard_lying.yaml", "--truth", fixtures / "truth" / "industrial.yaml",
                     "--out", "sim", "--seed", "2"],
                    ["calibrate", fixtures / "plans" / "standard_lying.yaml", "sim/recording.npz", "--out", "cal"],
                    ["apply", "cal/calibration.json", "sim/recording.npz", "--out", "applied.npz"]):
        status, out, err = run(capsys, *command)
        assert status == 0, (command, out, err)
    applied = np.load(workspace / "applied.npz")
    g = json.loads(Path(workspace / "sim" / "truth.json").read_text())["gravity_m_s2"]
    errors = [np.linalg.norm([applied[f"acc_{a}"][applied["test_id"] == test].mean() for a in "xyz"]) - g
              for test in range(1, 13)]  # the plan's first twelve tests are static
    assert abs(np.mean(errors)) < 5 * 9.80665e-6  # noise of one 60 s mean is ~7 micro-g; this averages 12


def test_calibrate_says_which_rows_and_tests_reading_left_out(tmp_path, capsys, small_plan_path, noise_free_truth):
    assert run(capsys, "simulate", small_plan_path, "--truth", noise_free_truth(), "--out", tmp_path / "sim",
               "--seed", "1", "--csv")[0] == 0
    lines = (tmp_path / "sim" / "recording.csv").read_text().split("\n")
    header = lines[0].split(",")
    row = lines[6].split(",")  # line 7 of the file: the row an editor shows, as the note names it
    row[header.index("gyr_x")] = "nan"
    lines[6] = ",".join(row)
    (tmp_path / "nan.csv").write_text("\n".join(lines))
    test_id = int(float(row[header.index("test_id")]))
    status, _, err = run(capsys, "calibrate", small_plan_path, tmp_path / "nan.csv", "--out", tmp_path / "cal")
    assert status == 0
    said = f"test {test_id}: 1 row(s) excluded (not finite: gyr_x): rows 7"
    assert f"fixturegen: {tmp_path / 'nan.csv'}: on reading, {said}" in err.splitlines()
    assert f"**Note:** on reading, {said}" in (tmp_path / "cal" / "report.md").read_text().splitlines()


def test_small_command_line_slips_get_one_clear_line(tmp_path, capsys, small_plan_path, noise_free_truth):
    status, _, err = run(capsys, "--workspace", tmp_path / "nowhere", "verify")
    assert status == 2 and err.strip() == (f"fixturegen: {tmp_path / 'nowhere'}: no such folder; give the root folder "
                                           "of a workspace (`fixturegen init DIR` makes one)")
    assert run(capsys, "simulate", small_plan_path, "--truth", noise_free_truth(), "--out", tmp_path / "sim",
               "--seed", "1")[0] == 0
    status, _, err = run(capsys, "calibrate", small_plan_path, tmp_path / "sim" / "recording.npz", "--out",
                         tmp_path / "cal", "--device-id", " ")
    assert status == 2 and err.strip() == ("fixturegen: --device-id: the device id is empty; give the INS's serial "
                                           "number (e.g. --device-id SN-0042), or leave the option out")
    assert not (tmp_path / "cal").exists()
    status, out, _ = run(capsys, "calibrate", small_plan_path, tmp_path / "sim" / "recording.npz", "--out",
                         tmp_path / "cal")
    assert status == 0 and out.splitlines()[-1] == (f"wrote {tmp_path / 'cal' / 'calibration.json'} and "
                                                    f"{tmp_path / 'cal' / 'report.md'} with its residual plots (svg)")
