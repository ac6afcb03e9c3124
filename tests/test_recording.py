"""Recordings: CSV/NPZ round trips, increments, and every check with its exact error."""

from __future__ import annotations

import numpy as np
import pytest

from fixturegen.errors import FixtureError
from fixturegen.model.plan import load_plan
from fixturegen.calibration.recording import atomic_write_all, read_recording, write_recording

HEADER = "time_s,test_id,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z"


def _rows(n=50, test_ids=(1,), dt=0.005, start=0.0, seed=0):
    """n noisy samples per test: rates around 1 g on z, distinct values everywhere."""
    rng = np.random.default_rng(seed)
    lines, t = [], start
    for tid in test_ids:
        for _ in range(n):
            acc = rng.normal([0, 0, -9.8], 1e-3)
            gyr = rng.normal(0, 1e-5, 3)
            lines.append(",".join([repr(t), str(tid)] + [repr(float(v)) for v in (*acc, *gyr)]))
            t = round(t + dt, 9)
        t += 10.0
    return lines


def _csv(tmp_path, lines, header=HEADER, name="rec.csv"):
    path = tmp_path / name
    path.write_text(header + "\n" + "\n".join(lines) + "\n")
    return path


def _error(path, **kwargs) -> FixtureError:
    with pytest.raises(FixtureError) as caught:
        read_recording(path, **kwargs)
    return caught.value


def _check(error, line, column_name, problem_start, hint=""):
    assert error.location.line == line, error.format()
    assert error.location.field == column_name, error.format()
    assert error.problem.startswith(problem_start), error.format()
    assert hint in error.valid, error.format()


# --- reading and writing --------------------------------------------------------------------

def test_csv_and_npz_round_trip_exactly(tmp_path):
    rec = read_recording(_csv(tmp_path, _rows(40, (1, 2))))
    assert (rec.n, rec.test_ids, rec.from_increments) == (80, [1, 2], False)
    assert rec.dt == pytest.approx(0.005, rel=1e-9)
    for name in ("again.csv", "again.npz"):
        write_recording(tmp_path / name, rec)
        back = read_recording(tmp_path / name)
        for field in ("time", "test_id", "acc", "gyr"):
            np.testing.assert_array_equal(getattr(back, field), getattr(rec, field))


def test_increments_become_rates_and_say_so(tmp_path):
    dt = 0.005
    lines = []
    for k in range(30):
        lines.append(f"{k * dt!r},7,{-9.8 * dt!r},0.0,{0.001 * k!r},{1e-7 * k!r},2e-7,3e-7,0.1,{0.2 + k * 1e-3!r}")
    path = _csv(tmp_path, lines, "time_s,test_id,dv_x,dv_y,dv_z,dth_x,dth_y,dth_z,tilt_rad,index_rad")
    rec = read_recording(path)
    assert rec.from_increments and rec.has_encoders
    np.testing.assert_allclose(rec.acc[:, 0], -9.8, rtol=1e-12)
    np.testing.assert_allclose(rec.gyr[:, 1], 2e-7 / rec.dt, rtol=1e-12)
    # The raw increments are kept as the file has them (the values written above, parsed back exactly).
    np.testing.assert_array_equal(rec.dv[:, 0], np.full(30, -9.8 * dt))
    np.testing.assert_array_equal(rec.dv[:, 2], [0.001 * k for k in range(30)])
    np.testing.assert_array_equal(rec.dth[:, 0], [1e-7 * k for k in range(30)])
    assert "increments converted to rates by dividing by dt = 0.005 s" in rec.report()
    write_recording(tmp_path / "inc.npz", rec)
    back = read_recording(tmp_path / "inc.npz")
    np.testing.assert_array_equal(back.dv, rec.dv)  # written back as the same increments
    np.testing.assert_array_equal(back.index, rec.index)


def test_windows_line_endings(tmp_path):
    path = tmp_path / "crlf.csv"
    path.write_bytes((HEADER + "\r\n" + "\r\n".join(_rows(10)) + "\r\n").encode())
    assert read_recording(path).n == 10


def test_nan_rows_are_excluded_counted_and_reported(tmp_path):
    lines = _rows(30, (1, 2))
    for row in (3, 4, 40):
        fields = lines[row].split(",")
        fields[5 if row != 40 else 3] = "nan"
        lines[row] = ",".join(fields)
    rec = read_recording(_csv(tmp_path, lines))
    assert rec.n == 57
    assert [(e.test_id, e.rows) for e in rec.exclusions] == [(1, (5, 6)), (2, (42,))]
    assert rec.exclusions[0].reason == "not finite: gyr_x"
    report = rec.report()
    assert "test 1: 2 row(s) excluded (not finite: gyr_x): rows 5, 6" in report
    assert "test 2: 1 row(s) excluded (not finite: acc_y): rows 42" in report
    assert rec.first_time[2] == pytest.approx(10.15)


