"""INS recordings of turntable tests: CSV or NPZ, checked before anything uses them.

Columns (docs/calibration-data.md), SI units:

    time_s, test_id                     s, the plan's test id of every sample
    acc_x, acc_y, acc_z                 m/s^2, specific force      } rates, or
    gyr_x, gyr_y, gyr_z                 rad/s, angular rate        }
    dv_x, dv_y, dv_z                    m/s, velocity increments   } increments over the
    dth_x, dth_y, dth_z                 rad, angle increments      } sample interval ending at time_s
    tilt_rad, index_rad                 rad, table encoder angles at time_s (optional, both or none)

An NPZ holds the same names as 1-D arrays. Increments are turned into rates by dividing by the
nominal sample interval (the median step of the time stamps), and the Recording says so.

Checks, each naming file, row and column: unknown or missing columns, unparsable numbers, time that
is not finite or not increasing, a test id that is not a whole number, not in the plan, or that comes
back after other tests, gaps and uneven steps inside a test, a sample rate more than 1 % off the
plan's, values at saturation limits, and values flat-lined at the rail. Rows with NaN/inf sensor or
encoder values are excluded, counted and reported (`Recording.exclusions`), never silently used.
"""

from __future__ import annotations

import contextlib
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from ..atomic import atomic_write, atomic_write_all  # noqa: F401  (atomic_write_all: re-exported)
from ..errors import FixtureError, Location, note_input

AXES = ("x", "y", "z")
RATE_COLUMNS = {"acc": [f"acc_{a}" for a in AXES], "gyr": [f"gyr_{a}" for a in AXES]}
INCREMENT_COLUMNS = {"acc": [f"dv_{a}" for a in AXES], "gyr": [f"dth_{a}" for a in AXES]}
ENCODER_COLUMNS = ["tilt_rad", "index_rad"]
BASE_COLUMNS = ["time_s", "test_id"]
RATE_NAMES = RATE_COLUMNS["acc"] + RATE_COLUMNS["gyr"]
INCREMENT_NAMES = INCREMENT_COLUMNS["acc"] + INCREMENT_COLUMNS["gyr"]
ALL_COLUMNS = BASE_COLUMNS + RATE_NAMES + INCREMENT_NAMES + ENCODER_COLUMNS

#: The sample rate may differ from the plan's by this fraction (imucal #25: a wrong rate corrupts
#: the scale factor silently).
SAMPLE_RATE_TOLERANCE = 0.01
#: A static test's recorded duration may differ from the plan's by this fraction (a 7 s recording of
#: a 60 s test gives other sigmas and hides bias instability; it is not the test the plan describes).
DURATION_TOLERANCE = 0.01
#: Fewest samples of one test: the estimator needs a mean and a spread of each test.
MIN_TEST_SAMPLES = 2
#: Test ids are whole numbers of at most this magnitude (exact in float64, so CSV and NPZ agree).
MAX_TEST_ID = 2 ** 53
#: Inside a test, a step longer than this many nominal intervals is a gap, shorter than 1/this uneven.
GAP_FACTOR = 1.5
#: A run of this many identical values at a column's extreme is a flat line at the rail ...
FLATLINE_SAMPLES = 20
#: ... in a test where the column otherwise takes at least this many distinct values (noise-free or
#: coarsely quantised data repeat values legitimately).
FLATLINE_MIN_LEVELS = 10


def block_starts(test_id: np.ndarray) -> np.ndarray:
    """The first row of each run of equal test ids (no sort of all rows needed)."""
    return np.concatenate(([0], np.flatnonzero(test_id[1:] != test_id[:-1]) + 1))


@dataclass(frozen=True)
class Exclusion:
    """Rows left out of a recording, and why (file rows: CSV line numbers, NPZ array indices)."""

    test_id: int
    rows: tuple[int, ...]
    reason: str

    def __str__(self) -> str:
        shown = ", ".join(map(str, self.rows[:5])) + (", ..." if len(self.rows) > 5 else "")
        return f"test {self.test_id}: {len(self.rows)} row(s) excluded ({self.reason}): rows {shown}"


