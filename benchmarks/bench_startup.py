"""Benchmark: CPU time of `fixturegen --version` / `--help` against `python -c "import numpy"` (not a test).

    .venv/bin/python benchmarks/bench_startup.py [--repeat 15]

Each command runs in a fresh interpreter (this venv's python and its `fixturegen` script), interleaved so that load on the shared
machine hits all alike; CPU time (user + system) of each child from os.wait4, medians over `--repeat`.
Target (issue 15): --version and --help <= 1.5x the numpy import. verify: benchmarks/bench_verify.py.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

from timing import child_cpu_seconds

SCRIPT = str(Path(sys.executable).with_name("fixturegen"))  # the console script `make setup` installs
COMMANDS = {
    "python -c 'import numpy' (baseline)": [sys.executable, "-c", "import numpy"],
    "python -c 'pass'": [sys.executable, "-c", "pass"],
    "fixturegen --version": [SCRIPT, "--version"],
    "fixturegen --help": [SCRIPT, "--help"],
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    args = parser.parse_args()
    times = {name: [] for name in COMMANDS}
    for _ in range(args.repeat):
        for name, command in COMMANDS.items():
            times[name].append(child_cpu_seconds(command))
    baseline = statistics.median(next(iter(times.values())))
    print(f"CPU time per run, median of {args.repeat}:")
    for name, values in times.items():
        median = statistics.median(values)
        print(f"  {name:40s} {median * 1e3:7.1f} ms  {median / baseline:5.2f}x the numpy import")


if __name__ == "__main__":
    main()
