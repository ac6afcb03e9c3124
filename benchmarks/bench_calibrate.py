"""Benchmark: calibration of a 10^6-sample recording (not a timed test).

    PYTHONPATH=. /work/main/.venv/bin/python benchmarks/bench_calibrate.py [--samples 1000000] [--repeat 5]

Measures, in one run, medians over `--repeat`:
  * end to end from NPZ: load the arrays, accumulate per-test sufficient statistics, solve (references stored
    in the NPZ, as the segments step would hand them over);
  * the same with the references computed from the table angles by StationFunctions (numpy lambdify);
  * CSV parse time of the same recording, separately;
  * accumulation throughput of a C accumulator (the fixed-size per-sample loop of calibrate.py written out in
    C99 here; the project's code generator is to emit the same loop) and of the numpy accumulator;
  * the naive baseline: numpy `lstsq` over every stacked sample;
and checks that the coefficients agree to 1e-9 (relative to the largest coefficient of each triad).
"""

from __future__ import annotations

import argparse
import ctypes
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fixturegen.calibrate import (TRIADS, CalibrationModel, TestStatistics, TriadStatistics, accumulate, solve,  # noqa: E402
                                  stacked_lstsq)
from tests.synthetic import INDUSTRIAL_NOISE, SyntheticSegment, plan_for, simulate_segments, station_functions, typical_truth  # noqa: E402

MODEL = CalibrationModel(accelerometer_K2=True, gyroscope_G=True)

C_ACCUMULATOR = r"""
/* Per-sample accumulation of the calibration's sufficient statistics (fixturegen/calibrate.py):
   for each triad, z (7) and e (3) per sample; sums S_zz (7x7, upper triangle), S_ze (7x3), S_ee (3x3). */
#include <stddef.h>
static void add(double *Szz, double *Sze, double *See, const double z[7], const double e[3]) {
    for (int i = 0; i < 7; ++i) {
        for (int j = i; j < 7; ++j) Szz[7 * i + j] += z[i] * z[j];
        for (int k = 0; k < 3; ++k) Sze[3 * i + k] += z[i] * e[k];
    }
    for (int k = 0; k < 3; ++k)
        for (int l = k; l < 3; ++l) See[3 * k + l] += e[k] * e[l];
}
void accumulate(size_t n, const double *acc, const double *gyr, const double *f, const double *w,
                double *Szz_a, double *Sze_a, double *See_a, double *Szz_g, double *Sze_g, double *See_g) {
    for (size_t s = 0; s < n; ++s) {
        const double *fs = f + 3 * s, *ws = w + 3 * s, *as = acc + 3 * s, *gs = gyr + 3 * s;
        const double za[7] = {1.0, fs[0], fs[1], fs[2], fs[0] * fs[0], fs[1] * fs[1], fs[2] * fs[2]};
        const double ea[3] = {as[0] - fs[0], as[1] - fs[1], as[2] - fs[2]};
        const double zg[7] = {1.0, ws[0], ws[1], ws[2], fs[0], fs[1], fs[2]};
        const double eg[3] = {gs[0] - ws[0], gs[1] - ws[1], gs[2] - ws[2]};
        add(Szz_a, Sze_a, See_a, za, ea);
        add(Szz_g, Sze_g, See_g, zg, eg);
    }
}
"""


def compile_accumulator(directory: Path):
    source = directory / "accumulate.c"
    library = directory / "libaccumulate.so"
    source.write_text(C_ACCUMULATOR)
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(library), str(source)], check=True)
    lib = ctypes.CDLL(str(library))
    pointer = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
    lib.accumulate.argtypes = [ctypes.c_size_t] + [pointer] * 10
    lib.accumulate.restype = None
    return lib


def c_statistics(lib, segment) -> TestStatistics:
    triads = {}
    out = [np.zeros(49), np.zeros(21), np.zeros(9), np.zeros(49), np.zeros(21), np.zeros(9)]
    n = segment.time.shape[0]
    lib.accumulate(n, segment.acc, segment.gyr, segment.f_ref, segment.w_ref, *out)
    for t, triad in enumerate(TRIADS):
        Szz, Sze, See = out[3 * t].reshape(7, 7), out[3 * t + 1].reshape(7, 3), out[3 * t + 2].reshape(3, 3)
        Szz = np.triu(Szz) + np.triu(Szz, 1).T
        See = np.triu(See) + np.triu(See, 1).T
        triads[triad] = TriadStatistics(n, Szz, Sze, See)
    period = segment.time[1] - segment.time[0]
    return TestStatistics(segment.test_id, segment.type, segment.axis, n * period, triads)


