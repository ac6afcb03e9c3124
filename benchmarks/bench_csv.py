"""Benchmark: reading and writing a 10^6-row recording CSV (not a test).

    .venv/bin/python benchmarks/bench_csv.py [--rows 1000000] [--repeat 5]

The recording: 10 columns (time, test id, acc, gyr, both encoders), 1000 tests of equal length at 720 Hz, noise at full float precision, written by
`recording.write_recording`. In this process, CPU time (time.process_time), medians over `--repeat`:

  read:  `read_recording` (parse + every check) against the bare parsers on the same bytes:
         `pyarrow.csv.read_csv` (default options, the target: read_recording <= 1.3x of it) and
         `np.loadtxt` (the parser read_recording used before);
  write: `write_recording` against the writer it replaced (Python repr of every value, joined),
         target >= 5x faster.
Also checked: the file read back equals the recording bit for bit.
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fixturegen.calibration.recording import read_recording, write_recording  # noqa: E402
from timing import cpu_median  # noqa: E402

COLUMNS = ["time_s", "test_id", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z", "tilt_rad", "index_rad"]


def repr_csv_text(columns: dict[str, np.ndarray]) -> str:
    """The writer before (recording._csv_text of commit 63bfc24): repr of every value, joined by Python."""
    names = list(columns)
    text_columns = [columns[n].astype(np.int64).astype(str).tolist() if n == "test_id"
                    else list(map(repr, columns[n].astype(float).tolist())) for n in names]
    rows = map(",".join, zip(*text_columns))
    return ",".join(names) + "\n" + "\n".join(rows) + "\n"


def synthetic_npz(path: Path, rows: int) -> None:
    rng = np.random.default_rng(0)
    rate, tests = 720.0, 1000
    test_id = np.repeat(np.arange(1, tests + 1), -(-rows // tests))[:rows]
    data = {"time_s": np.arange(rows) / rate, "test_id": test_id}
    for k, name in enumerate(COLUMNS[2:]):
        data[name] = rng.normal(0.0, 1.0, rows) * 10.0 ** (k - 6)
    np.savez(path, **data)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    import pyarrow.csv as pa_csv

    with tempfile.TemporaryDirectory() as tmp:
        npz, csv, old_csv = Path(tmp) / "rec.npz", Path(tmp) / "rec.csv", Path(tmp) / "old.csv"
        synthetic_npz(npz, args.rows)
        recording = read_recording(npz)
        t_write, _ = cpu_median(lambda: write_recording(csv, recording), args.repeat)
        t_write_repr, _ = cpu_median(lambda: old_csv.write_text(repr_csv_text(recording.columns())),
                                     max(1, args.repeat // 2))
        raw = csv.read_bytes()
        t_read, back = cpu_median(lambda: read_recording(csv), args.repeat)
        t_arrow, _ = cpu_median(lambda: pa_csv.read_csv(io.BytesIO(raw)), args.repeat)
        t_loadtxt, _ = cpu_median(lambda: np.loadtxt(io.BytesIO(raw), delimiter=",", skiprows=1, ndmin=2),
                                  max(1, args.repeat // 2))
        for name in ("time", "test_id", "acc", "gyr", "tilt", "index"):
            a, b = np.asarray(getattr(back, name), float), np.asarray(getattr(recording, name), float)
            assert np.array_equal(a.view(np.uint64), b.view(np.uint64)), name
        assert read_recording(old_csv).n == recording.n

    print(f"{args.rows} rows x {len(COLUMNS)} columns, CSV {len(raw) / 1e6:.0f} MB; CPU time, medians of {args.repeat}:")
    print(f"  read_recording (parse + checks)  {t_read:7.3f} s  {t_read / t_arrow:5.2f}x pyarrow.csv.read_csv")
    print(f"  pyarrow.csv.read_csv              {t_arrow:7.3f} s")
    print(f"  np.loadtxt (the parser before)    {t_loadtxt:7.3f} s  {t_loadtxt / t_arrow:5.2f}x pyarrow.csv.read_csv")
    print(f"  write_recording (CSV)             {t_write:7.3f} s")
    print(f"  repr writer (before)              {t_write_repr:7.3f} s  {t_write_repr / t_write:5.1f}x write_recording")
    print("  read back equals the recording bit for bit")


if __name__ == "__main__":
    main()
