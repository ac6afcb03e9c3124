"""Benchmark: the residual plots of `fixturegen calibrate`, SVG (calibration/svg_plot.py) against the
matplotlib PNG path (`--plots png`), in the same process (not a test).

    .venv/bin/python benchmarks/bench_plots.py [--repeat 15]

For each shipped plan (fixtures/plans), a recording simulated from fixtures/truth/industrial.yaml
(seed 0) is calibrated once; then `report.plot_residuals` writes both triads' plots, as SVG and as PNG,
interleaved, `--repeat` times each (after one untimed call each: the PNG path's first call imports
matplotlib). CPU time (time.process_time), medians, per plot (a call writes two).

Import cost, each in a fresh interpreter after `import numpy` (CPU of the import statement alone, medians
over `--repeat`): what the SVG path adds (fixturegen.calibration.svg_plot), matplotlib with pyplot (the
PNG path), and, for scale, jinja2 and pygal if installed (the alternatives svg_plot's docstring weighs).
And `fixturegen calibrate` of the standard_flat recording as a process (CPU of the child from os.wait4,
interleaved, medians over `--repeat`) with `--plots svg` (the default), `png` and `none`.
Targets (issue 15): each SVG well under 10 ms CPU for 20-30 tests; the SVG path's import under ~20 ms.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

for _name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # as the CLI sets them (cli._one_blas_thread)
    os.environ.setdefault(_name, "1")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.timing import cpu_median  # noqa: E402

IMPORTS = {
    "fixturegen.calibration.svg_plot (SVG path)": "import fixturegen.calibration.svg_plot",
    "matplotlib + pyplot, Agg (PNG path)": "import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot",
    "jinja2 (for scale)": "import jinja2",
    "pygal (for scale)": "import pygal",
}
CHILD = """
import sys, time
import numpy
start = time.process_time()
try:
    exec(sys.argv[1])
except ImportError:
    print("missing")
else:
    print(time.process_time() - start)
"""


def import_cpu(statement: str, repeat: int) -> float | None:
    """Median CPU seconds of `statement` in a fresh interpreter that has imported numpy; None if not installed."""
    times = []
    for _ in range(repeat):
        out = subprocess.run([sys.executable, "-c", CHILD, statement], capture_output=True, text=True, check=True,
                             cwd=ROOT).stdout.strip()
        if out == "missing":
            return None
        times.append(float(out))
    return statistics.median(times)


def child_cpu_seconds(command: list) -> float:
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(process.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{command} failed")
    return usage.ru_utime + usage.ru_stime


def calibrate_processes(folder: Path, repeat: int) -> dict[str, float]:
    """Median CPU seconds of `fixturegen calibrate` of standard_flat as a process, per --plots choice."""
    plan = ROOT / "fixtures" / "plans" / "standard_flat.yaml"
    script = str(Path(sys.executable).with_name("fixturegen"))
    times: dict[str, list[float]] = {"svg": [], "png": [], "none": []}
    for _ in range(repeat):
        for kind, spent in times.items():
            spent.append(child_cpu_seconds([script, "calibrate", plan, folder / "standard_flat" / "recording.npz",
                                            "--out", folder / f"cli-{kind}", "--plots", kind]))
    return {kind: statistics.median(spent) for kind, spent in times.items()}


def plan_results(folder: Path) -> dict[str, object]:
    """Each shipped plan's CalibrationResult from a simulated recording."""
    from fixturegen.calibration.recording import read_recording
    from fixturegen.calibration.run import calibrate_plan
    from fixturegen.calibration.simulate import load_truth, run
    from fixturegen.model.plan import load_plan

    truth = load_truth(ROOT / "fixtures" / "truth" / "industrial.yaml")
    results = {}
    for path in sorted((ROOT / "fixtures" / "plans").glob("*.yaml")):
        plan = load_plan(path)
        out = folder / path.stem
        run(plan, truth, 0, out)
        results[path.stem] = calibrate_plan(plan, read_recording(out / "recording.npz", plan=plan)).result
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    args = parser.parse_args()
    from fixturegen.calibration.report import plot_residuals
    from fixturegen.calibration.svg_plot import Series, error_bar_chart

    print(f"CPU time, medians of {args.repeat}, per plot (each call writes both triads' plots):")
    print(f"  {'plan':28s} {'tests':>5s} {'SVG ms':>8s} {'render ms':>9s} {'PNG ms':>8s} {'PNG / SVG':>9s} "
          f"{'SVG bytes':>9s}")
    with tempfile.TemporaryDirectory() as temporary:
        folder = Path(temporary)
        for name, result in plan_results(folder).items():
            svg_folder, png_folder = folder / f"{name}-svg", folder / f"{name}-png"
            svg_folder.mkdir()
            png_folder.mkdir()
            plot_residuals(result, svg_folder, kind="svg")
            plot_residuals(result, png_folder, kind="png")  # imports matplotlib: untimed
            svg, png = [], []
            for _ in range(args.repeat):  # interleaved: the shared machine's load hits both alike
                svg.append(cpu_median(lambda: plot_residuals(result, svg_folder, kind="svg"), 1)[0] / 2)
                png.append(cpu_median(lambda: plot_residuals(result, png_folder, kind="png"), 1)[0] / 2)
            tests = [r.test_id for r in result.residuals]
            series = [Series(a, [float(r.mean["accelerometer"][k]) for r in result.residuals],
                             [float(r.mean_sigma["accelerometer"][k]) for r in result.residuals], (k - 1) * 0.2)
                      for k, a in enumerate("xyz")]
            render, _ = cpu_median(lambda: error_bar_chart(tests, series, "t", "x", "y"), args.repeat)
            size = (svg_folder / "residuals_accelerometer.svg").stat().st_size
            svg_ms, png_ms = statistics.median(svg) * 1e3, statistics.median(png) * 1e3
            print(f"  {name:28s} {len(tests):5d} {svg_ms:8.2f} {render * 1e3:9.2f} {png_ms:8.1f} "
                  f"{png_ms / svg_ms:8.0f}x {size:9d}")
        processes = calibrate_processes(folder, args.repeat)
    print(f"fixturegen calibrate standard_flat as a process, CPU s, medians of {args.repeat}: "
          + ", ".join(f"--plots {kind} {seconds:.3f}" for kind, seconds in processes.items())
          + f"; png - svg {processes['png'] - processes['svg']:.3f}, "
          f"svg - none {processes['svg'] - processes['none']:.3f}")
    print(f"Import, CPU ms after `import numpy` in a fresh interpreter, medians of {args.repeat}:")
    for label, statement in IMPORTS.items():
        seconds = import_cpu(statement, args.repeat)
        print(f"  {label:45s} " + ("not installed" if seconds is None else f"{seconds * 1e3:7.1f}"))


if __name__ == "__main__":
    main()