def test_atomic_writes_leave_nothing_on_error(tmp_path):
    def fail(path):
        path.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write_all({tmp_path / "a.txt": lambda p: p.write_text("whole"), tmp_path / "b.txt": fail})
    assert list(tmp_path.iterdir()) == []


# --- errors: one test per case ----------------------------------------------------------------

def test_unknown_column(tmp_path):
    error = _error(_csv(tmp_path, _rows(5), HEADER.replace("gyr_z", "gyro_z")))
    _check(error, 1, "gyro_z", "unknown column 'gyro_z'", "valid columns: time_s, test_id")
    assert error.location.column == HEADER.index("gyr_z") + 1


def test_missing_sensor_column(tmp_path):
    lines = [",".join(l.split(",")[:-1]) for l in _rows(5)]
    error = _error(_csv(tmp_path, lines, HEADER.rsplit(",", 1)[0]))
    _check(error, 1, "", "missing column 'gyr_z'")


def test_rates_and_increments_together(tmp_path):
    lines = [l + ",0.1" for l in _rows(5)]
    error = _error(_csv(tmp_path, lines, HEADER + ",dv_x"))
    _check(error, 1, "dv_x", "the file has both rate and increment columns")


def test_one_encoder_column_only(tmp_path):
    lines = [l + ",0.1" for l in _rows(5)]
    error = _error(_csv(tmp_path, lines, HEADER + ",tilt_rad"))
    _check(error, 1, "", "missing column 'index_rad'", "both encoder angles")


def test_field_that_is_not_a_number(tmp_path):
    lines = _rows(20)
    fields = lines[12].split(",")
    fields[4] = "12.3.4"
    lines[12] = ",".join(fields)
    error = _error(_csv(tmp_path, lines))
    _check(error, 14, "acc_z", "'12.3.4' is not a number")
    assert error.location.column == len(",".join(fields[:4])) + 2


def test_empty_field(tmp_path):
    lines = _rows(20)
    fields = lines[7].split(",")
    fields[6] = ""
    lines[7] = ",".join(fields)
    _check(_error(_csv(tmp_path, lines)), 9, "gyr_y", "empty field", "'nan' marks a missing value")


def test_row_with_a_missing_field(tmp_path):
    lines = _rows(20)
    lines[5] = lines[5].rsplit(",", 1)[0]
    _check(_error(_csv(tmp_path, lines)), 7, "", "row has 7 fields, the header has 8")


def test_nan_time(tmp_path):
    lines = _rows(20)
    lines[3] = "nan" + lines[3][lines[3].index(","):]
    _check(_error(_csv(tmp_path, lines)), 5, "time_s", "time_s is nan", "finite time")


def test_fractional_test_id(tmp_path):
    lines = [l.replace(",1,", ",1.5,", 1) for l in _rows(5)]
    _check(_error(_csv(tmp_path, lines)), 2, "test_id", "test id 1.5 is not a whole number")


def test_time_going_backwards(tmp_path):
    lines = _rows(20)
    lines[9], lines[10] = lines[10], lines[9]
    _check(_error(_csv(tmp_path, lines)), 12, "time_s", "time 0.045 s does not increase (previous row: 0.05 s)")


def test_test_that_comes_back(tmp_path):
    lines = _rows(10, (1, 2)) + _rows(10, (1,), start=100.0)
    _check(_error(_csv(tmp_path, lines)), 22, "test_id", "test 1 starts again after other tests (first block at row 2)")


def test_unknown_test_id(tmp_path, small_plan_path):
    lines = _rows(10, (1, 9))
    _check(_error(_csv(tmp_path, lines), plan=load_plan(small_plan_path)), 12, "test_id",
           "test id 9 is not in plan 'small'", "the plan's test ids: 1, 2, 3, 4, 5")


def test_sample_rate_off_by_more_than_one_percent(tmp_path, small_plan_path):
    plan = load_plan(small_plan_path)
    error = _error(_csv(tmp_path, _rows(20, dt=0.005 / 1.02)), plan=plan)
    _check(error, 3, "time_s", "sample rate 204 Hz (median step 0.00490196 s) differs from the plan's 200 Hz by 2 %",
           "check the time unit")
    ok = _csv(tmp_path, _rows(400, dt=0.005 / 1.005), name="ok.csv")  # test 1 for its 2 s, the others missing
    assert read_recording(ok, plan=plan, allow_missing_tests=True).n == 400


