"""Benchmark: `simulate` of a plan against the simulate before it (not a test).

    .venv/bin/python benchmarks/bench_simulate.py [--plan standard_flat] [--truth paper_flat_azimuth] [--repeat 9]
    .venv/bin/python benchmarks/bench_simulate.py --table1 [--repeat 3]

The baseline is fixturegen/calibration/simulate.py of commit BEFORE (per test: the references and error
model on every sample, static tests too, a random draw per noise term, Gauss-Markov powers recomputed,
the columns concatenated at the end), read with `git show` and run in this process. Default: the paper's
Table 1 case, standard_flat (22 tests, 278,400 samples at 200 Hz) with paper_flat_azimuth (increments,
quantised, Gauss-Markov bias, encoders). CPU time (time.process_time), medians over `--repeat` seeds, one
BLAS thread as the CLI sets. Timed:

  - `simulate(plan, truth, seed)` before and now;
  - `Simulator(plan, truth).simulate(seed)` per seed, the noise-free outputs computed once beforehand
    (what Table 1's 8 seeds of one plan and truth need), and that set-up on its own;
  - the floor of any simulator that keeps the random stream: drawing its standard normals, nothing else.

Also checked: both give the same recording, bit for bit, for every seed timed.

`--table1`: the simulations of the paper's Table 1 as `paper` runs them (both readings' truths, both plans,
its 8 seeds each: 32 recordings), the simulate of BEFORE per recording against a Simulator per (truth,
plan), alternately, CPU medians over `--repeat`.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as cli.main does, before numpy is imported

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fixturegen.calibration.simulate import Simulator, load_truth, simulate  # noqa: E402
from fixturegen.model.plan import load_plan  # noqa: E402
from timing import cpu_median, module_at  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BEFORE = "7c21eee"  # the last commit with the per-sample simulator
FIELDS = ("time", "test_id", "acc", "gyr", "tilt", "index", "dv", "dth")


def simulate_before():
    """`simulate` of commit BEFORE, loaded from git as a module of its own inside fixturegen.calibration."""
    return module_at(BEFORE, "fixturegen/calibration/simulate.py").simulate


def same_bits(a, b) -> bool:
    return all((getattr(a, f) is None) == (getattr(b, f) is None)
               and (getattr(a, f) is None or getattr(a, f).tobytes() == getattr(b, f).tobytes()) for f in FIELDS) \
        and a.first_time == b.first_time


def table1(old, repeat: int) -> None:
    from fixturegen.paper.run import READINGS, TABLE1_PLANS, TABLE1_SEEDS

    seeds = [1] + [1 + 30 + k for k in range(TABLE1_SEEDS[False] - 1)]  # paper's default --seed 1
    cases = [(load_plan(path), load_truth(spec["truth"])) for spec in READINGS.values() for path in TABLE1_PLANS.values()]

    def before():
        for plan, truth in cases:
            for seed in seeds:
                old(plan, truth, seed, progress=False)

    def now():
        for plan, truth in cases:
            simulator = Simulator(plan, truth)
            for seed in seeds:
                simulator.simulate(seed)

    now()  # generated modules compiled and cached
    times = {"before": [], "now": []}
    for _ in range(repeat):
        times["before"].append(cpu_median(before, 1)[0])
        times["now"].append(cpu_median(now, 1)[0])
    b, n = (sorted(v)[len(v) // 2] for v in (times["before"], times["now"]))
    print(f"Table 1's {len(cases) * len(seeds)} simulations, CPU time, medians of {repeat} (alternating):")
    print(f"  simulate of {BEFORE}, per recording     {b:7.3f} s")
    print(f"  a Simulator per truth and plan           {n:7.3f} s  {b / n:4.2f}x faster, {b - n:.2f} s less")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plan", default="standard_flat", help="a plan of fixtures/plans")
    parser.add_argument("--truth", default="paper_flat_azimuth", help="a truth file of fixtures/truth")
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--table1", action="store_true", help="time the paper's Table 1 simulations instead")
    args = parser.parse_args()
    if args.table1:
        return table1(simulate_before(), args.repeat)
    plan = load_plan(ROOT / "fixtures" / "plans" / f"{args.plan}.yaml")
    truth = load_truth(ROOT / "fixtures" / "truth" / f"{args.truth}.yaml")
    old = simulate_before()
    simulate(plan, truth, 0, progress=False)  # generated module compiled and cached, imports done

    seeds = iter(range(10 ** 6))
    before, _ = cpu_median(lambda: old(plan, truth, next(seeds), progress=False), args.repeat)
    seeds = iter(range(10 ** 6))
    now, _ = cpu_median(lambda: simulate(plan, truth, next(seeds), progress=False), args.repeat)
    setup, simulator = cpu_median(lambda: Simulator(plan, truth), args.repeat)
    seeds = iter(range(10 ** 6))
    per_seed, _ = cpu_median(lambda: simulator.simulate(next(seeds)), args.repeat)
    count = sum(simulator._normals_per_test(k, len(t.relative)) for k, t in enumerate(simulator.tests)) + 6
    rng = np.random.default_rng(0)
    floor, _ = cpu_median(lambda: rng.standard_normal(count), args.repeat)

    different = [s for s in range(args.repeat) if not same_bits(old(plan, truth, s, progress=False),
                                                                simulator.simulate(s))]
    n = simulator.n
    print(f"{args.plan} with {args.truth}: {len(plan.tests)} tests, {n} samples, {count} standard normals; "
          f"CPU time, medians of {args.repeat}:")
    print(f"  simulate of {BEFORE}                     {before:7.3f} s  ({before / n * 1e9:5.0f} ns/sample)")
    print(f"  simulate now                             {now:7.3f} s  ({now / n * 1e9:5.0f} ns/sample)  "
          f"{before / now:4.2f}x faster")
    print(f"  Simulator.simulate, per seed             {per_seed:7.3f} s  ({per_seed / n * 1e9:5.0f} ns/sample)  "
          f"{before / per_seed:4.2f}x faster")
    print(f"  Simulator(plan, truth), once             {setup:7.3f} s")
    print(f"  8 seeds (Table 1): before {8 * before:.3f} s, now {setup + 8 * per_seed:.3f} s: "
          f"{8 * before / (setup + 8 * per_seed):4.2f}x")
    print(f"  the floor: drawing the normals           {floor:7.3f} s  ({floor / per_seed:.0%} of a seed now)")
    print("  recordings the same bit for bit: " + ("yes, every seed" if not different else f"NO, seeds {different}"))
    if different:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
