"""Benchmark: calibration of a 10^6-sample recording (not a timed test).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_calibrate.py [--repeat 5] [--rate 720]

The recording: the shipped plan standard_flat with its sample rate raised to `--rate` Hz (720 Hz:
1,002,240 samples), simulated by `fixturegen.calibration.simulate` from fixtures/truth/industrial.yaml (rate
outputs, encoders), written by `recording.write_recording` (NPZ uncompressed, `np.savez`) and as CSV.
The plan's calibrator is rendered exactly as `fixturegen generate` renders the shipped plans' ones.

The baseline is the naive numpy script a competent engineer would write (NAIVE_SCRIPT below): np.load,
per-test means of the sensor columns over each test's window, and a weighted `lstsq` of the means on
the tests' mean regressors, which it is given as a table (what it would hard-code or compute once).
Stacking every sample into one `lstsq` (tests/oracles.py) is kept only as an accuracy check.

CPU time (time.process_time in this process; os.wait4 for child processes), medians over `--repeat`
runs, pinned to one core (`--cpu`, default the last allowed):
  * as processes: `fixturegen calibrate PLAN NPZ --out DIR --K2 --G` (default outputs: calibration.json,
    report.md with its plots, identifiability, the uncompensated variant for Table 1) against
    `python naive.py` (interpreter start-up and imports included in both); target <= 2.5x;
  * the CLI in this process (cli.main), with its parts timed by wrappers;
  * end to end from NPZ in this process, four ways: fixturegen (read_recording + segments + calibrate),
    the generated numpy calibrator (calibrate_npz), the generated C calibrator (np.load + one C loop
    over the samples calling add_sample, then solve, through ctypes), the naive script's function;
  * the generated C's accumulation throughput (samples/s), with encoder angles and at commanded angles;
  * NPZ load alone, and CSV parse (read_recording of the CSV) separately;
and checks that every path's coefficients agree with fixturegen's to 1e-9 relative, element by element
(the naive means to the size of their approximation, printed: a rate test's regressors vary within it).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import os
import sys
import tempfile
import time
from pathlib import Path

# As `fixturegen` itself does (cli._one_blas_thread), before numpy is imported: the in-process runs of
# cli.main below would otherwise spin OpenBLAS threads on the one pinned core.
for _name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import calibrator_driver as driver  # noqa: E402
from timing import child_cpu_seconds, cpu_median  # noqa: E402
from fixturegen.calibration.estimator import TRIADS, CalibrationModel, calibrate, regressors  # noqa: E402
from oracles import stacked_lstsq  # noqa: E402
from fixturegen.codegen import render_station, write_station  # noqa: E402
from fixturegen.derivation.derive import derive_mounting  # noqa: E402
from fixturegen.model.plan import load_plan  # noqa: E402
from fixturegen.calibration.recording import read_recording, write_recording  # noqa: E402
from fixturegen.calibration.segments import reference_models, segments  # noqa: E402
from fixturegen.calibration.simulate import load_truth, simulate  # noqa: E402

MODEL = CalibrationModel(accelerometer_K2=True, gyroscope_G=True)
#: One noise level per sensor axis: the weights of the baselines (generated calibrators, stacked lstsq), so
#: that every path solves the same problem; the default per-test weighting is timed besides.
WEIGHTING = "pooled"

NAIVE_SCRIPT = """\
import sys

import numpy as np


def solve(npz_path, table_path):
    data, table = np.load(npz_path), np.load(table_path)
    start, stop = table["start"], table["stop"]
    counts = stop - start
    theta = {}
    for triad, prefix in (("accelerometer", "acc"), ("gyroscope", "gyr")):
        measured = np.column_stack([data[prefix + "_" + axis] for axis in "xyz"])
        sums = np.vstack([np.zeros((1, 3)), np.cumsum(measured, axis=0)])
        means = (sums[stop] - sums[start]) / counts[:, None] - table[triad + "_reference"]
        z = table[triad + "_regressors"]
        root = np.sqrt(counts)[:, None]
        theta[triad] = [np.linalg.lstsq(z[:, table[triad + "_columns"][axis]] * root, means[:, axis] * root[:, 0],
                                        rcond=None)[0] for axis in range(3)]
    return theta