def test_gap_inside_a_test(tmp_path):
    lines = _rows(30)
    del lines[10:14]
    _check(_error(_csv(tmp_path, lines)), 12, "time_s", "gap of 0.025 s (~4 missing samples) inside test 1")


def test_uneven_step_inside_a_test(tmp_path):
    lines = _rows(30)
    lines.insert(10, "0.0476," + lines[10].split(",", 1)[1])
    _check(_error(_csv(tmp_path, lines)), 12, "time_s", "step of 0.0026 s inside test 1, the nominal step is 0.005 s")


def test_value_at_a_saturation_limit(tmp_path):
    lines = _rows(30)
    fields = lines[17].split(",")
    fields[5] = "8.7"
    lines[17] = ",".join(fields)
    error = _error(_csv(tmp_path, lines), saturation={"gyr": 8.7})
    _check(error, 19, "gyr_x", "8.7 is at the saturation limit 8.7")
    assert read_recording(_csv(tmp_path, lines, name="ok.csv"), saturation={"gyr": 9.0}, flatline_samples=0).n == 30


def test_flat_line_at_the_rail(tmp_path):
    lines = _rows(80)
    for row in range(30, 55):  # 25 samples clipped at the largest value of the column
        fields = lines[row].split(",")
        fields[2] = "0.5"
        lines[row] = ",".join(fields)
    error = _error(_csv(tmp_path, lines))
    _check(error, 32, "acc_x", "25 identical values 0.5 at the column's extreme in test 1", "flatline_samples=0")
    assert read_recording(_csv(tmp_path, lines, name="ok.csv"), flatline_samples=0).n == 80


def test_constant_noise_free_columns_are_not_flat_lines(tmp_path):
    lines = [f"{k * 0.005!r},1,0.0,0.0,-9.8,1e-5,0.0,0.0" for k in range(100)]
    assert read_recording(_csv(tmp_path, lines)).n == 100


def test_npz_errors_name_the_array_and_index(tmp_path):
    rec = read_recording(_csv(tmp_path, _rows(20)))
    rec.time = rec.time.copy()
    rec.time[6] = rec.time[5]
    write_recording(tmp_path / "bad.npz", rec)
    error = _error(tmp_path / "bad.npz")
    assert error.format().endswith("bad.npz: time_s[6]: time 0.025 s does not increase (previous row: 0.025 s); "
                                   "time stamps must increase strictly; sort the rows or fix the clock")


def test_missing_file(tmp_path):
    _check(_error(tmp_path / "none.csv"), 0, "", "file not found")


# --- NPZ: the sensor columns read into the estimator's layout ----------------------------------------

def _npz_columns(n=400, seed=3):
    rng = np.random.default_rng(seed)
    columns = {"time_s": np.arange(n) * 0.005, "test_id": np.ones(n, dtype=np.int64)}
    for k, name in enumerate(["acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"]):
        columns[name] = rng.normal(0.0, 1.0, n) + k
    return columns


@pytest.mark.parametrize("save, cast", [(np.savez, None), (np.savez_compressed, None), (np.savez, np.float32),
                                        (np.savez, ">f8")])
def test_npz_columns_read_as_written(tmp_path, save, cast):
    """Stored, deflated, float32 or big-endian columns: the recording holds the file's values (as float64),
    each triad as an (n, 3) array whose columns are contiguous."""
    columns = _npz_columns()
    if cast is not None:
        columns = {k: (v.astype(cast) if k.startswith(("acc", "gyr")) else v) for k, v in columns.items()}
    path = tmp_path / "rec.npz"
    save(path, **columns)
    recording = read_recording(path)
    for k, axis in enumerate("xyz"):
        assert np.array_equal(recording.acc[:, k], columns[f"acc_{axis}"].astype(float))
        assert np.array_equal(recording.gyr[:, k], columns[f"gyr_{axis}"].astype(float))
    assert recording.acc.T.flags["C_CONTIGUOUS"] and recording.gyr.T.flags["C_CONTIGUOUS"]


def test_a_damaged_npz_column_is_refused(tmp_path):
    """One flipped byte inside a sensor column's data: zipfile's CRC-32 check, exit-2 error naming the file."""
    path = tmp_path / "rec.npz"
    np.savez(path, **_npz_columns())
    raw = bytearray(path.read_bytes())
    at = raw.index(b"acc_y.npy") + 400  # inside that member's data, past its local header and .npy header
    raw[at] ^= 0xFF
    path.write_bytes(bytes(raw))
    error = _error(path)
    assert str(error.location.path) == str(path) and "cannot read" in error.problem and "CRC" in error.problem
