"""`fixturegen import`: a foreign INS log (delimited text) to a fixturegen recording (NPZ, SI units).

A column map (YAML, `kind: columns`, schema/columns.json, docs/calibration-data.md "Importing a log") names
the log's columns and their units, the time base (a time column, or a sample counter -- or the row number --
with a rate) and the test sections (a test-id column, index ranges, or a section list file). Rows outside
every section are dropped. Every problem names the file, line and column (of the map or the log) and what
would be valid; the output is written atomically, so a failed import leaves nothing behind.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FixtureError, Location
from ..model.plan import FREQUENCY_UNITS
from ..model.yamlio import Node, display_path, quantity, read_document
from .imu_model import G0

ACCELERATION_UNITS = {"m/s^2": 1.0, "g": G0, "mg": G0 * 1e-3, "ug": G0 * 1e-6}
RATE_UNITS = {"rad/s": 1.0, "deg/s": math.pi / 180, "deg/h": math.pi / 180 / 3600, "rpm": 2 * math.pi / 60}
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9, "min": 60.0, "h": 3600.0}
ENCODER_UNITS = {"deg": math.pi / 180, "rad": 1.0}
DELIMITERS = {",": ",", ";": ";", "tab": "\t", "space": None}
TRIAD_UNITS = {"accelerometer": ACCELERATION_UNITS, "gyroscope": RATE_UNITS}
OUTPUT_NAMES = {"accelerometer": ["acc_x", "acc_y", "acc_z"], "gyroscope": ["gyr_x", "gyr_y", "gyr_z"]}


@dataclass
class ImportSummary:
    rows_read: int
    rows_kept: int
    tests: dict[int, int]  # test id -> samples
    sample_rate_hz: float  # median rate of the kept samples
    out: Path

    def text(self) -> str:
        tests = ", ".join(f"{k}: {v}" for k, v in self.tests.items())
        return (f"{self.out}: {self.rows_kept} of {self.rows_read} rows in {len(self.tests)} tests ({tests}), "
                f"{self.sample_rate_hz:.6g} Hz")


class _Log:
    """The log's numbers by column; columns are looked up by header name or 1-based number.

    The numbers are parsed by numpy's loadtxt (C code) in one pass over the columns the map names
    (`load`); only when that fails is the log read again cell by cell, to name the line and the column
    of the first bad value."""

    def __init__(self, path: Path, delimiter: str | None, header: bool, skip_lines: int):
        self.path, self.name, self.skip_lines, self.has_header = path, display_path(path), skip_lines, header
        try:
            with open(path, encoding="utf-8-sig") as handle:
                lines = [line for _, line in zip(range(skip_lines + 1), handle)]
        except FileNotFoundError:
            raise FixtureError(Location(path), f"log file not found: {path}", "give the path of the INS log") from None
        except (IsADirectoryError, UnicodeDecodeError) as error:
            raise FixtureError(Location(path), f"cannot read the log: {error}", "give a text (CSV) log") from None
        if len(lines) <= skip_lines or not lines[skip_lines].strip():
            raise FixtureError(Location(path), f"the log has no {'header' if header else 'data'} line after "
                               f"{skip_lines} skipped line(s)", "check skip_lines (the header must come next)")
        first = lines[skip_lines].rstrip("\r\n")
        self.delimiter = _guess_delimiter(first) if delimiter == "guess" else delimiter
        cells = self._split([first])[0]
        self.header = [c.strip() for c in cells] if header else [str(k + 1) for k in range(len(cells))]
        self._values: dict[int, np.ndarray] = {}

    def _split(self, texts: list[str]) -> list[list[str]]:
        if self.delimiter is None:
            return [line.split() for line in texts]
        return list(csv.reader(texts, delimiter=self.delimiter))

    def column_index(self, column, where: Location) -> int:
        if isinstance(column, int) and not isinstance(column, bool):
            if not 1 <= column <= len(self.header):
                raise FixtureError(where, f"column {column} does not exist in {self.name}",
                                   f"columns are numbered 1 to {len(self.header)}")
            return column - 1
        if str(column) not in self.header:
            raise FixtureError(where, f"column {column!r} is not in the header of {self.name}",
                               f"its columns: {', '.join(self.header)}")
        return self.header.index(str(column))

    def load(self, indices: list[int]) -> None:
        """Parse the columns at `indices` (0-based) of every data row."""
        indices = sorted(set(indices))
        try:
            table = np.loadtxt(self.path, delimiter=self.delimiter, skiprows=self.skip_lines + self.has_header,
                               usecols=indices, ndmin=2, comments=None, encoding="utf-8-sig")
        except ValueError:
            self._locate_bad_value(indices)
            raise
        if table.shape[0] == 0:
            raise FixtureError(Location(self.path), "the log has no data rows", "give a log with samples")
        self._values = {k: table[:, c] for c, k in enumerate(indices)}

    def _data_lines(self) -> list[tuple[int, str]]:
        """(line number, text) of every data row (blank lines are not rows)."""
        lines = self.path.read_text(encoding="utf-8-sig").splitlines()
        start = self.skip_lines + self.has_header
        return [(number, line) for number, line in enumerate(lines[start:], start + 1) if line.strip()]

    def _locate_bad_value(self, indices: list[int]) -> None:
        """Raise the FixtureError of the first row with the wrong number of fields or a bad value."""
        rows = self._data_lines()
        width = len(self.header)
        for (number, _), cells in zip(rows, self._split([line for _, line in rows])):
            if len(cells) != width:
                raise FixtureError(Location(self.path, number, 1), f"row has {len(cells)} fields, the header {width}",
                                   "every row needs one value per column" + (
                                       f" (delimiter {self.delimiter!r})" if self.delimiter else ""))
            for k in indices:
                try:
                    float(cells[k])
                except ValueError:
                    raise FixtureError(Location(self.path, number, 1, self.header[k]),
                                       f"{cells[k].strip()!r} is not a number",
                                       "every sample needs a numeric value") from None

    def line_of(self, row: int) -> int:
        return self._data_lines()[row][0]

    @property
    def n(self) -> int:
        return len(next(iter(self._values.values())))

    def numbers(self, column, where: Location) -> np.ndarray:
        return self._values[self.column_index(column, where)]


def _guess_delimiter(line: str) -> str | None:
    for candidate in (",", ";", "\t"):
        if candidate in line:
            return candidate
    return None


def _triad(node: Node, key: str, log: _Log) -> np.ndarray:
    """(n, 3) SI values of a triad's columns: unit factor, or counts times the scale."""
    part = node.child(key)
    units = TRIAD_UNITS[key]
    unit = part.data["unit"]
    if unit == "counts":
        if "scale" not in part.data:
            raise FixtureError(part.value_location("unit"), f"{key}: unit counts needs a scale",
                               f"e.g. 'scale: {'0.061 mg' if key == 'accelerometer' else '0.00875 deg/s'}'")
        example = "0.061 mg" if key == "accelerometer" else "0.00875 deg/s"
        factor = quantity(part, "scale", units, f"{key} scale", example)
    elif unit in units:
        if "scale" in part.data:
            raise FixtureError(part.key_location("scale"), f"{key}: a scale belongs to unit counts only",
                               "remove it, or say 'unit: counts'")
        factor = units[unit]
    else:
        raise FixtureError(part.value_location("unit"), f"unknown {key} unit {unit!r}",
                           f"valid: {', '.join(units)}, or counts with a scale")
    columns = part.child("columns")
    return np.column_stack([log.numbers(columns.data[i], columns.value_location(i)) for i in range(3)]) * factor