@dataclass
class Recording:
    """Samples of one or more tests. `acc`, `gyr` are rates (SI) even when the file held increments."""

    time: np.ndarray  # (n,) s
    test_id: np.ndarray  # (n,) int64
    acc: np.ndarray  # (n, 3) m/s^2
    gyr: np.ndarray  # (n, 3) rad/s
    tilt: np.ndarray | None = None  # (n,) rad, encoder
    index: np.ndarray | None = None  # (n,) rad, encoder
    dv: np.ndarray | None = None  # (n, 3) m/s, the file's increments when it had them
    dth: np.ndarray | None = None  # (n, 3) rad
    dt: float | None = None  # nominal sample interval, s (median step inside tests)
    from_increments: bool = False  # acc, gyr were computed as dv / dt, dth / dt
    exclusions: list[Exclusion] = field(default_factory=list)
    source: str = ""
    #: Time stamp of each test's first row, excluded rows included: where its sample grid starts.
    first_time: dict[int, float] = field(default_factory=dict)
    #: Tests of the plan the recording lacks (read with allow_missing_tests=True; otherwise an error).
    missing_tests: list[int] = field(default_factory=list)

    @property
    def n(self) -> int:
        return int(self.time.shape[0])

    @property
    def has_encoders(self) -> bool:
        return self.tilt is not None

    @property
    def sample_rate_hz(self) -> float | None:
        return None if self.dt is None else 1.0 / self.dt

    @property
    def test_ids(self) -> list[int]:
        """Test ids in the order they appear."""
        test_id = np.asarray(self.test_id)
        if test_id.size == 0:
            return []
        return list(dict.fromkeys(int(i) for i in test_id[block_starts(test_id)]))

    def rows_of(self, test_id: int) -> np.ndarray:
        return np.flatnonzero(self.test_id == test_id)

    def report(self) -> str:
        """What was done to the data on reading: conversions and exclusions, one line each."""
        lines = [f"{self.source or 'recording'}: {self.n} samples, {len(self.test_ids)} tests"
                 + (f", {self.sample_rate_hz:.6g} Hz" if self.dt else "")]
        if self.from_increments:
            lines.append(f"increments converted to rates by dividing by dt = {self.dt:.9g} s")
        lines += [str(e) for e in self.exclusions]
        if self.missing_tests:
            lines.append(missing_tests_note(self.missing_tests))
        return "\n".join(lines)

    def columns(self) -> dict[str, np.ndarray]:
        """The file's columns by name (increments when the recording came from increments)."""
        out = {"time_s": self.time, "test_id": self.test_id}
        if self.from_increments:
            dv = self.dv if self.dv is not None else self.acc * self.dt
            dth = self.dth if self.dth is not None else self.gyr * self.dt
            triads = {"acc": dv, "gyr": dth}
            names = INCREMENT_COLUMNS
        else:
            triads, names = {"acc": self.acc, "gyr": self.gyr}, RATE_COLUMNS
        for key in ("acc", "gyr"):
            for k, name in enumerate(names[key]):
                out[name] = triads[key][:, k]
        if self.has_encoders:
            out["tilt_rad"], out["index_rad"] = self.tilt, self.index
        return out


# --- reading -------------------------------------------------------------------------------------

class _Table:
    """Columns of a file, with a way back from (row, column) to a place in the file for errors."""

    def __init__(self, path: Path, names: list[str], data: dict[str, np.ndarray], newlines: np.ndarray | None,
                 raw: bytes | None, header_columns: dict[str, int] | None = None):
        self.path, self.names, self.data = path, names, data
        self.newlines, self.raw = newlines, raw  # CSV only: byte offsets of line ends in the body
        self.header_columns = header_columns or {}
        #: NPZ: a triad's three columns (names) -> the (3, n) array whose rows they are (_stacked_rows)
        self.stacked: dict[tuple[str, ...], np.ndarray] = {}

    @property
    def is_csv(self) -> bool:
        return self.raw is not None

    def row_label(self, row: int) -> int:
        """The row as the user finds it: CSV line number (header is line 1), or NPZ array index."""
        return row + 2 if self.is_csv else row

    def location(self, row: int, column: str | None = None) -> Location:
        if not self.is_csv:
            return Location(self.path, 0, 0, f"{column or 'row'}[{row}]")
        line = row + 2
        if column is None:
            return Location(self.path, line, 1, "")
        newlines = _newlines(self)
        start = 0 if row == 0 else int(newlines[row - 1]) + 1
        end = int(newlines[row]) if row < len(newlines) else len(self.raw)
        fields = bytes(self.raw[start:end]).split(b",")
        k = self.names.index(column)
        offset = sum(len(f) + 1 for f in fields[:k])
        return Location(self.path, line, offset + 1, column)

    def header_row(self) -> Location:
        """The header line of a CSV (line 1, column 1); the file alone for an NPZ."""
        return Location(self.path, 1, 1) if self.is_csv else Location(self.path)

    def header_location(self, column: str) -> Location:
        if not self.is_csv:
            return Location(self.path, 0, 0, column)
        return Location(self.path, 1, self.header_columns.get(column, 1), column)


