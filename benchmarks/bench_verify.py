"""Benchmark: CPU time of `fixturegen verify` of each shipped station beyond `fixturegen --version` (not a test).

    .venv/bin/python benchmarks/bench_verify.py [--repeat 7] [--core N] [--before SRC]

Each command runs in a fresh process of this venv, pinned to one core, interleaved so that load on the
shared machine hits all alike; CPU time (user + system) of each child from os.wait4, medians over
`--repeat`. Target (issue 15): verify of a shipped station <= 0.5 s CPU beyond start-up, i.e. beyond
`fixturegen --version`. Shown also beyond IMPORTS, what verify must import whatever it does, and where
one verify's time goes: each stage timed with time.process_time inside a process of its own (as the
console script runs: cli.main.run), the interpreter's start and exit from os.wait4. `--before SRC` adds
`python -m fixturegen.cli verify` of another source tree in the same run, e.g. the commit before the
change: `git archive db0f992 | tar -x -C /tmp/before`, then `--before /tmp/before`.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from timing import child_cpu_seconds

ROOT = Path(__file__).resolve().parents[1]
STATIONS = sorted((ROOT / "fixtures" / "stations").glob("*.yaml"))
SCRIPT = str(Path(sys.executable).with_name("fixturegen"))  # the console script `make setup` installs
TARGET = 0.5
#: What `verify` must import whatever it does.
IMPORTS = "import numpy, sympy, mpmath, ruamel.yaml, jsonschema"

#: verify of one station in stages, as cli.main.cmd_verify and cli.main.run do it (the collector paused
#: while importing, then frozen); prints process_time marks.
STAGES = """
import time; marks = {"start": time.process_time()}
import gc, io, json, sys
gc.disable()
import numpy, sympy, mpmath, ruamel.yaml, jsonschema; marks["imports"] = time.process_time()
from fixturegen.model.documents import load
from fixturegen.derivation.derive import derive
from fixturegen.derivation.verify import verify
gc.freeze(); gc.enable(); marks["fixturegen modules"] = time.process_time()
document = load(sys.argv[1]); marks["load (YAML, schema)"] = time.process_time()
derivation = derive(document); marks["derive"] = time.process_time()
report = verify(derivation); marks["verify()"] = time.process_time()
text = report.text(); marks["report"] = time.process_time()
assert report.holds, text
sys.stderr.write(json.dumps(marks))
gc.freeze()
"""


def stages(station: Path, core: int) -> dict[str, float]:
    """CPU seconds of each stage of one verify in a fresh process; 'start' and 'exit' are the interpreter's."""
    process = subprocess.Popen([sys.executable, "-c", STAGES, str(station)], stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, preexec_fn=lambda: os.sched_setaffinity(0, {core}))
    err = process.stderr.read()
    _, status, usage = os.wait4(process.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"the staged verify of {station} failed: {err.decode()}")
    marks = json.loads(err)
    names = list(marks)
    out = {"interpreter start": marks["start"]}
    out.update({name: marks[name] - marks[before] for before, name in zip(names, names[1:])})
    out["interpreter exit"] = usage.ru_utime + usage.ru_stime - marks[names[-1]]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--core", type=int, default=max(os.sched_getaffinity(0)), help="CPU to pin children to")
    parser.add_argument("--before", type=Path, help="another source tree whose verify to time alike")
    args = parser.parse_args()
    commands = {"fixturegen --version": [SCRIPT, "--version"], f"python -c '{IMPORTS}'": [sys.executable, "-c", IMPORTS]}
    commands.update({f"fixturegen verify {s.relative_to(ROOT)}": [SCRIPT, "verify", str(s)] for s in STATIONS})
    environments = dict.fromkeys(commands)
    if args.before:
        for station in STATIONS:
            name = f"before: python -m fixturegen.cli verify {station.relative_to(ROOT)}"
            # -P: not the current folder first on sys.path (it may be this tree), PYTHONPATH instead
            commands[name] = [sys.executable, "-P", "-m", "fixturegen.cli", "verify", str(station)]
            environments[name] = dict(os.environ, PYTHONPATH=str(args.before.resolve()))
    times = {name: [] for name in commands}
    parts = {s: [] for s in STATIONS}
    for _ in range(args.repeat):
        for name, command in commands.items():
            times[name].append(child_cpu_seconds(command, args.core, environments[name]))
        for station in STATIONS:
            parts[station].append(stages(station, args.core))
    median = {name: statistics.median(values) for name, values in times.items()}
    version, imports = median["fixturegen --version"], median[f"python -c '{IMPORTS}'"]
    print(f"CPU time per process, median of {args.repeat}, pinned to core {args.core} "
          f"(load average {os.getloadavg()[0]:.1f}):")
    for name, value in median.items():
        beyond = (f"  {value - version:6.3f} s beyond --version ({'met' if value - version <= TARGET else 'NOT met'}: "
                  f"target {TARGET} s), {value - imports:6.3f} s beyond the imports" if "verify" in name else "")
        print(f"  {name:72s} {value:6.3f} s{beyond}")
    print("\nOne verify in stages (process_time in a process of its own; medians, s):")
    names = list(parts[STATIONS[0]][0])
    print(f"  {'station':24s}" + "".join(f"{n[:14]:>15s}" for n in names))
    for station, runs in parts.items():
        print(f"  {station.name:24s}" + "".join(f"{statistics.median(r[n] for r in runs):15.3f}" for n in names))


if __name__ == "__main__":
    main()
