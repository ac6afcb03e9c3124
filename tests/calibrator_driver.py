"""Build and run a generated C calibrator from Python (tests and benchmarks/bench_calibrate.py).

A small driver translation unit loops over a whole recording in C, calling the generated
`<plan>_calibrator_add_sample` (or `_add_sample_commanded`) once per sample and then `_solve`; ctypes
calls the driver once, so the timing is the generated code's, not ctypes' per call.
"""

from __future__ import annotations

import ctypes
import subprocess
from pathlib import Path

import numpy as np

STRICT_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wconversion", "-Wshadow",
                "-Wdouble-promotion", "-Wfloat-conversion"]

#: One driver function per precision: `{suffix}` "" for the double calibrator, "_f" for the float variant
#: (float samples and angles, float sums, the solve in double), `{real}` the sample type.
DRIVER_FUNCTION = r"""
/* One call over n samples: test_index (n), tilt/index (n, or NULL for commanded angles), acc/gyr (n x 3).
   Returns solve's status, or add_sample's first error; theta/sigma/density copied out. */
int driver_run{suffix}(long n, const int *test_index, const {real} *tilt, const {real} *index, const {real} *acc,
               const {real} *gyr, unsigned int options, double sample_period, unsigned int model,
               double theta[42], double sigma[42], double density[6])
{{
    static {plan}_calibrator_state{suffix} state; /* static: the float state of a long plan is large for a stack */
    {plan}_calibrator_solution solution;
    long s;
    int status, k;
    {plan}_calibrator_init{suffix}(&state, options);
    if (sample_period > 0.0) {{
        {plan}_calibrator_set_sample_period{suffix}(&state, sample_period);
    }}
    for (s = 0; s < n; ++s) {{
        status = (tilt != NULL)
            ? {plan}_calibrator_add_sample{suffix}(&state, test_index[s], tilt[s], index[s], acc + 3 * s, gyr + 3 * s)
            : {plan}_calibrator_add_sample_commanded{suffix}(&state, test_index[s], acc + 3 * s, gyr + 3 * s);
        if (status < 0) {{
            return status;
        }}
    }}
    status = {plan}_calibrator_solve{suffix}(&state, model, &solution);
    for (k = 0; k < 42; ++k) {{
        theta[k] = (&solution.theta[0][0][0])[k];
        sigma[k] = (&solution.sigma[0][0][0])[k];
    }}
    for (k = 0; k < 6; ++k) {{
        density[k] = (&solution.noise_density[0][0])[k];
    }}
    return status;
}}
"""


def driver_source(plan: str) -> str:
    """The driver translation unit of a plan's calibrator: driver_run (double) and driver_run_f (float)."""
    return (f'#include "{plan}_calibrator.h"\n#include <stddef.h>\n'
            + DRIVER_FUNCTION.format(plan=plan, suffix="", real="double")
            + DRIVER_FUNCTION.format(plan=plan, suffix="_f", real="float"))

#: Model bits of the generated solve (the header's <PLAN>_CALIBRATOR_* macros).
ACCELEROMETER_K_LOWER, ACCELEROMETER_K2, GYROSCOPE_K_LOWER, GYROSCOPE_G = 1, 2, 4, 8
NO_COMPENSATION, INCREMENTS = 1, 2


def model_bits(model) -> int:
    """The solve bits of a fixturegen.calibration.estimator.CalibrationModel."""
    return ((ACCELEROMETER_K_LOWER if model.accelerometer_K == "lower" else 0)
            | (ACCELEROMETER_K2 if model.accelerometer_K2 else 0)
            | (GYROSCOPE_K_LOWER if model.gyroscope_K == "lower" else 0)
            | (GYROSCOPE_G if model.gyroscope_G == "full" else 0))


def build(station_dir: Path, plan: str, build_dir: Path, flags=("-O2",)) -> ctypes.CDLL:
    """Compile the station's C, the plan's calibrator and the driver (strict flags) into a library."""
    station = station_dir.name
    folder = station_dir / "calibrator" / plan
    driver = build_dir / f"{plan}_driver.c"
    driver.write_text(driver_source(plan))
    library = build_dir / f"lib{plan}_calibrator.so"
    subprocess.run(["gcc", *STRICT_FLAGS, *flags, "-shared", "-fPIC", f"-I{folder}", f"-I{station_dir / 'c'}",
                    str(driver), str(folder / f"{plan}_calibrator.c"), str(station_dir / "c" / f"{station}.c"),
                    "-o", str(library), "-lm"], check=True, capture_output=True, text=True)
    lib = ctypes.CDLL(str(library))
    double_p = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
    int_p = np.ctypeslib.ndpointer(dtype=np.int32, flags="C_CONTIGUOUS")
    lib.driver_run.argtypes = [ctypes.c_long, int_p, ctypes.c_void_p, ctypes.c_void_p, double_p, double_p,
                               ctypes.c_uint, ctypes.c_double, ctypes.c_uint, double_p, double_p, double_p]
    lib.driver_run.restype = ctypes.c_int
    float_p = np.ctypeslib.ndpointer(dtype=np.float32, flags="C_CONTIGUOUS")
    lib.driver_run_f.argtypes = [ctypes.c_long, int_p, ctypes.c_void_p, ctypes.c_void_p, float_p, float_p,
                                 ctypes.c_uint, ctypes.c_double, ctypes.c_uint, double_p, double_p, double_p]
    lib.driver_run_f.restype = ctypes.c_int
    return lib


def run(lib, test_index, acc, gyr, tilt=None, index=None, options=0, sample_period=0.0, model=0, precision="double"):
    """Returns (status, theta (2, 3, 7), sigma (2, 3, 7), density (2, 3)); precision "float": the float
    variant, given the samples and angles rounded to float."""
    dtype, function = (np.float64, lib.driver_run) if precision == "double" else (np.float32, lib.driver_run_f)
    test_index = np.ascontiguousarray(test_index, dtype=np.int32)
    acc, gyr = np.ascontiguousarray(acc, dtype=dtype), np.ascontiguousarray(gyr, dtype=dtype)
    angles = [None, None]
    if tilt is not None:
        angles = [np.ascontiguousarray(tilt, dtype=dtype), np.ascontiguousarray(index, dtype=dtype)]
    theta, sigma, density = np.zeros(42), np.zeros(42), np.zeros(6)
    status = function(test_index.shape[0], test_index,
                            None if angles[0] is None else angles[0].ctypes.data,
                            None if angles[1] is None else angles[1].ctypes.data,
                            acc, gyr, options, sample_period, model, theta, sigma, density)
    return status, theta.reshape(2, 3, 7), sigma.reshape(2, 3, 7), density.reshape(2, 3)