def _read_csv(path: Path) -> _Table:
    raw = path.read_bytes()
    if b"\r" in raw:
        raw = raw.replace(b"\r\n", b"\n")
    header_end = raw.find(b"\n")
    header = raw if header_end < 0 else raw[:header_end]
    names = [name.strip() for name in header.decode("utf-8", errors="replace").split(",")]
    header_columns, offset = {}, 1
    for name, text in zip(names, header.decode("utf-8", errors="replace").split(",")):
        header_columns[name] = offset + len(text) - len(text.lstrip())
        offset += len(text) + 1
    # The body as a view of the file's bytes: slicing bytes would copy the whole file, twice.
    body_end = len(raw)
    while body_end > len(header) and raw[body_end - 1] == ord("\n"):
        body_end -= 1
    body = memoryview(raw)[min(len(header) + 1, body_end):body_end]
    width = len(names)
    table = _Table(path, names, {}, None, body, header_columns)
    _check_column_names(table)
    if not body:
        table.newlines = np.empty(0, dtype=np.int64)
        table.data = {name: np.empty(0) for name in names}
        return table
    columns = _parse_csv_body(body, width)
    if columns is None:
        _locate_problem(table, width)
        raise FixtureError(Location(path), "could not parse the CSV body as numbers", "check the file") from None
    table.data = dict(zip(names, columns))
    return table


def _parse_csv_body(body: bytes | memoryview, width: int) -> list[np.ndarray] | None:
    """The float64 columns of a headerless CSV body of `width` columns, or None when it does not parse.

    pyarrow's C++ reader (2.7x faster than np.loadtxt on 10^6 rows, benchmarks/bench_csv.py), set up to
    accept what np.loadtxt and Python's float accept: no null markers (an empty field is an error, 'nan'
    is NaN), no quoting, blank lines skipped. Columns are named by position, so a repeated header name
    reaches the column checks instead of confusing the parser.
    """
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    positions = [f"c{k}" for k in range(width)]
    try:
        parsed = pa_csv.read_csv(
            pa.py_buffer(body),
            read_options=pa_csv.ReadOptions(column_names=positions),
            parse_options=pa_csv.ParseOptions(delimiter=",", quote_char=False),
            convert_options=pa_csv.ConvertOptions(column_types={name: pa.float64() for name in positions},
                                                  null_values=[], strings_can_be_null=False,
                                                  quoted_strings_can_be_null=False))
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return None
    # A body of one parser block comes back as read-only views of Arrow memory; longer ones as new arrays.
    arrays = [column.to_numpy() for column in parsed.columns]
    return [array if array.flags.writeable else array.copy() for array in arrays]


def _newlines(table: _Table) -> np.ndarray:
    if table.newlines is None:
        table.newlines = np.flatnonzero(np.frombuffer(table.raw, dtype=np.uint8) == ord("\n"))
    return table.newlines


def _locate_problem(table: _Table, width: int) -> None:
    """The parser refused the body: say which row has the wrong number of fields, or which field is
    not a number (a slow pass, only on error)."""
    buffer = np.frombuffer(table.raw, dtype=np.uint8)
    newlines = _newlines(table)
    commas = np.flatnonzero(buffer == ord(","))
    per_line = np.diff(np.searchsorted(commas, np.concatenate(([-1], newlines, [len(table.raw)])))) + 1
    bad_lines = np.flatnonzero(per_line != width)
    if len(bad_lines):
        row = int(bad_lines[0])
        raise FixtureError(table.location(row), f"row has {per_line[row]} fields, the header has {width}",
                           f"give every row the header's columns: {', '.join(table.names)}")
    _locate_bad_field(table)


def _locate_bad_field(table: _Table) -> None:
    """The fast parser stopped early: find the first field Python cannot read as a number, and say where."""
    lines = bytes(table.raw).split(b"\n")
    for row in range(len(lines)):
        for k, text in enumerate(lines[row].split(b",")):
            stripped = text.strip()
            try:
                if not stripped or b"_" in stripped:
                    raise ValueError
                float(stripped)
            except ValueError:
                what = "empty field" if not stripped else f"{stripped.decode('utf-8', 'replace')!r} is not a number"
                raise FixtureError(table.location(row, table.names[k]), what,
                                   "write a decimal number; 'nan' marks a missing value") from None
    raise FixtureError(Location(table.path), "could not parse the CSV body as numbers", "check the file")


