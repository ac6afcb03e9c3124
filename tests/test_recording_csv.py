"""The CSV parser and writer of recordings: every spelling of a number Python's float reads parses to
Python's value, and written CSV reads back bit for bit (sign of zero, subnormals, the largest float)."""

from __future__ import annotations

import numpy as np
import pytest

from fixturegen.errors import FixtureError
from fixturegen.calibration.recording import read_recording, write_recording

HEADER = "time_s,test_id,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z"
SPELLINGS = [" 0.5", "0.5 ", "+1.5", "1.", ".5", "1E5", "-2.5e-3", "-0.0", "5e-324", "1.7976931348623157e308",
             "0.1000000000000000055511151231257827", "123456789012345678901234567890", "\t7"]


def _write(tmp_path, rows, name="rec.csv"):
    path = tmp_path / name
    path.write_text(HEADER + "\n" + "\n".join(",".join(row) for row in rows) + "\n")
    return path


def _rows(values):
    """One sample per value, the value in acc_y; the other sensors constant, 100 Hz."""
    return [[f"{k * 0.01!r}", "1", "0.0", text, "-9.8", "1e-5", "2e-5", "3e-5"] for k, text in enumerate(values)]


def test_every_spelling_of_a_number_reads_as_pythons_float(tmp_path):
    recording = read_recording(_write(tmp_path, _rows(SPELLINGS)), flatline_samples=0)
    expected = np.array([float(text) for text in SPELLINGS])
    np.testing.assert_array_equal(recording.acc[:, 1].view(np.uint64), expected.view(np.uint64))


@pytest.mark.parametrize("text,problem", [("", "empty field"), ("1_0", "'1_0' is not a number"),
                                          ('"1.5"', "'\"1.5\"' is not a number"), ("0x10", "'0x10' is not a number"),
                                          ("NA", "'NA' is not a number"), ("null", "'null' is not a number")])
def test_what_python_would_not_read_is_an_error_at_its_place(tmp_path, text, problem):
    rows = _rows(["0.25"] * 5)
    rows[3][3] = text
    with pytest.raises(FixtureError) as caught:
        read_recording(_write(tmp_path, rows))
    error = caught.value
    assert (error.location.line, error.location.field, error.problem) == (5, "acc_y", problem), error.format()


def test_written_csv_reads_back_bit_for_bit(tmp_path):
    rng = np.random.default_rng(11)
    awkward = np.array([-0.0, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 0.1, 1.0 / 3.0, 1e22,
                        -123456789.12345679, 2.0**60, 1.0])
    noise = rng.standard_normal(200) * 10.0 ** rng.integers(-12, 12, 200)
    values = [repr(float(v)) for v in np.concatenate([awkward, noise])]
    recording = read_recording(_write(tmp_path, _rows(values)), flatline_samples=0)
    write_recording(tmp_path / "again.csv", recording)
    back = read_recording(tmp_path / "again.csv", flatline_samples=0)
    for field in ("time", "test_id", "acc", "gyr"):
        a, b = getattr(back, field), getattr(recording, field)
        np.testing.assert_array_equal(np.asarray(a, float).view(np.uint64), np.asarray(b, float).view(np.uint64))
    assert (tmp_path / "again.csv").read_text().splitlines()[0] == HEADER
    assert all(line.split(",")[1] == "1" for line in (tmp_path / "again.csv").read_text().splitlines()[1:])
