"""Benchmark: the full `fixturegen paper` run as a process, now and at an earlier commit (not a test).

    .venv/bin/python benchmarks/bench_paper.py [--repeat 3] [--before 7c21eee] [--quick]

Issue 15's target: the full paper run <= 12 s CPU. Each run is a child process (`python -m fixturegen.cli
paper --out DIR`), its CPU time user + system from os.wait4, pinned to one core so that its BLAS and
numba threads cannot spread it. The baseline is the tree of commit `--before`, extracted with `git
archive` and run from its own folder with the same interpreter and libraries. Both trees run once
untimed first (numba compiles its kernels into each tree's own cache then; later runs load them), then
alternately `--repeat` times; medians are printed, with the first untimed run's CPU (a fresh install
pays it once).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from timing import ROOT, child_cpu_seconds


def paper_command(out: Path, quick: bool) -> list[str]:
    return [sys.executable, "-m", "fixturegen.cli", "paper", "--out", str(out)] + (["--quick"] if quick else [])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--before", default="7c21eee", help="the baseline commit")
    parser.add_argument("--quick", action="store_true", help="fixturegen paper --quick instead of the full run")
    parser.add_argument("--cpu", type=int, default=None, help="core to pin to (default: the last allowed one)")
    args = parser.parse_args()
    core = args.cpu if args.cpu is not None else max(os.sched_getaffinity(0))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        before = tmp / "before"
        before.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.before], capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(before)], input=archive, check=True)
        trees = {"now": ROOT, f"before ({args.before})": before}
        # Each tree imports its own package: run from its folder (the working directory comes first on
        # sys.path for `python -m`), with its folder as PYTHONPATH, and its own result cache.
        environment = {name: {**os.environ, "PYTHONPATH": str(tree), "FIXTUREGEN_CACHE_DIR": str(tmp / f"cache{k}"),
                              "OPENBLAS_NUM_THREADS": "1"} for k, (name, tree) in enumerate(trees.items())}
        environment = {name: {k: v for k, v in env.items() if k != "PYTHONDONTWRITEBYTECODE"}
                       for name, env in environment.items()}

        def run(name: str) -> float:
            cwd = os.getcwd()
            os.chdir(trees[name])
            try:
                return child_cpu_seconds(paper_command(tmp / "out", args.quick), core, environment[name])
            finally:
                os.chdir(cwd)

        first = {name: run(name) for name in trees}
        times = {name: [] for name in trees}
        for _ in range(args.repeat):
            for name in trees:
                times[name].append(run(name))
    load = os.getloadavg()[0]
    print(f"fixturegen paper{' --quick' if args.quick else ''} as a process, CPU s (user + system), pinned to cpu "
          f"{core}; load average {load:.2f}")
    print(f"{'':24s} {'median':>8s}  {'runs':24s} {'first run':>9s}")
    for name, values in times.items():
        runs = ", ".join(f"{v:.1f}" for v in values)
        print(f"{name:24s} {statistics.median(values):8.2f}  {runs:24s} {first[name]:9.2f}")
    now, old = (statistics.median(v) for v in times.values())
    print(f"now / before: {now / old:.2f}x the CPU ({old / now:.2f}x faster); target: full run <= 12 s: "
          f"{'met' if now <= 12.0 else 'not met'}" if not args.quick else f"now / before: {now / old:.2f}x")


if __name__ == "__main__":
    main()
