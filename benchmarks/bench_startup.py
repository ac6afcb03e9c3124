"""Benchmark: CPU time of `fixturegen --version` / `--help` against `python -c "import numpy"` (not a test).

    .venv/bin/python benchmarks/bench_startup.py [--repeat 15]

Each command runs in a fresh interpreter (this venv's python and its `fixturegen` script), interleaved so that load on the shared
machine hits all alike; CPU time (user + system) of each child from os.wait4, medians over `--repeat`.
Targets (issue 15): --version and --help <= 1.5x the numpy import; verify of a shipped station <= 0.5 s
beyond start-up, shown both beyond `--version` and beyond importing what verify needs (IMPORTS).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

#: What `verify` must import whatever it does: its start-up.
IMPORTS = "python -c 'import numpy, sympy, mpmath, ruamel.yaml, jsonschema'"
STATIONS = Path(__file__).resolve().parents[1] / "fixtures" / "stations"
SCRIPT = str(Path(sys.executable).with_name("fixturegen"))  # the console script `make setup` installs
COMMANDS = {
    "python -c 'import numpy' (baseline)": [sys.executable, "-c", "import numpy"],
    "python -c 'pass'": [sys.executable, "-c", "pass"],
    IMPORTS: [sys.executable, "-c", "import numpy, sympy, mpmath, ruamel.yaml, jsonschema"],
    "fixturegen --version": [SCRIPT, "--version"],
    "fixturegen --help": [SCRIPT, "--help"],
    "fixturegen verify stations/flat.yaml": [SCRIPT, "verify", str(STATIONS / "flat.yaml")],
    "fixturegen verify stations/special45.yaml": [SCRIPT, "verify", str(STATIONS / "special45.yaml")],
}


def child_cpu_seconds(command: list[str]) -> float:
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(process.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{command} failed")
    return usage.ru_utime + usage.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    args = parser.parse_args()
    times = {name: [] for name in COMMANDS}
    for _ in range(args.repeat):
        for name, command in COMMANDS.items():
            times[name].append(child_cpu_seconds(command))
    baseline = statistics.median(next(iter(times.values())))
    version = statistics.median(times["fixturegen --version"])
    imports = statistics.median(times[IMPORTS])
    print(f"CPU time per run, median of {args.repeat}:")
    for name, values in times.items():
        median = statistics.median(values)
        beyond = (f"  {median - version:6.3f} s beyond --version, {median - imports:6.3f} s beyond the imports"
                  if "verify" in name else "")
        print(f"  {name:62s} {median * 1e3:7.1f} ms  {median / baseline:5.2f}x the numpy import{beyond}")


if __name__ == "__main__":
    main()
