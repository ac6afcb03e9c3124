"""Measured rounding error of the float `reference_f` per station and libm, against the bound that grows
with the chain (fixturegen/codegen/accuracy.py). Not a test (tests/test_codegen_c.py checks the bound).

    PYTHONPATH=. python benchmarks/float_accuracy.py [--points 20000]

glibc: the host build through ctypes; newlib: the Cortex-M4F build (newlib-nano's libm) under qemu-arm.
Inputs: tests/codegen_reference.random_inputs rounded to float; exact values: the independent numpy
evaluation at the same (float-rounded) inputs.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import cortex_m4  # noqa: E402
from codegen_reference import Reference, random_inputs  # noqa: E402
from fixturegen.codegen import render_station, write_station  # noqa: E402
from fixturegen.codegen.accuracy import UNIT_ROUNDOFF, reference_float_bound  # noqa: E402
from fixturegen.codegen.spec import station_functions  # noqa: E402
from fixturegen.derivation.derive import derive_station  # noqa: E402
from fixturegen.model.documents import load_station  # noqa: E402
from test_codegen_c import CFunctions  # noqa: E402

STATIONS = ("flat", "special45")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=20000)
    args = parser.parse_args()
    print(f"{args.points} random float inputs per station; errors per component, f_B in units of u g (u = 2^-24)")
    print("| station | rotation steps | libm | max f_B error / (u g) | max f_B error at g (m/s^2) | bound / (u g) | "
          "max w_B error (rad/s) | bound (rad/s) |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        for name in STATIONS:
            sd = derive_station(load_station(ROOT / "fixtures" / "stations" / f"{name}.yaml"))
            write_station(out, name, render_station(sd))
            library = out / f"lib{name}.so"
            subprocess.run(["gcc", "-O2", "-std=c99", "-fPIC", "-shared", str(out / name / "c" / f"{name}.c"), "-o",
                            str(library), "-lm"], check=True)
            point = random_inputs(sd, args.points, seed=3).astype(np.float32).astype(np.float64)
            want_f, want_w = Reference(sd).reference(point)
            results = {"glibc": CFunctions(library, station_functions(sd), "float")("reference", name, point)}
            if cortex_m4.have_toolchain() and cortex_m4.have_qemu():
                results["newlib"] = cortex_m4.reference_f_with_newlib(out / name / "c", name, point, out)
            bound = reference_float_bound(sd)
            for libm, (f, w) in results.items():
                f_error = np.abs(f - want_f)
                worst = np.unravel_index(np.argmax(f_error / point[:, 4:5]), f_error.shape)
                per_g = f_error[worst] / point[worst[0], 4]
                print(f"| {name} | {bound.steps} | {libm} | {per_g / UNIT_ROUNDOFF:.1f} | {f_error.max():.3g} | "
                      f"{bound.f_per_g / UNIT_ROUNDOFF:.1f} | {np.abs(w - want_w).max():.3g} | {bound.w:.3g} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