def _time(root: Node, log: _Log) -> np.ndarray:
    if "time" in root.data:
        part = root.child("time")
        return log.numbers(part.data["column"], part.value_location("column")) * TIME_UNITS[part.data["unit"]]
    part = root.child("sample")
    rate = quantity(part, "rate", FREQUENCY_UNITS, "sample rate", "102.4 Hz")
    if not rate > 0:
        raise FixtureError(part.value_location("rate"), "the sample rate must be positive", "e.g. '102.4 Hz'")
    if "column" not in part.data:
        return np.arange(log.n) / rate
    counter = log.numbers(part.data["column"], part.value_location("column"))
    if np.any(counter != np.round(counter)):
        row = int(np.flatnonzero(counter != np.round(counter))[0])
        raise FixtureError(Location(log.path, log.line_of(row), 1, str(part.data["column"])),
                           f"sample counter {counter[row]!r} is not a whole number", "a counter counts samples")
    steps = np.diff(counter)
    if "wrap" in part.data:
        steps = np.mod(steps, int(part.data["wrap"]))
    return np.concatenate(([0.0], np.cumsum(steps))) / rate


def _test_ids(root: Node, log: _Log, map_path: Path) -> np.ndarray:
    """Each row's test id; -1 for rows outside every section."""
    part = root.child("tests")
    ids = np.full(log.n, -1, dtype=np.int64)
    if "column" in part.data:
        values = log.numbers(part.data["column"], part.value_location("column"))
        bad = np.flatnonzero(values != np.round(values))
        if bad.size:
            row = int(bad[0])
            raise FixtureError(Location(log.path, log.line_of(row), 1, str(part.data["column"])),
                               f"test id {values[row]!r} is not a whole number", "test ids are whole numbers")
        ids = values.astype(np.int64)
        for ignored in part.data.get("ignore", []) or []:
            ids[ids == int(ignored)] = -1
        if np.any(ids < 0) and not np.all(ids[ids < 0] == -1):
            raise FixtureError(part.value_location("column"), "negative test ids in the log", "use ignore: [...]")
        return ids
    if "ranges" in part.data:
        ranges_node = part.child("ranges")
        sections = [(ranges_node.child(i), ranges_node.child(i).data) for i in range(len(ranges_node.data))]
        sections = [(item.here(), int(d["id"]), int(d["start"]), int(d["end"])) for item, d in sections]
    else:
        sections = _section_file(part, map_path)
    for where, test_id, start, end in sections:
        if not start < end <= log.n:
            raise FixtureError(where, f"section of test {test_id}: rows {start} to {end} are not within the log's "
                               f"{log.n} data rows", f"0 <= start < end <= {log.n} (end exclusive)")
        if np.any(ids[start:end] != -1):
            raise FixtureError(where, f"section of test {test_id} overlaps another section",
                               "give each data row to one test at most")
        ids[start:end] = test_id
    return ids