if __name__ == "__main__":
    theta = solve(sys.argv[1], sys.argv[2])
    np.savez(sys.argv[3], **{triad: np.concatenate(values) for triad, values in theta.items()})
"""


def child_cpu(command: list[str]) -> float:
    """CPU time (user + system) of one child process run to completion, with fixturegen on its path."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    # As installed (pip byte-compiles a wheel): fixturegen's modules from their .pyc (main() compiles them),
    # not compiled anew by every process because the shell set PYTHONDONTWRITEBYTECODE.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return child_cpu_seconds(command, env=env)


def naive_table(path: Path, plan, rec) -> None:
    """What the naive script is given: each test's sample window in the NPZ, its mean regressors and
    mean reference, and the regressor columns each sensor axis estimates (the model's)."""
    tests = segments(plan, rec, reference_models(plan))
    start = np.searchsorted(rec.time, [t.time[0] for t in tests])
    table = {"start": start, "stop": start + np.array([t.n for t in tests])}
    for triad in TRIADS:
        table[f"{triad}_regressors"] = np.array([regressors(triad, t.f_ref, t.w_ref).mean(axis=0) for t in tests])
        table[f"{triad}_reference"] = np.array([(t.f_ref if triad == "accelerometer" else t.w_ref).mean(axis=0)
                                                for t in tests])
        table[f"{triad}_columns"] = np.array([MODEL.columns(triad, axis) for axis in range(3)])
    np.savez(path, **table)


def naive_theta(theta_rows: dict, triad: str) -> np.ndarray:
    """The naive script's coefficients in the order of MODEL.parameter_entries."""
    full = np.zeros((3, 7))
    for axis in range(3):
        full[axis, MODEL.columns(triad, axis)] = theta_rows[triad][axis]
    return np.array([full[i, j] for i, j in MODEL.parameter_entries(triad)])


