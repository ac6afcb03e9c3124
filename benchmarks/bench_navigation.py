"""Benchmark: `navigation.navigate` with its compiled (numba) loop against the navigate before it (not a test).

    .venv/bin/python benchmarks/bench_navigation.py [--seconds 600] [--rate 400] [--repeat 5]

The baseline is fixturegen/navigation.py of commit BEFORE (its per-sample Python loop over floats,
calling earth.normal_gravity and earth.radii_of_curvature each step), read with `git show` and run in
this process, so the ratio is what compiling bought. Also shown: the compiled module's own loop run by
Python (`integrate.py_func`), which is slower still (element access of numpy arrays). A moving record with the free vertical channel (noise on rates and specific force);
CPU time (time.process_time), medians over `--repeat`, both in this process. The first compiled call
(numba compile or cache load) is timed separately. Target (issue 15): >= 20x.

    .venv/bin/python benchmarks/bench_navigation.py --paper [--repeat 5]

Fig. 9 of `fixturegen paper`, in this process: `vibration_motion` of the paper's static and vibrated
records (300 s at 1 kHz) and `navigate_with_coefficients` over them as paper/run.py calls it (3 + 4 + 4
coefficient sets: 11 navigations of 3e5 steps; the vibrated record's raw increments made once for its
two passes, as run.py now does, and once per pass in the baseline, as it did). The baseline is commit
7c21eee, before the compiled remainders and corrections: its vibration.py and strapdown.py loaded from
git beside today's (`timing.module_at`). Interleaved, CPU medians over `--repeat`, one BLAS thread (as
the CLI). The coefficient sets are the truth's model and variants of it (the paper's are calibrated:
the same kinds of terms). Also the numba compile of the new kernels in a fresh cache (a child process
with NUMBA_CACHE_DIR empty against one warm).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # as the CLI sets them (cli._one_blas_thread)
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fixturegen.navigation import loop as navigation_loop  # noqa: E402
from fixturegen.attitude import dcm_from_euler  # noqa: E402
from fixturegen.navigation.strapdown import InitialState, navigate  # noqa: E402
from timing import child_cpu_seconds, cpu_median, module_at  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BEFORE = "63bfc24"  # the last commit with the interpreted navigation loop


def navigate_before():
    """`navigate` of commit BEFORE, loaded from git as a module of its own."""
    source = subprocess.run(["git", "-C", str(ROOT), "show", f"{BEFORE}:fixturegen/navigation.py"],
                            capture_output=True, text=True, check=True).stdout
    spec = importlib.util.spec_from_loader("navigation_before", loader=None)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    exec(compile(source, f"{BEFORE}:fixturegen/navigation.py", "exec"), module.__dict__)
    return module.navigate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=600.0)
    parser.add_argument("--rate", type=float, default=400.0, help="sample rate, Hz")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--paper", action="store_true", help="Fig. 9 of the paper run instead (module doc)")
    args = parser.parse_args()
    if args.paper:
        paper_navigation(args.repeat)
        return
    n = int(args.seconds * args.rate)
    rng = np.random.default_rng(0)
    gyro = 1e-3 * rng.standard_normal((n, 3))
    accel = np.array([0.0, 0.0, -9.8]) + 0.1 * rng.standard_normal((n, 3))
    initial = InitialState(0.62, 0.9, 1200.0, dcm_from_euler(0.01, -0.02, 2.1))
    dt = 1.0 / args.rate

    def run(function=navigate):
        return function(initial, gyro, accel, dt, hold_height=False)

    start = time.process_time()
    compiled_result = run()
    first = time.process_time() - start
    compiled, _ = cpu_median(run, args.repeat)
    old = navigate_before()
    before, _ = cpu_median(lambda: run(old), max(1, args.repeat // 2))
    before_result = run(old)
    loop = navigation_loop.integrate
    navigation_loop.integrate = loop.py_func
    try:
        interpreted, _ = cpu_median(run, 1)
    finally:
        navigation_loop.integrate = loop
    difference = np.max(np.abs(compiled_result.v_ned - before_result.v_ned))
    print(f"{n} samples ({args.seconds:g} s at {args.rate:g} Hz), CPU time, medians:")
    print(f"  first compiled call (compile or cache load)  {first:8.3f} s")
    print(f"  navigate, compiled loop                      {compiled:8.3f} s  ({compiled / n * 1e9:6.0f} ns/sample)")
    print(f"  navigate of {BEFORE} (interpreted loop)     {before:8.3f} s  ({before / n * 1e9:6.0f} ns/sample)")
    print(f"  navigation.loop.integrate.py_func           {interpreted:8.3f} s  ({interpreted / n * 1e9:6.0f} ns/sample)")
    print(f"  speed-up over {BEFORE}: {before / compiled:.1f}x; largest velocity difference {difference:.1e} m/s")



# --- Fig. 9 ---------------------------------------------------------------------------------------------

PAPER_BEFORE = "7c21eee"  # the last commit before the compiled remainders and corrections


def baseline_fig9():
    """(vibration_motion, navigate_with_coefficients) of commit PAPER_BEFORE: its vibration.py and
    strapdown.py loaded from git (timing.module_at), and its navigate_with_coefficients, which
    calibrated with ImuModel.apply and made the raw increments on every call, written with them."""
    from fixturegen.paper.evaluation import NavigationRun, navigation_errors

    vibration = module_at(PAPER_BEFORE, "fixturegen/navigation/vibration.py")
    strapdown = module_at(PAPER_BEFORE, "fixturegen/navigation/strapdown.py")

    def navigate_with_coefficients(record, truth, imu_seed, coefficients):
        dtheta_raw, dv_raw = vibration.imu_increments(record, truth, imu_seed)
        run = NavigationRun(record, imu_seed)
        for label, model in coefficients.items():
            dtheta, dv = vibration.corrected_increments(model, dtheta_raw, dv_raw, record.dt)
            result = strapdown.navigate(record.initial_state(), dtheta, dv, record.dt, increments=True,
                                        gravity=record.gravity)
            run.errors[label] = navigation_errors(result, record, label)
        return run

    return vibration.vibration_motion, navigate_with_coefficients


def paper_navigation(repeat: int) -> None:
    """Fig. 9's vibration records and navigations, new against baseline (module doc)."""
    from fixturegen import resources
    from fixturegen.calibration.imu_model import AccelerometerModel, GyroModel, ImuModel
    from fixturegen.calibration.simulate import load_truth, true_reference_models
    from fixturegen.model.plan import load_plan
    from fixturegen.navigation.vibration import STATIC, imu_increments, vibration_motion
    from fixturegen.paper.evaluation import navigate_with_coefficients
    from fixturegen.paper.run import NAV_INDEX, NAV_TILT, SIZES, SPECTRUM

    examples = resources.examples_dir()
    truth = load_truth(examples / "truth" / "paper_special45_k2.yaml")
    plan = load_plan(examples / "plans" / "paper_special45.yaml")
    true_model = true_reference_models(plan, truth)["default"]
    c_rest = true_model.dcm(NAV_TILT, NAV_INDEX)[0]
    site = plan.station.site
    sizes = SIZES[False]
    acc, gyr = truth.imu.accelerometer, truth.imu.gyroscope
    static_sets = {"true": truth.imu,
                   "scaled": ImuModel(AccelerometerModel(acc.bias, 1.1 * acc.K, acc.K2), GyroModel(gyr.bias, 0.9 * gyr.K, gyr.G)),
                   "zero": ImuModel()}
    vibrated_sets = {**static_sets, "no K2": ImuModel(AccelerometerModel(acc.bias, acc.K, None), gyr)}

    def records_of(motion):
        return {name: motion(spectrum, sizes["nav_s"], sizes["nav_hz"], c_rest, true_model.latitude,
                             float(site.longitude), float(site.height), true_model.gravity, 20)
                for name, spectrum in (("static", STATIC), ("vibration", SPECTRUM))}

    def navigations(records):
        """As paper/run.py now: the vibrated record's raw increments made once for its two passes."""
        raw = imu_increments(records["vibration"], truth, 22)
        return [navigate_with_coefficients(records["static"], truth, 21, static_sets),
                navigate_with_coefficients(records["vibration"], truth, 22, vibrated_sets, raw=raw),
                navigate_with_coefficients(records["vibration"], truth, 22, vibrated_sets, raw=raw)]

    baseline_motion, baseline_navigate_with_coefficients = baseline_fig9()

    def baseline_navigations(records):
        return [baseline_navigate_with_coefficients(records["static"], truth, 21, static_sets),
                baseline_navigate_with_coefficients(records["vibration"], truth, 22, vibrated_sets),
                baseline_navigate_with_coefficients(records["vibration"], truth, 22, vibrated_sets)]

    implementations = {"new": (vibration_motion, navigations),
                       "baseline": (baseline_motion, baseline_navigations)}
    outputs = {}
    for name, (motion, navigation) in implementations.items():  # untimed: numba cache loads, imports
        records = records_of(motion)
        outputs[name] = records, navigation(records)
    times = {name: {"motion": [], "navigation": []} for name in implementations}
    for _ in range(repeat):
        for name, (motion, navigation) in implementations.items():
            start = time.process_time()
            records = records_of(motion)
            middle = time.process_time()
            navigation(records)
            times[name]["motion"].append(middle - start)
            times[name]["navigation"].append(time.process_time() - middle)

    (new_records, new_runs), (old_records, old_runs) = outputs["new"], outputs["baseline"]
    worst = 0.0
    for new_run, old_run in zip(new_runs, old_runs):
        for label, errors in old_run.errors.items():
            for field in ("position", "velocity"):
                reference = getattr(errors, field)
                worst = max(worst, np.max(np.abs(getattr(new_run.errors[label], field) - reference)) / np.max(np.abs(reference)))
    motion_worst = max(np.max(np.abs(getattr(new_records[k], f) - getattr(old_records[k], f))) / np.max(np.abs(getattr(old_records[k], f)))
                       for k in new_records for f in ("dv", "dtheta", "f_squared"))
    median = {name: {part: float(np.median(values)) for part, values in parts.items()} for name, parts in times.items()}
    n = new_records["vibration"].n
    print(f"Fig. 9 of the paper: 2 records of {n} samples, 11 navigations; CPU time, medians of {repeat}:")
    print(f"{'':33s}{'baseline':>10s}{'new':>10s}{'ratio':>8s}")
    for part, title in (("motion", "vibration_motion x2"), ("navigation", "navigate_with_coefficients x3")):
        old, new = median["baseline"][part], median["new"][part]
        print(f"  {title:31s}{old:9.3f}s{new:9.3f}s{old / new:7.2f}x")
    old, new = sum(median["baseline"].values()), sum(median["new"].values())
    print(f"  {'both':31s}{old:9.3f}s{new:9.3f}s{old / new:7.2f}x")
    print(f"  largest difference, relative to each series' largest value: records {motion_worst:.1e}, "
          f"navigation errors {worst:.1e}")
    loop_only = _compile_cost(LOOP_ONLY)
    print(f"  numba compile in a fresh cache (once per install): {_compile_cost(FIG9_KERNELS):.2f} s CPU for every "
          f"kernel of this path, {loop_only:.2f} s of it for navigation.loop.integrate alone (the baseline's)")


