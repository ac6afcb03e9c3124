"""Benchmark: the five PNG figures of `fixturegen paper`, fixed margins (fixturegen/figures.py) against the
figure code of commit BEFORE (matplotlib's constrained layout, pyplot), on the same results (not a test).

    .venv/bin/python benchmarks/bench_paper_figures.py [--repeat 5] [--quick]

One `paper.compute` (the full run's sizes, or `--quick`'s) gives the PaperResults. The baseline is the
plot functions of BEFORE's fixturegen/paper/run.py and derivation/metrics_report.py (loaded from git by
timing.module_at), run on the same results. Two measurements, CPU time (time.process_time), medians
of `--repeat`, the two variants interleaved:
- in this process, each variant writing fig6, fig8, fig9, fig9_static and fig9_velocity into a folder of
  its own, `--repeat` times after one untimed set each (the first draw in a process loads fonts);
- the first set in a fresh process, as `fixturegen paper` pays it (matplotlib's import included): a child
  that loads the results from a pickle (untimed) and writes the five figures once.
"""

from __future__ import annotations

import argparse
import os
import pickle
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # as the CLI sets them (cli._one_blas_thread)
    os.environ.setdefault(_name, "1")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.timing import module_at  # noqa: E402

BEFORE = "7c21eee"  # the last commit whose figures used the constrained layout
VARIANTS = ("fixed margins", f"{BEFORE} (constrained layout)")
TITLES = {"fig6": "Fig. 6: correction matrix $C_B^X$ of special45 along each deviation",
          "fig9": "Fig. 9: position error over random vibration (special45, truth with K2)",
          "fig9_static": "Position error at rest, no vibration (special45, initial attitude = true case attitude)"}


def before_functions() -> dict:
    """BEFORE's plot functions (timing.module_at); each call inside an rc_context, since BEFORE's figures set
    matplotlib's rcParams for the whole process."""
    run = module_at(BEFORE, "fixturegen/paper/run.py")
    metrics_report = module_at(BEFORE, "fixturegen/derivation/metrics_report.py")

    def restoring(function):
        def call(*args):
            import matplotlib

            with matplotlib.rc_context():
                function(*args)
        return call

    return {name: restoring(function) for name, function in
            (("plot_sweeps", metrics_report.plot_sweeps), ("plot_fig8", run.plot_fig8), ("plot_fig9", run.plot_fig9),
             ("plot_velocity", run.plot_velocity))}


def current_functions() -> dict:
    from fixturegen.derivation import metrics_report
    from fixturegen.paper import run

    return {"plot_sweeps": metrics_report.plot_sweeps, "plot_fig8": run.plot_fig8, "plot_fig9": run.plot_fig9,
            "plot_velocity": run.plot_velocity}


def writers(functions, results, folder: Path) -> dict:
    """name -> a call that writes that figure of `results` into `folder`, as `paper.write` does."""
    return {
        "fig6": lambda: functions["plot_sweeps"](results.fig6["sweeps"], folder / "fig6.png", TITLES["fig6"]),
        "fig8": lambda: functions["plot_fig8"](results.fig8, folder / "fig8.png"),
        "fig9": lambda: functions["plot_fig9"](results, folder / "fig9.png", ["vibration", "vibration, self-aligned"],
                                               TITLES["fig9"]),
        "fig9_static": lambda: functions["plot_fig9"](results, folder / "fig9_static.png", ["static"],
                                                      TITLES["fig9_static"]),
        "fig9_velocity": lambda: functions["plot_velocity"](results, folder / "fig9_velocity.png"),
    }


def functions_of(variant: str) -> dict:
    return current_functions() if variant == VARIANTS[0] else before_functions()


def child(variant: str, pickled: Path, folder: Path) -> None:
    """Print the CPU seconds of one set of figures in this fresh process (loading the results untimed)."""
    with open(pickled, "rb") as file:
        results = pickle.load(file)
    calls = writers(functions_of(variant), results, folder)
    start = time.process_time()
    for call in calls.values():
        call()
    print(time.process_time() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="the results of `paper --quick` (faster to compute)")
    parser.add_argument("--child", nargs=3, metavar=("VARIANT", "PICKLE", "FOLDER"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        return child(args.child[0], Path(args.child[1]), Path(args.child[2]))
    from fixturegen.paper import run

    start = time.process_time()
    results = run.compute(quick=args.quick, seed=1)
    print(f"paper.compute(quick={args.quick}, seed=1): {time.process_time() - start:.1f} s CPU (untimed below)")
    with tempfile.TemporaryDirectory() as temporary:
        folders = {variant: Path(temporary, f"variant{k}") for k, variant in enumerate(VARIANTS)}
        for folder in folders.values():
            folder.mkdir()
        pickled = Path(temporary, "results.pickle")
        with open(pickled, "wb") as file:
            pickle.dump(results, file)
        fresh = {variant: [] for variant in VARIANTS}
        for _ in range(args.repeat):  # interleaved: the shared machine's load hits both alike
            for variant, spent in fresh.items():
                out = subprocess.run([sys.executable, __file__, "--child", variant, str(pickled), str(folders[variant])],
                                     capture_output=True, text=True, check=True).stdout
                spent.append(float(out))
        sets = {variant: writers(functions_of(variant), results, folders[variant]) for variant in VARIANTS}
        times = {variant: {name: [] for name in calls} for variant, calls in sets.items()}
        for k in range(args.repeat + 1):
            for variant, calls in sets.items():
                for name, call in calls.items():
                    figure_start = time.process_time()
                    call()
                    times[variant][name].append(time.process_time() - figure_start)
                if k == 0:  # the untimed first set
                    for spent in times[variant].values():
                        spent.clear()
    names = list(next(iter(times.values())))
    print(f"CPU s, medians of {args.repeat}; in this process after one untimed set, and a first set in a fresh process:")
    print(f"  {'':32s}" + "".join(f"{name:>14s}" for name in names) + f"{'set':>9s}{'fresh process':>15s}")
    in_process = {}
    for variant, by_name in times.items():
        row = {name: statistics.median(spent) for name, spent in by_name.items()}
        in_process[variant] = statistics.median([sum(spent[k] for spent in by_name.values())
                                                 for k in range(args.repeat)])
        print(f"  {variant:32s}" + "".join(f"{row[name]:14.3f}" for name in names)
              + f"{in_process[variant]:9.3f}{statistics.median(fresh[variant]):15.3f}")
    (fixed, before), (fixed_fresh, before_fresh) = in_process.values(), [statistics.median(fresh[v]) for v in VARIANTS]
    print(f"fixed margins against {BEFORE}'s figures: {before / fixed:.2f}x less CPU in process ({fixed:.3f} s against "
          f"{before:.3f} s for the set), {before_fresh / fixed_fresh:.2f}x for the first set in a fresh process "
          f"({fixed_fresh:.3f} s against {before_fresh:.3f} s)")


if __name__ == "__main__":
    main()