def worst_relative(got: np.ndarray, want: np.ndarray) -> float:
    estimated = want != 0
    if not np.array_equal(got == 0, ~estimated):
        return np.inf
    return float(np.max(np.abs(got[estimated] - want[estimated]) / np.abs(want[estimated])))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--rate", type=float, default=720.0, help="sample rate of the benchmark plan (Hz)")
    parser.add_argument("--cpu", type=int, default=None, help="core to pin to (default: the last allowed one)")
    args = parser.parse_args()
    import compileall

    compileall.compile_dir(str(ROOT / "fixturegen"), quiet=1)
    cpu = args.cpu if args.cpu is not None else max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        text = (ROOT / "fixtures" / "plans" / "standard_flat.yaml").read_text()
        text = text.replace("name: standard_flat", "name: bench_flat").replace("sample_rate: 200 Hz", f"sample_rate: {args.rate:g} Hz")
        text = text.replace("station: ../stations/flat.yaml", f"station: {ROOT / 'fixtures' / 'stations' / 'flat.yaml'}")
        plan_path = tmp / "bench_flat.yaml"
        plan_path.write_text(text)
        plan = load_plan(plan_path)
        truth = load_truth(ROOT / "fixtures" / "truth" / "industrial.yaml")

        started = time.perf_counter()
        recording = simulate(plan, truth, 1, progress=False)
        t_simulate = time.perf_counter() - started
        npz, csv = tmp / "recording.npz", tmp / "recording.csv"
        write_recording(npz, recording)
        started = time.perf_counter()
        write_recording(csv, recording)
        t_write_csv = time.perf_counter() - started
        n = recording.time.shape[0]
        print(f"recording: {n} samples, {len(plan.tests)} tests, {plan.sample_rate_hz:g} Hz, encoders; "
              f"simulated in {t_simulate:.1f} s; NPZ {npz.stat().st_size / 1e6:.0f} MB (np.savez, uncompressed), "
              f"CSV {csv.stat().st_size / 1e6:.0f} MB written in {t_write_csv:.1f} s")

        sd = derive_mounting(plan)
        write_station(tmp / "generated", sd.station.name, render_station(sd, [plan]))
        station_dir = tmp / "generated" / sd.station.name
        spec = importlib.util.spec_from_file_location(
            "bench_flat_calibrator", station_dir / "calibrator" / "bench_flat" / "bench_flat_calibrator.py")
        generated = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(generated)
        library = driver.build(station_dir, "bench_flat", tmp)
        bits = driver.model_bits(MODEL)

        def fixturegen_end_to_end():
            rec = read_recording(npz, plan)
            return calibrate(segments(plan, rec, reference_models(plan)), MODEL, progress=False, weighting=WEIGHTING)

        table, naive_py = tmp / "naive_table.npz", tmp / "naive.py"
        naive_table(table, plan, read_recording(npz, plan))
        naive_py.write_text(NAIVE_SCRIPT)
        spec = importlib.util.spec_from_file_location("naive", naive_py)
        naive_module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(naive_module)

        def naive_end_to_end():
            return naive_module.solve(npz, table)

        def load_npz():
            with np.load(npz) as data:
                return {name: data[name] for name in data.files}

        def c_end_to_end():
            data = load_npz()
            test_index = _test_index(data["test_id"], plan.test_ids)
            acc = np.column_stack([data[f"acc_{x}"] for x in "xyz"])
            gyr = np.column_stack([data[f"gyr_{x}"] for x in "xyz"])
            step = np.diff(data["time_s"])[data["test_id"][1:] == data["test_id"][:-1]]
            return driver.run(library, test_index, acc, gyr, data["tilt_rad"], data["index_rad"], 0,
                              float(np.median(step)), bits)

        cli_command = [sys.executable, "-m", "fixturegen.cli", "calibrate", str(plan_path), str(npz),
                       "--out", str(tmp / "process_out"), "--K2", "--G"]
        naive_command = [sys.executable, str(naive_py), str(npz), str(table), str(tmp / "naive_theta.npz")]
        # The first calibrate of a plan compiles it (YAML, sympy, derivation: calibration/compiled.py) and
        # caches the result; every later one, as an engineer runs them recording after recording, reuses it.
        t_cli_first = child_cpu(cli_command)
        process_cpu = {"cli": [], "naive": []}
        for _ in range(args.repeat):  # interleaved, so that load on the machine hits both alike
            process_cpu["cli"].append(child_cpu(cli_command))
            process_cpu["naive"].append(child_cpu(naive_command))
        t_cli_process, t_naive_process = (float(np.median(process_cpu[k])) for k in ("cli", "naive"))
        t_cli, cli_parts = cli_time(plan_path, npz, tmp / "cli_out", args.repeat)
        t_fg, result = cpu_median(fixturegen_end_to_end, args.repeat)
        t_py, python = cpu_median(lambda: generated.calibrate_npz(npz, **MODEL.to_dict()), args.repeat)
        t_c_e2e, (status, theta_c, _, _) = cpu_median(c_end_to_end, args.repeat)
        assert status == 0, status
        t_naive, naive_rows = cpu_median(naive_end_to_end, args.repeat)
        t_npz, _ = cpu_median(load_npz, args.repeat)
        t_read_npz, rec = cpu_median(lambda: read_recording(npz, plan), args.repeat)
        t_csv, rec_csv = cpu_median(lambda: read_recording(csv, plan), max(1, min(3, args.repeat)))
        assert np.array_equal(rec_csv.acc, rec.acc) and np.array_equal(rec_csv.tilt, rec.tilt)
        in_memory = segments(plan, rec, reference_models(plan))
        stacked = stacked_lstsq(in_memory, MODEL)  # the accuracy cross-check only: not timed
        t_calibrate_memory, _ = cpu_median(lambda: calibrate(in_memory, MODEL, progress=False, weighting=WEIGHTING),
                                            args.repeat)
        t_per_test_memory, _ = cpu_median(lambda: calibrate(in_memory, MODEL, progress=False), args.repeat)

        test_index = _test_index(rec.test_id, plan.test_ids)
        acc, gyr = np.ascontiguousarray(rec.acc), np.ascontiguousarray(rec.gyr)
        tilt, index = np.ascontiguousarray(rec.tilt), np.ascontiguousarray(rec.index)
        t_c_acc, (status, theta_acc, _, _) = cpu_median(
            lambda: driver.run(library, test_index, acc, gyr, tilt, index, 0, rec.dt, bits), args.repeat)
        t_c_cmd, (status_cmd, theta_cmd, _, _) = cpu_median(
            lambda: driver.run(library, test_index, acc, gyr, None, None, 0, rec.dt, bits), args.repeat)
        assert status == 0 and status_cmd == 0

    t_report = cli_parts["report"]
    print(f"pinned to cpu {cpu}; load average {open('/proc/loadavg').read().split()[0]}")
    print(f"\n{'as processes, CPU (median of %d)' % args.repeat:44s} {'CPU s':>8s}  this / naive")
    print(f"{'  fixturegen calibrate (default outputs)':44s} {t_cli_process:8.3f}  {t_cli_process / t_naive_process:6.2f}x"
          f"  (target <= 2.5x: {'met' if t_cli_process <= 2.5 * t_naive_process else 'NOT met'})")
    print(f"{'  python naive.py (np.load, means, lstsq)':44s} {t_naive_process:8.3f}  {1.0:6.2f}x")
    print(f"{'  first calibrate of the plan (compiles it)':44s} {t_cli_first:8.3f}  {t_cli_first / t_naive_process:6.2f}x")
    print(f"\n{'end to end from NPZ, in this process':44s} {'CPU s':>8s}  this / naive")
    print(f"{'  fixturegen calibrate CLI, all of it':44s} {t_cli:8.3f}  {t_cli / t_naive:6.2f}x")
    print(f"{'  ... without report writing':44s} {t_cli - t_report:8.3f}  {(t_cli - t_report) / t_naive:6.2f}x")
    print(f"{'  fixturegen: read + segments + calibrate':44s} {t_fg:8.3f}  {t_fg / t_naive:6.2f}x")
    print(f"{'  generated numpy calibrator (calibrate_npz)':44s} {t_py:8.3f}  {t_py / t_naive:6.2f}x")
    print(f"{'  generated C calibrator (np.load + C loop)':44s} {t_c_e2e:8.3f}  {t_c_e2e / t_naive:6.2f}x")
    print(f"{'  naive: np.load + per-test means + lstsq':44s} {t_naive:8.3f}  {1.0:6.2f}x")
    print(f"{'parts of the CLI (median, CPU s)':44s}")
    for name, value in cli_parts.items():
        print(f"  {name:42s} {value:8.3f}")
    print(f"{'parts':44s}")
    print(f"{'  np.load of the NPZ':44s} {t_npz:8.3f}")
    print(f"{'  read_recording (NPZ, all checks)':44s} {t_read_npz:8.3f}")
    print(f"{'  read_recording (CSV, all checks)':44s} {t_csv:8.3f}")
    print(f"{'  in memory: calibrate (accumulate + solve)':44s} {t_calibrate_memory:8.3f}")
    print(f"{'  ... with per-test weights (the default)':44s} {t_per_test_memory:8.3f}")
    print(f"{'  generated C, accumulate + solve, encoders':44s} {t_c_acc:8.3f}  = {n / t_c_acc / 1e6:.2f} M samples/s")
    print(f"{'  generated C, commanded angles':44s} {t_c_cmd:8.3f}  = {n / t_c_cmd / 1e6:.2f} M samples/s")

    worst = {"generated numpy": 0.0, "generated C (end to end)": 0.0, "generated C (in memory)": 0.0,
             "stacked lstsq": 0.0}
    naive_worst = 0.0
    for t, triad in enumerate(TRIADS):
        want = result.solutions[triad].theta
        worst["generated numpy"] = max(worst["generated numpy"], worst_relative(python[triad]["theta"], want))
        worst["generated C (end to end)"] = max(worst["generated C (end to end)"], worst_relative(theta_c[t], want))
        worst["generated C (in memory)"] = max(worst["generated C (in memory)"], worst_relative(theta_acc[t], want))
        values = np.array([want[i, j] for i, j in MODEL.parameter_entries(triad)])
        worst["stacked lstsq"] = max(worst["stacked lstsq"], float(np.max(np.abs(stacked[triad] - values) / np.abs(values))))
        solution = result.solutions[triad]
        sigmas = dict(zip(solution.entries, solution.sigma))
        sigmas = np.array([sigmas[entry] for entry in MODEL.parameter_entries(triad)])
        naive_worst = max(naive_worst, float(np.max(np.abs(naive_theta(naive_rows, triad) - values) / sigmas)))
    print("coefficients vs fixturegen calibrate, max elementwise relative difference: "
          + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    print(f"naive per-test means vs fixturegen: up to {naive_worst:.2g} sigma (means of varying regressors)")
    print(f"1e-9 agreement: {'met' if max(worst.values()) <= 1e-9 else 'NOT met'}")
    if max(worst.values()) > 1e-9:
        raise SystemExit("coefficients differ by more than 1e-9")


def cli_time(plan_path: Path, npz: Path, out: Path, repeat: int) -> tuple[float, dict[str, float]]:
    """Median CPU time of `fixturegen calibrate` (cli.main, this process) and of its parts."""
    from fixturegen.calibration import compiled as compiled_module
    from fixturegen.calibration import run as run_module
    from fixturegen import cli
    from fixturegen.calibration import observability as identifiability
    from fixturegen.model import plan as plan_module
    from fixturegen.calibration import recording as recording_module
    from fixturegen.calibration import report
    from fixturegen.calibration import segments as segments_module

    wrapped = {"load_plan (YAML; not called once compiled)": (plan_module, "load_plan"),
               "compiled plan (cached)": (compiled_module, "load_plan_for_calibration"),
               "read_recording": (recording_module, "read_recording"),
               "segments (evaluated; the other variant turned)": (segments_module, "segments"),
               "calibrate (both variants)": (run_module, "calibrate"),
               "identifiability": (identifiability, "analyse"),
               "file hashes (SHA-256 of plan, recording)": (run_module, "file_hash"),
               "report": (report, "write_report"), "calibration.json": (report, "write_calibration_json")}
    spent: dict[str, float] = {}
    originals = {name: getattr(module, attribute) for name, (module, attribute) in wrapped.items()}

    def timed(name, function):
        def call(*a, **k):
            started = time.process_time()
            try:
                return function(*a, **k)
            finally:
                spent[name] = spent.get(name, 0.0) + time.process_time() - started
        return call

    argv = ["calibrate", str(plan_path), str(npz), "--out", str(out), "--K2", "--G", "--weights", WEIGHTING]
    totals, parts = [], {name: [] for name in wrapped}
    try:
        for name, (module, attribute) in wrapped.items():
            setattr(module, attribute, timed(name, originals[name]))
        for _ in range(repeat + 1):  # the first run imports matplotlib and friends: not counted
            spent.clear()
            started = time.process_time()
            with contextlib.redirect_stdout(io.StringIO()):
                assert cli.main(argv) == 0
            totals.append(time.process_time() - started)
            for name in wrapped:
                parts[name].append(spent.get(name, 0.0))
    finally:
        for name, (module, attribute) in wrapped.items():
            setattr(module, attribute, originals[name])
    medians = {name: float(np.median(values[1:])) for name, values in parts.items()}
    medians["report"] += medians.pop("calibration.json")
    return float(np.median(totals[1:])), medians


def _test_index(test_id: np.ndarray, ids: list[int]) -> np.ndarray:
    """Plan test index of each row (ids sorted lookups)."""
    ids_array = np.asarray(ids)
    order = np.argsort(ids_array)
    return order[np.searchsorted(ids_array[order], np.asarray(test_id).astype(np.int64))].astype(np.int32)


if __name__ == "__main__":
    main()
