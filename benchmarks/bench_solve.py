"""Benchmark: the estimator's solve, and the paper's calibration of one recording (not a test).

    .venv/bin/python benchmarks/bench_solve.py [--repeat 9]

The recording: the paper's Table 1 case, standard_flat (22 tests, 278,400 samples) simulated from
paper_flat_azimuth (seed 1). The baselines are the code of commit BEFORE, read with `git show` and run in
this process on the same inputs:

  - `estimator.solve` for Table 1's five error models on one set of per-test statistics: BEFORE walked
    the tests one by one in Python (normal equations, per-test noise levels, residuals, the scatter
    test); now the per-test sums are stacked (tests along one axis) and each step is one array operation;
  - `evaluation.calibrate_models` of one recording with the compensated and uncompensated references:
    BEFORE evaluated the references of both sets; now, where the two differ by a constant turn of the
    sensor frame (the fixture's deviations), the second set is the first turned inside the accumulation.

CPU time (time.process_time), medians over `--repeat` runs, one BLAS thread as the CLI sets. Also checked:
the coefficients and sigmas agree with BEFORE's to 1e-9 of a sigma.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as cli.main does, before numpy is imported

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fixturegen.calibration.estimator import TRIADS, accumulate, solve  # noqa: E402
from fixturegen.calibration.segments import reference_models, segments  # noqa: E402
from fixturegen.calibration.simulate import load_truth, simulate  # noqa: E402
from fixturegen.model.plan import load_plan  # noqa: E402
from fixturegen.paper.evaluation import calibrate_models  # noqa: E402
from fixturegen.paper.run import READINGS, TABLE1_MODELS, TABLE1_PLANS  # noqa: E402
from timing import cpu_median, module_at  # noqa: E402

BEFORE = "7c21eee"  # the last commit with the test-by-test solve and both reference sets evaluated


def largest_difference(results, baseline) -> float:
    """The largest coefficient difference in units of its sigma, and sigma's relative difference."""
    worst = 0.0
    for now, before in zip(results, baseline):
        for triad in TRIADS:
            a, b = now.solutions[triad], before.solutions[triad]
            worst = max(worst, float(np.max(np.abs(a.values - b.values) / b.sigma)),
                        float(np.max(np.abs(a.sigma / b.sigma - 1.0))))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9)
    args = parser.parse_args()
    old_solve = module_at(BEFORE, "fixturegen/calibration/estimator.py").solve
    plan = load_plan(TABLE1_PLANS["standard_flat"])
    recording = simulate(plan, load_truth(READINGS["fixture_alpha"]["truth"]), 1, progress=False)
    compensated, uncompensated = reference_models(plan, "measured"), reference_models(plan, "zero")
    statistics = [accumulate(s) for s in segments(plan, recording, compensated)]
    models = list(TABLE1_MODELS.values())

    t_old, old = cpu_median(lambda: [old_solve(statistics, m) for m in models], args.repeat)
    t_new, new = cpu_median(lambda: [solve(statistics, m) for m in models], args.repeat)

    def calibrate_before():
        sets = [[accumulate(s) for s in segments(plan, recording, references)]
                for references in (compensated, uncompensated)]
        return {name: [old_solve(sets[0], m), old_solve(sets[1], m)] for name, m in TABLE1_MODELS.items()}

    t_cal_old, cal_old = cpu_median(calibrate_before, args.repeat)
    t_cal_new, cal_new = cpu_median(lambda: calibrate_models(plan, recording, TABLE1_MODELS, compensated,
                                                             uncompensated), args.repeat)
    pairs_new = [r for p in cal_new.values() for r in (p.compensated, p.uncompensated)]
    pairs_old = [r for p in cal_old.values() for r in p]
    print(f"standard_flat, {recording.time.shape[0]} samples, {len(statistics)} tests; CPU medians of {args.repeat}")
    print(f"{'':52s} {'before s':>9s} {'now s':>9s} {'ratio':>7s}")
    print(f"{'solve, 5 error models':52s} {t_old:9.4f} {t_new:9.4f} {t_old / t_new:6.2f}x")
    print(f"{'calibrate_models (both reference sets, 5 models)':52s} {t_cal_old:9.4f} {t_cal_new:9.4f} "
          f"{t_cal_old / t_cal_new:6.2f}x")
    print(f"largest difference to BEFORE (coefficients in sigmas, sigmas relative): solve "
          f"{largest_difference(new, old):.1e}, calibrate_models {largest_difference(pairs_new, pairs_old):.1e}")


if __name__ == "__main__":
    main()
