"""Benchmark: `navigation.navigate` with its compiled (numba) loop against the navigate before it (not a test).

    .venv/bin/python benchmarks/bench_navigation.py [--seconds 600] [--rate 400] [--repeat 5]

The baseline is fixturegen/navigation.py of commit BEFORE (its per-sample Python loop over floats,
calling earth.normal_gravity and earth.radii_of_curvature each step), read with `git show` and run in
this process, so the ratio is what compiling bought. Also shown: the compiled module's own loop run by
Python (`integrate.py_func`), which is slower still (element access of numpy arrays). A moving record with the free vertical channel (noise on rates and specific force);
CPU time (time.process_time), medians over `--repeat`, both in this process. The first compiled call
(numba compile or cache load) is timed separately. Target (issue 15): >= 20x.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fixturegen.navigation import loop as navigation_loop  # noqa: E402
from fixturegen.attitude import dcm_from_euler  # noqa: E402
from fixturegen.navigation.strapdown import InitialState, navigate  # noqa: E402
from timing import cpu_median  # noqa: E402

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
    args = parser.parse_args()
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


if __name__ == "__main__":
    main()
