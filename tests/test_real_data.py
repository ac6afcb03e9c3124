"""A session like a real one (examples/handheld, docs/calibration.md "Real data"): a logger's CSV in deg/s with a
sample counter and a section list, turns by hand at a varying rate, `fixturegen import` then `calibrate`."""

import json
from pathlib import Path

import numpy as np
import pytest

from fixturegen.cli.main import main
from fixturegen.calibration.imu_model import AccelerometerModel, GyroModel, ImuModel
from fixturegen.model.plan import load_plan
from fixturegen.calibration.segments import reference_models
from fixturegen.errors import FixtureError

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "handheld"
FS = 102.4
DEG = np.pi / 180
#: A MEMS-grade INS: mg biases, per-mille scale factors, tenths of a degree misalignments.
TRUTH = ImuModel(AccelerometerModel([0.03, -0.05, 0.08], np.array([[2e-3, 1e-3, -2e-3], [-1e-3, -3e-3, 4e-3],
                                                                   [3e-3, 2e-3, 1e-3]])),
                 GyroModel(np.array([0.3, -0.2, 0.5]) * DEG, np.array([[4e-3, -2e-3, 3e-3], [1e-3, -5e-3, 2e-3],
                                                                       [-3e-3, 4e-3, 6e-3]])))
ACC_NOISE, GYR_NOISE = 2e-3, 0.01 * DEG  # per sample at 102.4 Hz: m/s^2, rad/s


def write_session(directory: Path, seed: int = 3, hand: float = 0.8, encoders: bool = False) -> Path:
    """log.csv and sections.csv of the example plan: every test 1024 samples, the turns at a rate
    varying by +-`hand` of its mean (one full turn over the test's samples), the hand's specific force
    added during the turns, a 16-bit sample counter that wraps; the earth rate is left out (the station
    says earth_rate: false)."""
    plan = load_plan(EXAMPLE / "plan.yaml")
    model = reference_models(plan)["default"]
    rng = np.random.default_rng(seed)
    rows, sections, start = [], [], 0
    for test in plan.tests:
        n = int(round(test.duration_s * FS))
        t = np.arange(n) / FS
        span = n / FS
        tilt, index = np.full(n, test.tilt), np.full(n, test.index)
        tilt_rate = index_rate = np.zeros(n)
        if test.type == "turn":
            angle = test.angle_rad * (t / span - hand * np.sin(2 * np.pi * t / span) / (2 * np.pi))
            rate = test.angle_rad / span * (1 - hand * np.cos(2 * np.pi * t / span))
            if test.axis == "tilt":
                tilt, tilt_rate = test.tilt + angle, rate
            else:
                index, index_rate = test.index + angle, rate
        f, w = model.motion(tilt, index, tilt_rate, index_rate)
        w = w - model.static(tilt, index)[1]  # no earth rate in this world
        acc = TRUTH.accelerometer.forward(f) + rng.standard_normal((n, 3)) * ACC_NOISE
        gyr = TRUTH.gyroscope.forward(w) + rng.standard_normal((n, 3)) * GYR_NOISE
        if test.type == "turn":
            acc = acc + 0.5 * np.sin(3 * np.pi * t / span)[:, None]  # the hand's acceleration
        rows.append(np.column_stack([acc, gyr / DEG] + ([tilt / DEG, index / DEG] if encoders else [])))
        sections.append((test.id, start, start + n))
        start += n
    data = np.vstack(rows)
    counter = (40000 + np.arange(len(data))) % 65536
    lines = ["PacketCounter,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z" + (",Tilt,Index" if encoders else "")]
    lines += [f"{c}," + ",".join(f"{v:.9g}" for v in row) for c, row in zip(counter, data)]
    (directory / "log.csv").write_text("\n".join(lines) + "\n")
    (directory / "sections.csv").write_text("id,start,end\n" + "".join(f"{i},{a},{b}\n" for i, a, b in sections))
    columns = (EXAMPLE / "columns.yaml").read_text()
    if encoders:
        columns += "encoders: {columns: [Tilt, Index], unit: deg}\n"
    (directory / "columns.yaml").write_text(columns)
    return directory / "log.csv"


def imported(tmp_path) -> Path:
    log = write_session(tmp_path)
    assert main(["import", str(log), "--columns", str(tmp_path / "columns.yaml"), "--out",
                 str(tmp_path / "recording.npz")]) == 0
    return tmp_path / "recording.npz"