def _read_npz(path: Path) -> _Table:
    try:
        with np.load(path, allow_pickle=False) as archive:
            if not hasattr(archive, "files"):  # a bare .npy: one array, no column names
                raise ValueError("a single array (.npy), not an archive of named columns")
            stacked = {tuple(names): rows for names in (*RATE_COLUMNS.values(), *INCREMENT_COLUMNS.values())
                       if (rows := _stacked_rows(archive, names)) is not None}
            placed = {name: row for names, rows in stacked.items() for name, row in zip(names, rows)}
            data = {name: placed[name] if name in placed else np.asarray(archive[name]) for name in archive.files}
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        # An empty file raises EOFError, a truncated one BadZipFile, damaged compressed data zlib.error.
        raise FixtureError(Location(path), f"cannot read {path}: {type(exc).__name__}: {exc}",
                           "give an .npz written by numpy (np.savez), complete") from None
    table = _table_from_arrays(path, data)
    table.stacked = stacked
    return table


#: numpy's readers of the .npy header versions it writes (np.lib.format).
_NPY_HEADER_READERS = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}


def _stacked_rows(archive, names: list[str]) -> np.ndarray | None:
    """A triad's three float64 columns read straight into the rows of one (3, n) array -- the layout the
    estimator reads, so that the recording needs no copy of them -- as np.load reads a member (its
    format.read_array: the header, then the data in 256 KiB pieces, CRC-checked by zipfile). None when
    the columns are not three 1-D float64 arrays of one length (np.load then reads them as they are)."""
    if not all(name in archive.files for name in names):
        return None
    with contextlib.ExitStack() as stack:
        members = []
        for name in names:
            member = stack.enter_context(archive.zip.open(name + ".npy"))
            version = np.lib.format.read_magic(member)
            if version not in _NPY_HEADER_READERS:
                return None
            shape, _, dtype = _NPY_HEADER_READERS[version](member)
            if len(shape) != 1 or dtype != np.dtype("<f8"):
                return None
            members.append((member, shape[0]))
        n = members[0][1]
        if any(count != n for _, count in members):
            return None
        rows = np.empty((3, n))
        piece = 1 << 15  # float64 values per read: 256 KiB, numpy's own buffer size
        for row, (member, _) in zip(rows, members):
            for start in range(0, n, piece):
                count = min(piece, n - start)
                data = member.read(8 * count)
                if len(data) != 8 * count:
                    raise EOFError(f"{member.name}: the file ended inside the array data")
                row[start:start + count] = np.frombuffer(data, dtype="<f8")
        return rows


def _table_from_arrays(path: Path, data: Mapping[str, np.ndarray]) -> _Table:
    """A table of named 1-D columns (an NPZ's, or a caller's arrays), checked for shape and dtype."""
    data = {name: np.asarray(array) for name, array in data.items()}
    for name, array in data.items():
        if array.ndim != 1:
            raise FixtureError(Location(path, 0, 0, name), f"array of shape {array.shape}, expected 1-D",
                               "store every column as its own 1-D array")
        if array.dtype.kind not in "iuf":  # bool, complex, text, dates: not a measured real number
            raise FixtureError(Location(path, 0, 0, name), f"column of dtype {array.dtype}, not real numbers",
                               "store floating-point (or, for test_id, integer) arrays")
    lengths = {name: array.shape[0] for name, array in data.items()}
    if len(set(lengths.values())) > 1:
        raise FixtureError(Location(path), f"columns of different lengths: {lengths}", "give every column n samples")
    # asarray: float64 columns (all but test_id, as write_recording stores them) are used as loaded.
    # test_id may stay an integer array (write_recording stores int64): no float round trip.
    return _Table(path, list(data), {name: _integer_ids(path, array) if name == "test_id" and array.dtype.kind in "iu"
                                     else np.asarray(array, dtype=float) for name, array in data.items()}, None, None)


def _integer_ids(path: Path, array: np.ndarray) -> np.ndarray:
    """An integer test_id column as int64, every id within +-MAX_TEST_ID (uint64 2^64-1 would wrap to -1)."""
    if array.size:
        low, high = int(array.min()), int(array.max())
        for bad in (high, low):
            if abs(bad) > MAX_TEST_ID:
                row = int(np.flatnonzero(array == bad)[0])
                raise FixtureError(Location(path, 0, 0, f"test_id[{row}]"), f"test id {bad} is out of range",
                                   f"give the plan's whole-number test id, at most {MAX_TEST_ID:,} in magnitude")
    return array.astype(np.int64, copy=False)