def _section_file(part: Node, map_path: Path) -> list[tuple[Location, int, int, int]]:
    path = map_path.parent / str(part.data["file"])
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except (FileNotFoundError, IsADirectoryError, UnicodeDecodeError) as error:
        raise FixtureError(part.value_location("file"), f"cannot read the section list: {error}",
                           "give a CSV file of id, start, end lines, relative to the map") from None
    sections = []
    for number, line in enumerate(lines, 1):
        cells = [c.strip() for c in line.replace(";", ",").split(",")]
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            test_id, start, end = (int(c) for c in cells)
        except ValueError:
            if not sections and number == 1 and not any(c.lstrip("-").isdigit() for c in cells):
                continue  # a header line
            raise FixtureError(Location(path, number, 1), f"{line.strip()!r} is not 'id, start, end'",
                               "three whole numbers per line, e.g. '3, 6144, 12288'") from None
        sections.append((Location(path, number, 1), test_id, start, end))
    if not sections:
        raise FixtureError(Location(path), "the section list has no sections", "one 'id, start, end' line per test")
    return sections


def _named_columns(root: Node) -> list[tuple[object, Location]]:
    """(column, where the map names it) of every log column the map uses."""
    named = []
    for key in ("time", "sample", "tests"):
        if key in root.data and "column" in root.data[key]:
            named.append((root.data[key]["column"], root.child(key).value_location("column")))
    for key in ("accelerometer", "gyroscope", "encoders"):
        if key in root.data:
            columns = root.child(key).child("columns")
            named += [(columns.data[i], columns.value_location(i)) for i in range(len(columns.data))]
    return named


def import_log(log_path: str | Path, map_path: str | Path, out: str | Path) -> ImportSummary:
    """Read `log_path` as `map_path` says and write the recording NPZ `out` (SI; atomically)."""
    from ..atomic import atomic_write
    from .recording import _save_npz

    log_path, map_path, out = Path(log_path), Path(map_path), Path(out)
    if out.suffix.lower() != ".npz":
        raise FixtureError(Location("--out"), f"{out} is not an .npz file", "e.g. --out recording.npz")
    root = read_document(map_path, "columns")
    delimiter = DELIMITERS[root.data["delimiter"]] if "delimiter" in root.data else "guess"
    log = _Log(log_path, delimiter, bool(root.get("header", True)), int(root.get("skip_lines", 0)))
    log.load([log.column_index(column, where) for column, where in _named_columns(root)])
    time = _time(root, log)
    arrays = {}
    for triad in ("accelerometer", "gyroscope"):
        values = _triad(root, triad, log)
        arrays.update({name: values[:, k] for k, name in enumerate(OUTPUT_NAMES[triad])})
    if "encoders" in root.data:
        part = root.child("encoders")
        columns = part.child("columns")
        factor = ENCODER_UNITS[part.data["unit"]]
        arrays["tilt_rad"] = log.numbers(columns.data[0], columns.value_location(0)) * factor
        arrays["index_rad"] = log.numbers(columns.data[1], columns.value_location(1)) * factor
    test_id = _test_ids(root, log, map_path)
    keep = test_id >= 0
    if not keep.any():
        raise FixtureError(root.key_location("tests"),
                           "no row of the log is in a test section", "check the sections against the log")
    output = {"time_s": time[keep], "test_id": test_id[keep]}
    output.update({name: values[keep] for name, values in arrays.items()})
    steps = np.diff(output["time_s"])
    rate = float(1.0 / np.median(steps[steps > 0])) if np.any(steps > 0) else float("nan")
    atomic_write(out, lambda temporary: _save_npz(temporary, output))
    ids, counts = np.unique(output["test_id"], return_counts=True)
    order = np.argsort([np.flatnonzero(output["test_id"] == i)[0] for i in ids])
    return ImportSummary(log.n, int(keep.sum()), {int(ids[k]): int(counts[k]) for k in order}, rate, out)


__all__ = ["import_log", "ImportSummary", "ACCELERATION_UNITS", "RATE_UNITS", "TIME_UNITS"]
