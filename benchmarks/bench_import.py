"""Benchmark: `fixturegen import` of a logger CSV against the script a competent engineer writes (not a timed test).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_import.py [--rows 1000000] [--repeat 5]

The log: `--rows` rows of a packet counter (16 bit, wrapping) and six sensor columns (m/s^2, deg/s, 9
significant digits), ten sections in a section list file. Medians over `--repeat` runs in one process
(wall and CPU time):
  * fixturegen: `importer.import_log` (map YAML + schema check, CSV parse, unit conversion, counter
    unwrap, sections, atomic NPZ write);
  * baseline: `np.loadtxt(delimiter=",", skiprows=1)` of the same file, the same conversions done by hand
    (unwrap, deg -> rad, test ids from the section list) and `np.savez` -- what one writes for one log;
and checks that both NPZ files hold the same arrays.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fixturegen.calibration.importer import import_log  # noqa: E402
from timing import timed  # noqa: E402

MAP = """kind: columns
name: bench
sample: {column: PacketCounter, rate: 100 Hz, wrap: 65536}
accelerometer: {columns: [Acc_X, Acc_Y, Acc_Z], unit: m/s^2}
gyroscope: {columns: [Gyr_X, Gyr_Y, Gyr_Z], unit: deg/s}
tests: {file: sections.csv}
"""


def write_log(directory: Path, rows: int) -> Path:
    rng = np.random.default_rng(0)
    data = rng.standard_normal((rows, 6)) * [0.01, 0.01, 0.01, 0.1, 0.1, 0.1] + [0, 0, 9.81, 0, 0, 0]
    counter = np.arange(rows) % 65536
    with open(directory / "log.csv", "w") as handle:
        handle.write("PacketCounter,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n")
        np.savetxt(handle, np.column_stack([counter, data]), delimiter=",", fmt=["%d"] + ["%.9g"] * 6)
    bounds = np.linspace(0, rows, 11).astype(int)
    (directory / "sections.csv").write_text("".join(f"{k + 1},{a},{b}\n" for k, (a, b) in
                                                    enumerate(zip(bounds[:-1], bounds[1:]))))
    (directory / "columns.yaml").write_text(MAP)
    return directory / "log.csv"


def baseline(directory: Path, out: Path) -> None:
    table = np.loadtxt(directory / "log.csv", delimiter=",", skiprows=1)
    steps = np.mod(np.diff(table[:, 0]), 65536)
    time_s = np.concatenate(([0.0], np.cumsum(steps))) / 100.0
    test_id = np.zeros(len(table), dtype=np.int64)
    for test, start, end in np.loadtxt(directory / "sections.csv", delimiter=",", dtype=np.int64, ndmin=2):
        test_id[start:end] = test
    arrays = {"time_s": time_s, "test_id": test_id}
    for k, axis in enumerate("xyz"):
        arrays[f"acc_{axis}"] = table[:, 1 + k]
        arrays[f"gyr_{axis}"] = table[:, 4 + k] * (np.pi / 180)
    with open(out, "wb") as handle:
        np.savez(handle, **arrays)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as name:
        directory = Path(name)
        write_log(directory, args.rows)
        ours, theirs = directory / "ours.npz", directory / "baseline.npz"
        fixturegen = timed(lambda: import_log(directory / "log.csv", directory / "columns.yaml", ours), args.repeat)
        reference = timed(lambda: baseline(directory, theirs), args.repeat)
        a, b = np.load(ours), np.load(theirs)
        for key in b.files:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-15, atol=0, err_msg=key)
    print(f"{args.rows} rows, median of {args.repeat}")
    print(f"fixturegen import_log : {fixturegen[0]:.3f} s wall, {fixturegen[1]:.3f} s CPU")
    print(f"np.loadtxt baseline   : {reference[0]:.3f} s wall, {reference[1]:.3f} s CPU")
    print(f"ratio (fixturegen / baseline): {fixturegen[0] / reference[0]:.2f}x wall, "
          f"{fixturegen[1] / reference[1]:.2f}x CPU")


if __name__ == "__main__":
    main()