def median_time(function, repeat: int):
    times, value = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        value = function()
        times.append(time.perf_counter() - start)
    return float(np.median(times)), value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    functions = station_functions("flat")
    plan = plan_for("flat", dwell=60.0, rate_deg_s=10.0, turns=2)
    total_seconds = sum(t.duration for t in plan)
    fs = args.samples / total_seconds
    segments = simulate_segments(functions, plan, typical_truth(), INDUSTRIAL_NOISE, fs, np.random.default_rng(1))
    n = sum(s.time.shape[0] for s in segments)
    print(f"recording: {n} samples, {len(segments)} tests, {fs:.1f} Hz")

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        npz = tmp / "recording.npz"
        bounds = np.cumsum([0] + [s.time.shape[0] for s in segments])
        np.savez(npz, time=np.concatenate([s.time for s in segments]), acc=np.vstack([s.acc for s in segments]),
                 gyr=np.vstack([s.gyr for s in segments]), f_ref=np.vstack([s.f_ref for s in segments]),
                 w_ref=np.vstack([s.w_ref for s in segments]), tilt=np.concatenate([s.tilt for s in segments]),
                 index=np.concatenate([s.index for s in segments]), bounds=bounds)

        def load_segments(with_references: bool):
            data = np.load(npz)
            arrays = {k: data[k] for k in ("time", "acc", "gyr", "tilt", "index", "bounds")}
            if with_references:
                arrays["f_ref"], arrays["w_ref"] = data["f_ref"], data["w_ref"]
            out = []
            for k, test in enumerate(plan):
                part = slice(arrays["bounds"][k], arrays["bounds"][k + 1])
                tilt, index = arrays["tilt"][part], arrays["index"][part]
                if with_references:
                    f, w = arrays["f_ref"][part], arrays["w_ref"][part]
                else:
                    rates = (test.rate if test.axis == "tilt" else 0.0, test.rate if test.axis == "index" else 0.0)
                    f, w = functions.references(tilt, index, rates[0], rates[1], functions.measured)
                out.append(SyntheticSegment(test.test_id, test.type, test.axis, arrays["time"][part],
                                            arrays["acc"][part], arrays["gyr"][part], f, w, tilt, index))
            return out

        def end_to_end(with_references=True):
            return solve([accumulate(s) for s in load_segments(with_references)], MODEL, INDUSTRIAL_NOISE)

        t_e2e, result = median_time(end_to_end, args.repeat)
        t_e2e_refs, result_refs = median_time(lambda: end_to_end(False), args.repeat)
        t_naive, naive = median_time(lambda: stacked_lstsq(load_segments(True), MODEL, INDUSTRIAL_NOISE),
                                     max(1, args.repeat // 2))

        csv = tmp / "recording.csv"
        columns = np.column_stack([np.concatenate([s.time for s in segments]),
                                   np.concatenate([np.full(s.time.shape[0], s.test_id) for s in segments]),
                                   np.vstack([s.acc for s in segments]), np.vstack([s.gyr for s in segments])])
        np.savetxt(csv, columns, delimiter=",", fmt="%.17g", header="time,test_id,ax,ay,az,gx,gy,gz")
        t_csv_loadtxt, _ = median_time(lambda: np.loadtxt(csv, delimiter=","), 1)
        t_csv_fast, parsed = median_time(
            lambda: np.fromstring(csv.read_text().split("\n", 1)[1].replace("\n", ","), sep=",").reshape(-1, 8),
            max(1, args.repeat // 2))
        assert np.array_equal(parsed, columns)

        in_memory = load_segments(True)
        t_memory, _ = median_time(lambda: solve([accumulate(s) for s in in_memory], MODEL, INDUSTRIAL_NOISE),
                                  args.repeat)
        t_naive_memory, _ = median_time(lambda: stacked_lstsq(in_memory, MODEL, INDUSTRIAL_NOISE),
                                        max(1, args.repeat // 2))
        lib = compile_accumulator(tmp)
        # The C loop reads row-major (n, 3) arrays; make them contiguous once, outside the timing.
        for s in segments:
            s.f_ref, s.w_ref = np.ascontiguousarray(s.f_ref), np.ascontiguousarray(s.w_ref)
        t_c, c_stats = median_time(lambda: [c_statistics(lib, s) for s in segments], args.repeat)
        t_np_acc, np_stats = median_time(lambda: [accumulate(s) for s in segments], args.repeat)
        result_c = solve(c_stats, MODEL, INDUSTRIAL_NOISE)

    print(f"end to end from NPZ (references stored)       median {t_e2e:.3f} s")
    print(f"end to end from NPZ (references from angles)  median {t_e2e_refs:.3f} s")
    print(f"naive stacked lstsq (NPZ load + lstsq)        median {t_naive:.3f} s   ratio naive / end-to-end {t_naive / t_e2e:.1f}x")
    print(f"in memory: accumulate + solve               median {t_memory:.3f} s; naive lstsq {t_naive_memory:.3f} s; "
          f"ratio {t_naive_memory / t_memory:.1f}x")
    print(f"CSV parse (np.loadtxt)                        {t_csv_loadtxt:.3f} s")
    print(f"CSV parse (np.fromstring)                     median {t_csv_fast:.3f} s")
    print(f"accumulation, C (-O2, one core)               median {t_c * 1e3:.1f} ms  = {n / t_c / 1e6:.1f} M samples/s")
    print(f"accumulation, numpy                           median {t_np_acc * 1e3:.1f} ms  = {n / t_np_acc / 1e6:.1f} M samples/s")
    print(f"C accumulation vs naive stacked lstsq         {t_naive / t_c:.1f}x")
    worst = worst_refs = 0.0
    for triad in TRIADS:
        scale = np.max(np.abs(naive[triad]))
        for values in (result.solutions[triad].values, result_c.solutions[triad].values):
            worst = max(worst, np.max(np.abs(values - naive[triad])) / scale)
        worst_refs = max(worst_refs, np.max(np.abs(result_refs.solutions[triad].values - naive[triad])) / scale)
    print(f"coefficients vs naive: max relative difference {worst:.2e} (stored refs, C); "
          f"{worst_refs:.2e} (refs recomputed)")
    if worst > 1e-9:
        raise SystemExit("coefficients differ from the naive solution by more than 1e-9")


if __name__ == "__main__":
    main()
