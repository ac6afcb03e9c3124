"""Timing shared by the benchmark scripts: medians over repeated runs, wall and CPU time (the machines
are shared and noisy, so the scripts quote medians and CPU time, docs/speed.md)."""

import statistics
import time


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
