"""The generated float calibrator (float per-sample work, compensated sums, solve in double): agreement
with `fixturegen calibrate` on the shipped plans at about 10^6 samples, and its cost on a Cortex-M4F.
Not a test (tests/test_generated_calibrator.py checks 0.05 sigma on a small plan, and the M4F budget).

    PYTHONPATH=. python benchmarks/float_calibrator.py [--samples 1000000] [--truth fixtures/truth/industrial.yaml]

Per shipped plan with a calibrator: its sample rate raised so that the plan has >= --samples samples,
simulated from --truth (rate outputs, encoders with 1 arcsec noise; `--increments` for increment
outputs), calibrated by fixturegen (segments + calibrate, measured deviations) in double, and by the
generated C float variant (host gcc, ctypes, the recording rounded to float); reported: the largest
|float - fixturegen| / sigma over the estimated coefficients of each triad, per model. Then on the
Cortex-M4F (arm-none-eabi-gcc -O2, newlib-nano, qemu-arm; tests/cortex_m4.py): instructions per
static and per rate sample of the float and the double calibrator, and stack bytes.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import calibrator_driver as driver  # noqa: E402
import cortex_m4  # noqa: E402
from fixturegen.calibration.estimator import TRIADS, CalibrationModel, calibrate  # noqa: E402
from fixturegen.codegen import render_station, write_station  # noqa: E402
from fixturegen.calibration.segments import reference_models, segments  # noqa: E402
from fixturegen.calibration.simulate import load_truth, simulate  # noqa: E402
from fixturegen.derivation.derive import derive_mounting  # noqa: E402
from fixturegen.model.plan import load_plan  # noqa: E402

PLANS = ("standard_flat", "standard_special45", "paper_special45")
MODELS = {"full K": CalibrationModel(), "K2 + G": CalibrationModel(accelerometer_K2=True, gyroscope_G=True)}


def scaled_plan(name: str, samples: int, folder: Path):
    """The shipped plan with its sample rate raised to give at least `samples` samples."""
    path = ROOT / "fixtures" / "plans" / f"{name}.yaml"
    plan = load_plan(path)
    rate = math.ceil(plan.sample_rate_hz * samples / sum(plan.n_samples(t) for t in plan.tests))
    text = path.read_text().replace(f"sample_rate: {plan.sample_rate_hz:g} Hz", f"sample_rate: {rate} Hz")
    text = text.replace("station: ../stations/", f"station: {ROOT / 'fixtures' / 'stations'}/")
    scaled = folder / f"{name}.yaml"
    scaled.write_text(text)
    return load_plan(scaled)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--truth", type=Path, default=ROOT / "fixtures" / "truth" / "industrial.yaml")
    parser.add_argument("--increments", action="store_true", help="increment outputs (interval-mean references)")
    parser.add_argument("--no-m4", action="store_true", help="skip the Cortex-M4F counts")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        truth_text = args.truth.read_text()
        if args.increments:
            truth_text = truth_text.replace("output: rates", "output: increments")
        (tmp / "truth.yaml").write_text(truth_text)
        truth = load_truth(tmp / "truth.yaml")
        print(f"truth {args.truth.name}{' (increments)' if args.increments else ''}; |float - fixturegen| / sigma, "
              "largest over each triad's estimated coefficients")
        print("| plan | samples | model | accelerometer | gyroscope | noise density, largest relative difference |")
        print("|---|---|---|---|---|---|")
        for name in PLANS:
            plan = scaled_plan(name, args.samples, tmp)
            sd = derive_mounting(plan)
            write_station(tmp / "generated", sd.station.name, render_station(sd, [plan]))
            library = driver.build(tmp / "generated" / sd.station.name, name, tmp)
            rec = simulate(plan, truth, 5, progress=False)
            tests = segments(plan, rec, reference_models(plan, "measured"))
            test_index = np.array([plan.test_ids.index(t) for t in rec.test_id])
            options = driver.INCREMENTS if rec.from_increments else 0
            for label, model in MODELS.items():
                want = calibrate(tests, model, weighting="pooled")  # the generated calibrators' weights
                status, theta, _, density = driver.run(library, test_index, rec.acc, rec.gyr, rec.tilt, rec.index,
                                                       options, rec.dt, driver.model_bits(model), precision="float")
                assert status == 0, status
                worst, noise = [], 0.0
                for t, triad in enumerate(TRIADS):
                    solution = want.solutions[triad]
                    worst.append(max(abs(theta[t][i, j] - solution.theta[i, j]) / s
                                     for (i, j), s in zip(solution.entries, solution.sigma)))
                    noise = max(noise, float(np.max(np.abs(density[t] / solution.noise_density - 1))))
                print(f"| {name} | {len(rec.test_id)} | {label} | {worst[0]:.4f} | {worst[1]:.4f} | {noise:.1e} |")
        if args.no_m4 or not (cortex_m4.have_toolchain() and cortex_m4.have_qemu()):
            return 0
        print()
        print("Cortex-M4F (arm-none-eabi-gcc -O2, newlib-nano, qemu-arm): instructions per sample, stack bytes")
        print("| plan | float static | float rate | double static | double rate | stack add_sample_f | stack solve_f "
              "| stack add_sample | stack solve |")
        print("|---|---|---|---|---|---|---|---|---|")
        for name in PLANS:
            plan = load_plan(ROOT / "fixtures" / "plans" / f"{name}.yaml")
            build = tmp / f"m4-{name}"
            build.mkdir()
            costs = cortex_m4.calibrator_costs(ROOT / "generated" / plan.station.name, plan, build)
            n, s = costs["instructions"], costs["stack"]
            print(f"| {name} | {n['float static sample']:.0f} | {n['float rate sample']:.0f} | "
                  f"{n['double static sample']:.0f} | {n['double rate sample']:.0f} | {s['add_sample_f']} | "
                  f"{s['solve_f']} | {s['add_sample']} | {s['solve']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