def _check_column_names(table: _Table) -> set[str]:
    """Known names, each once (before a CSV body is parsed: a binary file fails here, not in its rows)."""
    seen = set()
    for name in table.names:
        if name not in ALL_COLUMNS:
            shown = repr(name[:40]) + ("..." if len(name) > 40 else "")  # a binary file's bytes, escaped
            where = table.header_location(name)
            field_name = name if name.isprintable() and len(name) <= 40 else shown
            raise FixtureError(Location(where.path, where.line, where.column, field_name), f"unknown column {shown}",
                               f"valid columns: {', '.join(ALL_COLUMNS)}")
        if name in seen:
            raise FixtureError(table.header_location(name), f"duplicate column {name!r}", "give each column once")
        seen.add(name)
    return seen


def _check_columns(table: _Table) -> tuple[dict[str, list[str]], bool, bool]:
    names = table.names
    seen = _check_column_names(table)
    for name in BASE_COLUMNS:
        if name not in seen:
            raise FixtureError(table.header_row(),
                               f"missing column {name!r}", f"give {', '.join(BASE_COLUMNS)} and the sensor columns")
    has_rates = any(n in seen for n in RATE_NAMES)
    has_increments = any(n in seen for n in INCREMENT_NAMES)
    if has_rates and has_increments:
        name = next(n for n in names if n in INCREMENT_NAMES)
        raise FixtureError(table.header_location(name), "the file has both rate and increment columns",
                           "give acc_*/gyr_* (rates) or dv_*/dth_* (increments), not both")
    if not has_rates and not has_increments:
        raise FixtureError(table.header_row(), "no sensor columns",
                           "give acc_x, acc_y, acc_z, gyr_x, gyr_y, gyr_z (or dv_*, dth_*)")
    columns = INCREMENT_COLUMNS if has_increments else RATE_COLUMNS
    needed = INCREMENT_NAMES if has_increments else RATE_NAMES
    for name in needed:
        if name not in seen:
            raise FixtureError(table.header_row(), f"missing column {name!r}", f"give all of {', '.join(needed)}")
    encoders = [n in seen for n in ENCODER_COLUMNS]
    if any(encoders) and not all(encoders):
        missing = ENCODER_COLUMNS[encoders.index(False)]
        raise FixtureError(table.header_row(),
                           f"missing column {missing!r}", "give both encoder angles tilt_rad and index_rad, or neither")
    return columns, has_increments, all(encoders)


def _first(mask: np.ndarray) -> int | None:
    found = np.flatnonzero(mask)
    return int(found[0]) if len(found) else None


