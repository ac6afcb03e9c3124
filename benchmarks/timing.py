"""Timing shared by the benchmark scripts: medians over repeated runs, wall and CPU time (the machines
are shared and noisy, so the scripts quote medians and CPU time, docs/speed.md)."""

import importlib.util
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(function, repeat: int) -> tuple[float, float]:
    """(median wall, median CPU) seconds of `repeat` runs of `function()`."""
    walls, cpus = [], []
    for _ in range(repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        function()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return statistics.median(walls), statistics.median(cpus)


def cpu_median(function, repeat: int):
    """(median CPU seconds, the last run's value) of `repeat` runs of `function()`."""
    times, value = [], None
    for _ in range(repeat):
        start = time.process_time()
        value = function()
        times.append(time.process_time() - start)
    return statistics.median(times), value


def child_cpu_seconds(command: list[str], core: int | None = None, env: dict | None = None) -> float:
    """CPU time (user + system, os.wait4) of one child process run to completion, on one `core` if given
    (so that a process's own threads cannot spread its work and load on other cores counts the same)."""
    pin = (lambda: os.sched_setaffinity(0, {core})) if core is not None else None
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=pin, env=env)
    _, status, usage = os.wait4(process.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{command} failed")
    return usage.ru_utime + usage.ru_stime


def module_at(commit: str, path: str):
    """The module `path` (e.g. fixturegen/calibration/simulate.py) as it was at git `commit`, loaded beside
    today's under the name `<module>_before` in the same package (its relative imports resolve to today's
    package): a benchmark's baseline, run in the same process."""
    source = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:{path}"],
                            capture_output=True, text=True, check=True).stdout
    dotted = path.removesuffix(".py").replace("/", ".")
    spec = importlib.util.spec_from_loader(f"{dotted}_before", loader=None)
    module = importlib.util.module_from_spec(spec)
    module.__package__ = dotted.rpartition(".")[0]
    sys.modules[spec.name] = module  # dataclasses look their module up
    exec(compile(source, f"{commit}:{path}", "exec"), module.__dict__)
    return module