# Child scripts for _compile_cost: a short record through every kernel of Fig. 9, and the strapdown
# update alone (what the baseline compiles).
FIG9_KERNELS = ("from fixturegen.navigation.vibration import VibrationSpectrum, vibration_motion, corrected_increments;"
                "from fixturegen.navigation.strapdown import navigate; from fixturegen.calibration.imu_model import ImuModel;"
                "import numpy as np; r = vibration_motion(VibrationSpectrum(), 1.0, 1000.0, np.eye(3), 0.6, 0.2, 0.0, 9.8, 1);"
                "d = corrected_increments(ImuModel(), r.dtheta, r.dv, r.dt);"
                "navigate(r.initial_state(), d[0], d[1], r.dt, increments=True)")
LOOP_ONLY = ("import numpy as np; from fixturegen.navigation.loop import integrate;"
             "integrate(np.zeros((9, 4)), np.zeros((9, 3)), np.zeros((9, 3)), np.array([0.6, 0.0]),"
             " np.array([0.0] * 6 + [1.0, 0.0, 0.0, 0.0]), 0.001, True, 0.0)")


def _compile_cost(script: str) -> float:
    """CPU of a child running `script` with an empty numba cache, minus the same child with a warm one
    (the median of three each)."""
    command = [sys.executable, "-c", script]
    child_cpu_seconds(command)  # fills the warm cache
    warm = sorted(child_cpu_seconds(command) for _ in range(3))[1]
    cold = []
    for _ in range(3):
        with tempfile.TemporaryDirectory() as cache:
            cold.append(child_cpu_seconds(command, env={**os.environ, "NUMBA_CACHE_DIR": cache}))
    return sorted(cold)[1] - warm


if __name__ == "__main__":
    main()