def _check_time_and_tests(table: _Table, plan) -> tuple[np.ndarray, np.ndarray, float]:
    time, raw_ids = table.data["time_s"], table.data["test_id"]
    n = time.shape[0]
    if n < 2:
        raise FixtureError(Location(table.path), f"{n} sample(s)", "a recording needs at least two samples")
    integer_ids = raw_ids.dtype.kind == "i"  # an NPZ's int64 column: finite, whole numbers
    for name, values in (("time_s", time),) + ((("test_id", raw_ids),) if not integer_ids else ()):
        row = _first(~np.isfinite(values))
        if row is not None:
            raise FixtureError(table.location(row, name), f"{name} is {float(values[row])}",
                               "every sample needs a finite time and test id; a row cannot be placed without them")
    row = None if integer_ids else _first(raw_ids != np.round(raw_ids))
    if row is not None:
        raise FixtureError(table.location(row, "test_id"), f"test id {float(raw_ids[row])!r} is not a whole number",
                           "give the plan's integer test id")
    row = None if integer_ids else _first(np.abs(raw_ids) > MAX_TEST_ID)
    if row is not None:  # beyond 2^53 floats skip integers; beyond 2^63 the int64 cast wraps around
        raise FixtureError(table.location(row, "test_id"), f"test id {float(raw_ids[row])!r} is out of range",
                           f"give the plan's whole-number test id, at most {MAX_TEST_ID:,} in magnitude")
    test_id = raw_ids.astype(np.int64, copy=False)
    step = np.diff(time)
    row = _first(step <= 0)
    if row is not None:
        raise FixtureError(table.location(row + 1, "time_s"),
                           f"time {float(time[row + 1])!r} s does not increase (previous row: {float(time[row])!r} s)",
                           "time stamps must increase strictly; sort the rows or fix the clock")
    starts = block_starts(test_id)
    block_ids = test_id[starts]
    seen: dict[int, int] = {}
    for start, tid in zip(starts, block_ids):
        if int(tid) in seen:
            raise FixtureError(table.location(int(start), "test_id"),
                               f"test {tid} starts again after other tests (first block at row "
                               f"{table.row_label(seen[int(tid)])})",
                               "record each test as one contiguous block of rows")
        seen[int(tid)] = int(start)
    if plan is not None:
        known = set(plan.test_ids)
        for start, tid in zip(starts, block_ids):
            if int(tid) not in known:
                raise FixtureError(table.location(int(start), "test_id"), f"test id {tid} is not in plan {plan.name!r}",
                                   f"the plan's test ids: {', '.join(map(str, sorted(known)))}")
    stops = np.append(starts[1:], n)
    short = _first(stops - starts < MIN_TEST_SAMPLES)
    if short is not None:
        raise FixtureError(table.location(int(starts[short]), "test_id"),
                           f"test {block_ids[short]} has {stops[short] - starts[short]} sample(s)",
                           f"a test needs at least {MIN_TEST_SAMPLES} samples; record it for its planned duration")
    inside = np.diff(test_id) == 0
    dt = float(np.median(step[inside]))
    if plan is not None:
        measured = 1.0 / dt
        if abs(measured - plan.sample_rate_hz) > SAMPLE_RATE_TOLERANCE * plan.sample_rate_hz:
            raise FixtureError(table.location(int(np.flatnonzero(inside)[0]) + 1, "time_s"),
                               f"sample rate {measured:.6g} Hz (median step {dt:.6g} s) differs from the plan's "
                               f"{plan.sample_rate_hz:g} Hz by {abs(measured / plan.sample_rate_hz - 1) * 100:.3g} %",
                               "check the time unit (seconds) and the plan's sample_rate; more than 1 % off would "
                               "corrupt scale factors silently")
    row = _first(inside & (step > GAP_FACTOR * dt))
    if row is not None:
        missing = int(round(step[row] / dt)) - 1
        raise FixtureError(table.location(row + 1, "time_s"),
                           f"gap of {step[row]:.6g} s (~{missing} missing samples) inside test {test_id[row]}",
                           f"the nominal step is {dt:.6g} s; split the test or re-record it")
    row = _first(inside & (step < dt / GAP_FACTOR))
    if row is not None:
        raise FixtureError(table.location(row + 1, "time_s"),
                           f"step of {step[row]:.6g} s inside test {test_id[row]}, the nominal step is {dt:.6g} s",
                           "time stamps must be evenly spaced inside a test (duplicated or jittery samples?)")
    return time, test_id, dt


def _check_against_plan(table: _Table, test_id: np.ndarray, dt: float, plan, allow_missing: bool) -> list[int]:
    """Every test of the plan is recorded (or, with `allow_missing`, the missing ones are returned), and
    each static test lasts its planned duration to within DURATION_TOLERANCE."""
    starts = block_starts(test_id)
    stops = np.append(starts[1:], test_id.shape[0])
    recorded = {int(test_id[a]): (int(a), int(b)) for a, b in zip(starts, stops)}
    for test in plan.tests:
        if test.id not in recorded or test.type != "static":
            continue
        start, stop = recorded[test.id]
        duration = (stop - start) * dt
        if abs(duration - test.duration_s) > DURATION_TOLERANCE * test.duration_s:
            raise FixtureError(table.location(start, "test_id"),
                               f"static test {test.id} lasts {duration:.6g} s ({stop - start} samples), the plan's "
                               f"{test.duration_s:g} s", "record the test for its planned duration (within 1 %), "
                               "or change the plan's duration to what was recorded")
    missing = [t.id for t in plan.tests if t.id not in recorded]
    if missing and not allow_missing:
        them = "them" if len(missing) > 1 else "it"
        raise FixtureError(table.header_row(), missing_tests_note(missing, plan.name),
                           f"record {them}, or calibrate without {them} with --allow-missing-tests")
    return missing


def missing_tests_note(missing: list[int], plan_name: str = "") -> str:
    """`tests 3, 4 of plan 'x' are not in the recording` (the error, and the note with --allow-missing-tests)."""
    of = f" of plan {plan_name!r}" if plan_name else " of the plan"
    return (f"test{'s' if len(missing) > 1 else ''} {', '.join(map(str, missing))}{of} "
            f"{'are' if len(missing) > 1 else 'is'} not in the recording")