def test_import_converts_units_counter_and_sections(tmp_path, capsys):
    recording = np.load(imported(tmp_path))
    assert "9216 of 9216 rows in 9 tests" in capsys.readouterr().out
    np.testing.assert_allclose(np.diff(recording["time_s"]), 1 / FS, rtol=1e-12)  # across the counter's wrap
    log = np.loadtxt(tmp_path / "log.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(recording["gyr_y"], log[:, 5] * DEG)
    np.testing.assert_array_equal(recording["acc_z"], log[:, 3])
    assert list(np.unique(recording["test_id"])) == list(range(1, 10))
    assert np.sum(recording["test_id"] == 7) == 1024


def test_calibrate_the_hand_held_session(tmp_path):
    """The turns at a varying rate give the gyro K (the reference is the turn's total angle), the statics
    the accelerometer (the turns do not serve it), within 4 sigma of the truth; the report says the earth
    rate is off and counts the tests per triad."""
    recording = imported(tmp_path)
    out = tmp_path / "cal"
    assert main(["calibrate", str(EXAMPLE / "plan.yaml"), str(recording), "--out", str(out)]) == 0
    document = json.loads((out / "calibration.json").read_text())
    truth = TRUTH.to_dict()
    for triad in ("accelerometer", "gyroscope"):
        for key in ("bias", "K"):
            error = (np.array(document[triad][key]) - np.array(truth[triad][key])) / np.array(
                document[triad]["sigma"][key])
            assert np.all(np.abs(error) < 4), (triad, key, np.round(error, 2))
    # The gyro K is determined to ~1e-4 (a hand-held turn's mean rate is 36 deg/s).
    assert np.max(document["gyroscope"]["sigma"]["K"]) < 3e-4
    report = (out / "report.md").read_text()
    assert "earth_rate: false" in report
    assert "Tests per triad: accelerometer 6 tests (6 static); gyroscope 9 tests (6 static, 3 turn)" in report


def test_without_use_the_hand_motion_moves_the_accelerometer(tmp_path):
    """The reason for `use:`: fitted to the turns too, the accelerometer sees the hand's acceleration."""
    recording = imported(tmp_path)
    plan = tmp_path / "plan.yaml"
    plan.write_text((EXAMPLE / "plan.yaml").read_text().replace(", use: [gyroscope]", "")
                    .replace("station: station.yaml", f"station: {EXAMPLE / 'station.yaml'}"))
    assert main(["calibrate", str(plan), str(recording), "--out", str(tmp_path / "cal"), "--force"]) == 0
    document = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    error = np.abs(np.array(document["accelerometer"]["bias"]) - TRUTH.accelerometer.bias)
    assert np.max(error) > 0.05  # 50 mm/s^2 off: the statics alone are within a few mm/s^2


@pytest.mark.parametrize("azimuth_sigma, dropped", [("1 deg", False), ("180 deg", True)])
def test_earth_rate_false_removes_exactly_the_earth_rate(tmp_path, azimuth_sigma, dropped):
    """`earth_rate: false` takes out exactly the earth rate (|difference| = the published 7.292115e-5 rad/s);
    without the flag an azimuth sigma of 30 deg or more (unknown direction) drops it too."""
    from fixturegen.calibration.recording import read_recording
    from fixturegen.calibration.segments import segments

    recording = imported(tmp_path)
    station = (EXAMPLE / "station.yaml").read_text().replace("  earth_rate: false\n", "").replace(
        "name: handheld", "name: handheld_earth").replace("sigma: 180 deg", f"sigma: {azimuth_sigma}")
    for name in ("station.yaml", "plan.yaml"):
        text = station if name == "station.yaml" else (EXAMPLE / name).read_text()
        (tmp_path / name).write_text(text.replace("../../fixtures", str(EXAMPLE.parents[1] / "fixtures")))
    with_earth, without = load_plan(tmp_path / "plan.yaml"), load_plan(EXAMPLE / "plan.yaml")
    assert with_earth.station.models_earth_rate is not dropped and not without.station.models_earth_rate
    first = segments(with_earth, read_recording(recording, with_earth), reference_models(with_earth))
    second = segments(without, read_recording(recording, without), reference_models(without))
    for a, b in zip(first, second):
        np.testing.assert_allclose(np.linalg.norm(a.w_ref - b.w_ref, axis=1), 0.0 if dropped else 7.292115e-5,
                                   rtol=1e-12, atol=1e-18)
        np.testing.assert_array_equal(a.f_ref, b.f_ref)


@pytest.mark.parametrize("edit, where, message", [
    ("Gyr_Y", "Gyr_Q", "column 'Gyr_Q' is not in the header of"),
    ("unit: deg/s", "unit: degrees/s", "unknown gyroscope unit 'degrees/s'"),
    ("unit: m/s^2}", "unit: counts}", "accelerometer: unit counts needs a scale"),
])
def test_bad_maps_exit_2_naming_the_column(tmp_path, capsys, edit, where, message):
    log = write_session(tmp_path)
    columns = tmp_path / "columns.yaml"
    columns.write_text(columns.read_text().replace(edit, where))
    out = tmp_path / "recording.npz"
    assert main(["import", str(log), "--columns", str(columns), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert message in error and f"{columns}:" in error and "Traceback" not in error
    assert not out.exists() and not list(tmp_path.glob(".recording.npz.*"))


def test_a_bad_value_in_the_log_names_its_line_and_column(tmp_path, capsys):
    log = write_session(tmp_path)
    lines = log.read_text().splitlines()
    cells = lines[100].split(",")
    cells[4] = "n/a"
    lines[100] = ",".join(cells)
    log.write_text("\n".join(lines) + "\n")
    assert main(["import", str(log), "--columns", str(tmp_path / "columns.yaml"), "--out",
                 str(tmp_path / "r.npz")]) == 2
    assert f"{log}:101:1: Gyr_X: 'n/a' is not a number" in capsys.readouterr().err


def test_sections_by_ranges_or_a_test_id_column(tmp_path):
    from fixturegen.calibration.importer import import_log

    log = write_session(tmp_path)
    text = log.read_text().splitlines()
    text[0] += ",Phase"
    text[1:] = [f"{line},{1 + k // 1024 if k < 2048 else 0}" for k, line in enumerate(text[1:])]
    log.write_text("\n".join(text) + "\n")
    base = "kind: columns\nname: m\nsample: {rate: 102.4 Hz}\naccelerometer: {columns: [2, 3, 4], unit: m/s^2}\n" \
           "gyroscope: {columns: [Gyr_X, Gyr_Y, Gyr_Z], unit: deg/s}\n"
    by_column = tmp_path / "by_column.yaml"
    by_column.write_text(base + "tests: {column: Phase, ignore: [0]}\n")
    summary = import_log(log, by_column, tmp_path / "a.npz")
    assert summary.tests == {1: 1024, 2: 1024} and summary.rows_read == 9216
    by_ranges = tmp_path / "by_ranges.yaml"
    by_ranges.write_text(base + "tests:\n  ranges:\n    - {id: 4, start: 10, end: 20}\n"
                         "    - {id: 3, start: 0, end: 10}\n")
    a = import_log(log, by_ranges, tmp_path / "b.npz")
    assert a.tests == {3: 10, 4: 10}
    recording = np.load(tmp_path / "b.npz")
    np.testing.assert_allclose(recording["time_s"], np.arange(20) / FS)  # the row number at the rate
    mistyped = tmp_path / "mistyped.yaml"
    mistyped.write_text(base + "tests: {colum: Phase}\n")
    with pytest.raises(FixtureError) as caught:
        import_log(log, mistyped, tmp_path / "c.npz")
    assert str(caught.value) == (f"{mistyped}:6:9: tests.colum: unknown key 'colum'; did you mean 'column'?; "
                                 "valid keys here: column, file, ignore, ranges")


def test_turns_with_encoders_take_their_angles_from_them(tmp_path):
    """With encoder columns a turn's references are per sample (not mean_only), from the recorded angles."""
    from fixturegen.calibration.recording import read_recording
    from fixturegen.calibration.segments import segments

    log = write_session(tmp_path, encoders=True)
    assert main(["import", str(log), "--columns", str(tmp_path / "columns.yaml"), "--out",
                 str(tmp_path / "recording.npz")]) == 0
    plan = load_plan(EXAMPLE / "plan.yaml")
    tests = segments(plan, read_recording(tmp_path / "recording.npz", plan), reference_models(plan))
    turns = [t for t in tests if t.type == "turn"]
    assert turns and not any(t.mean_only for t in turns) and all(t.from_encoders for t in turns)
    # The reference rate follows the hand's varying rate (the derivative of the encoder angle).
    rate = np.linalg.norm(turns[0].w_ref, axis=1)
    assert rate.max() > 5 * rate.min()
    out = tmp_path / "cal"
    assert main(["calibrate", str(EXAMPLE / "plan.yaml"), str(tmp_path / "recording.npz"), "--out", str(out)]) == 0
    document = json.loads((out / "calibration.json").read_text())
    error = (np.array(document["gyroscope"]["K"]) - TRUTH.gyroscope.K) / np.array(document["gyroscope"]["sigma"]["K"])
    assert np.all(np.abs(error) < 4), np.round(error, 2)


def test_an_encoder_turn_of_the_wrong_angle_is_refused(tmp_path, capsys):
    log = write_session(tmp_path, encoders=True)
    assert main(["import", str(log), "--columns", str(tmp_path / "columns.yaml"), "--out",
                 str(tmp_path / "recording.npz")]) == 0
    plan = tmp_path / "plan.yaml"
    plan.write_text((EXAMPLE / "plan.yaml").read_text().replace("axis: index, turns: 1", "axis: index, turns: 2")
                    .replace("station: station.yaml", f"station: {EXAMPLE / 'station.yaml'}"))
    assert main(["calibrate", str(plan), str(tmp_path / "recording.npz"), "--out", str(tmp_path / "cal")]) == 2
    assert "the index encoder travelled 360 deg, the plan's turn is 720 deg" in capsys.readouterr().err