def _check_saturation(table: _Table, sensor_names: list[str], test_id: np.ndarray, dt: float,
                      is_increment: bool, saturation: Mapping[str, float] | None, flatline_samples: int) -> None:
    for name in sensor_names:
        values = table.data[name]
        high, low = values.max(), values.min()  # nan if any value is; finite both only if all values are
        all_finite = bool(np.isfinite(high) and np.isfinite(low))
        finite = None if all_finite and not saturation else np.isfinite(values)
        if saturation:
            limit = saturation.get(name, saturation.get(name.split("_")[0].replace("dv", "acc").replace("dth", "gyr")))
            if limit is not None:
                rate = values / dt if is_increment else values
                row = _first(finite & (np.abs(rate) >= limit))
                if row is not None:
                    raise FixtureError(table.location(row, name),
                                       f"{float(values[row])!r} is at the saturation limit {limit:g} (SI rate units)",
                                       "the sensor was beyond its range here; re-run the test at a lower rate or "
                                       "leave the test out")
        if not flatline_samples or not (all_finite or finite.any()):
            continue
        if not all_finite:
            high, low = np.nanmax(values), np.nanmin(values)
        # A flat line at the rail is flatline_samples equal values at an extreme: with fewer values at
        # either extreme there is none (the common case; the run search below costs ~6 ms a column).
        if np.count_nonzero(values == high) < flatline_samples and np.count_nonzero(values == low) < flatline_samples:
            continue
        rail = (values == high) | (values == low)
        # Runs of identical consecutive values: boundaries where the value changes.
        change = np.concatenate(([True], values[1:] != values[:-1], [True]))
        edges = np.flatnonzero(change)
        lengths = np.diff(edges)
        for start, length in zip(edges[:-1][lengths >= flatline_samples], lengths[lengths >= flatline_samples]):
            if not rail[start] or test_id[start] != test_id[start + length - 1]:
                continue
            in_test = values[test_id == test_id[start]]
            if np.unique(in_test[np.isfinite(in_test)]).size >= FLATLINE_MIN_LEVELS:
                raise FixtureError(table.location(int(start), name),
                                   f"{length} identical values {float(values[start])!r} at the column's extreme in test "
                                   f"{test_id[start]}: the sensor is flat-lined at its rail (saturated)",
                                   "re-run the test inside the sensor's range; pass flatline_samples=0 to "
                                   "read_recording if the values are genuine")


def read_recording(path: str | Path, plan=None, saturation: Mapping[str, float] | None = None,
                   flatline_samples: int = FLATLINE_SAMPLES, allow_missing_tests: bool = False) -> Recording:
    """Read and check a CSV or NPZ recording; with a plan, also its test ids, sample rate, that every
    test of the plan is there (unless `allow_missing_tests`: then `Recording.missing_tests` lists them)
    and that each static test lasts its planned duration.

    `saturation` gives rail limits in SI rate units by column (`gyr_x`) or triad (`acc`, `gyr`), e.g.
    {"gyr": radians(400)}: a value at or beyond one is an error. Raises FixtureError on bad input.
    """
    path = Path(path)
    note_input(path)
    if not path.exists():
        raise FixtureError(Location(path), f"file not found: {path}", "give a .csv or .npz recording")
    if not path.is_file():  # a folder, device or FIFO (a FIFO would block, /dev/zero never end)
        raise FixtureError(Location(path), f"{path} is not a regular file", "give a .csv or .npz recording")
    table = _read_npz(path) if path.suffix.lower() == ".npz" else _read_csv(path)
    return _checked_recording(table, plan, saturation, flatline_samples, allow_missing_tests)


def recording_from_arrays(columns: Mapping[str, np.ndarray], plan=None, saturation: Mapping[str, float] | None = None,
                          flatline_samples: int = FLATLINE_SAMPLES, name: str = "<arrays>",
                          allow_missing_tests: bool = False) -> Recording:
    """A Recording from 1-D numpy arrays named as the file columns (`time_s`, `test_id`, `acc_x`, ...,
    module docstring), with every check of `read_recording`; errors name `name` and the column."""
    return _checked_recording(_table_from_arrays(Path(name), columns), plan, saturation, flatline_samples,
                              allow_missing_tests)


def _rows(table: _Table, names: list[str]) -> np.ndarray:
    """A triad's columns as the rows of one (3, n) array: as the NPZ reader placed them, else copied."""
    stacked = table.stacked.get(tuple(names))
    if stacked is not None and all(table.data[name].base is stacked for name in names):
        return stacked
    return np.array([table.data[n] for n in names])


def _checked_recording(table: _Table, plan, saturation, flatline_samples: int,
                       allow_missing_tests: bool = False) -> Recording:
    path = table.path
    columns, is_increment, has_encoders = _check_columns(table)
    time, test_id, dt = _check_time_and_tests(table, plan)
    missing = _check_against_plan(table, test_id, dt, plan, allow_missing_tests) if plan is not None else []
    sensor_names = columns["acc"] + columns["gyr"]
    _check_saturation(table, sensor_names, test_id, dt, is_increment, saturation, flatline_samples)

    checked = sensor_names + (ENCODER_COLUMNS if has_encoders else [])
    bad = np.zeros(time.shape[0], dtype=bool)
    reasons: dict[int, list[str]] = {}
    for name in checked:
        finite = np.isfinite(table.data[name])
        if finite.all():
            continue
        not_finite = ~finite
        for row in np.flatnonzero(not_finite & ~bad):
            reasons.setdefault(int(row), []).append(name)
        bad |= not_finite
    exclusions = []
    for tid in np.unique(test_id[bad]):
        rows = np.flatnonzero(bad & (test_id == tid))
        names = sorted({n for r in rows for n in reasons[int(r)]}, key=checked.index)
        exclusions.append(Exclusion(int(tid), tuple(table.row_label(int(r)) for r in rows),
                                    f"not finite: {', '.join(names)}"))
        total = int(np.count_nonzero(test_id == tid))
        if total - len(rows) < MIN_TEST_SAMPLES:
            raise FixtureError(table.location(int(rows[0]), names[0]),
                               f"test {tid}: {len(rows)} of its {total} rows are not finite ({', '.join(names)}), "
                               f"fewer than {MIN_TEST_SAMPLES} samples are left", "re-record the test")
    keep = ~bad if exclusions else slice(None)  # no copies of the columns when every row is kept
    starts = block_starts(test_id)
    first_time = {int(test_id[s]): float(time[s]) for s in starts}
    # (n, 3) views of (3, n) arrays, the estimator reads them by column: as the NPZ reader placed them, else
    # each column copied contiguously (column_stack's strided writes cost twice as much).
    acc, gyr = (_rows(table, columns[triad]).T[keep] for triad in ("acc", "gyr"))
    dv = dth = None
    if is_increment:
        dv, dth = acc, gyr
        acc, gyr = dv / dt, dth / dt
    tilt = table.data["tilt_rad"][keep] if has_encoders else None
    index = table.data["index_rad"][keep] if has_encoders else None
    return Recording(time[keep], test_id[keep], acc, gyr, tilt, index, dv, dth, dt, is_increment, exclusions,
                     str(path), first_time, missing)


# --- writing -------------------------------------------------------------------------------------

def _write_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Write `columns` as CSV to `path`: header, then test_id as integers and every other column as the
    shortest text that reads back to the same float (Arrow's writer, 5x faster than repr per value and
    streamed to the file), so CSV and NPZ hold equal values. Arrow writes 1.0 as `1`, -0.0 as `-0`."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    table = pa.table({name: pa.array(values.astype(np.int64) if name == "test_id" else values.astype(float))
                      for name, values in columns.items()})
    with pa.OSFile(str(path), "wb") as handle:
        handle.write((",".join(columns) + "\n").encode())
        pa_csv.write_csv(table, handle, pa_csv.WriteOptions(include_header=False, quoting_style="none"))


def write_recording(path: str | Path, recording: Recording, suffix: str | None = None) -> None:
    """Write a recording as CSV or NPZ (by `suffix`, default the path's), atomically. Increments are
    written as increments."""
    path = Path(path)
    columns = recording.columns()
    if (suffix or path.suffix).lower() == ".npz":
        arrays = {name: (values.astype(np.int64) if name == "test_id" else np.asarray(values, dtype=float))
                  for name, values in columns.items()}
        atomic_write(path, lambda tmp: _save_npz(tmp, arrays))
    else:
        atomic_write(path, lambda tmp: _write_csv(tmp, columns))


def _save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    with open(path, "wb") as handle:  # a file object: np.savez would append '.npz' to a bare name
        np.savez(handle, **arrays)


__all__ = ["Recording", "Exclusion", "read_recording", "recording_from_arrays", "write_recording", "atomic_write",
           "ALL_COLUMNS"]
