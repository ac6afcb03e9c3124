"""Benchmark of special45's `reference` (f_B, w_B from 7 inputs): the generated C against other
generators, compiled with the same flags and called the same way, in one run. Not a test.

    PYTHONPATH=. python benchmarks/bench_codegen.py [--calls 10000000] [--repeats 11] [--cpu N]

Each implementation sits in its own translation unit behind `void impl(const double in[7],
double out[6])` and is called through a volatile function-pointer table over the same 1024
precomputed random inputs (tilt, index, A uniform over a turn, lat over +-90 deg, g 9.78..9.84,
deviations within their declared +-1 deg). The ratios are to a fair hand-written kernel (constants
folded, rotations unrolled, one sincos per angle: what a competent engineer writes) and to the sin/cos
floor (the 6 sincos calls that any implementation needs, alone); the old naive hand-written kernel
(matrices in loops, 11 sincos) stays as a labelled row. All but the floor are checked against the
generated C (<= 1e-12) first; then a warm-up run each, then `--repeats` repeats, each running every implementation in a
new random order (fixed seed), pinned to one core; CPU ns/call (CLOCK_PROCESS_CPUTIME_ID) reported as
median, min and IQR, with the wall-clock median beside it.
Instructions per call come from callgrind (deterministic); runtime libm trig calls from the same
objects linked with --wrap=sin,cos,sincos; "trig call sites" are the static calls in the object.
The numpy part times the generated numpy `reference` and lambdify(cse=True) of the derivation's
f_B, w_B, interleaved the same way, on the same float64 arrays of 1e6 elements: every input an
array ("all inputs vary"; lambdify gets the two deviation columns as the same strided views the
generated function takes them from), and only tilt and index arrays with A, lat, g, deviations
scalars (how ReferenceModel calls it). Both materialise the same 6e6 doubles: the generated function
returns f_B, w_B as (n, 3) views of (3, n) buffers, lambdify a list of six (n,) arrays (a scalar
where an output does not depend on the arrays); neither result is copied further.
Needs: gcc, g++, valgrind, symforce (pip, `bench` extra), casadi.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import sympy as sp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fixturegen.codegen import render_station  # noqa: E402
from fixturegen.derivation.derive import derive_station  # noqa: E402
from fixturegen.model.documents import load_station  # noqa: E402
from fixturegen.model.symbols import AZIMUTH, G, INDEX, LAT, TILT  # noqa: E402

FLAGS = ["-O2"]
STATION = ROOT / "fixtures" / "stations" / "special45.yaml"

#: The fair baseline: what a competent engineer writes by hand from the files' chains. Constants folded
#: (Rx(-pi/4) Rx(-pi/4) = Rx(-pi/2) is a signed permutation, Rx(pi/4) Rx(alpha3) = Rx(alpha3 + pi/4)),
#: one sin/cos pair per angle (gcc fuses each into one sincos), and the two vectors (-g e3 and the
#: earth rate in N) rotated through the chain one unrolled elementary rotation at a time.
FAIR = r"""
#include <math.h>
static void rx(double c, double s, double v[3]) {
    const double y = c * v[1] + s * v[2];
    v[2] = c * v[2] - s * v[1];
    v[1] = y;
}
static void rz(double c, double s, double v[3]) {
    const double x = c * v[0] + s * v[1];
    v[1] = c * v[1] - s * v[0];
    v[0] = x;
}
void impl_fair(const double in[7], double out[6]) {
    const double sA = sin(in[2]), cA = cos(in[2]), st = sin(in[0]), ct = cos(in[0]);
    const double si = sin(in[1]), ci = cos(in[1]), s2 = sin(in[5]), c2 = cos(in[5]);
    const double q3 = in[6] + 0.78539816339744831, s3 = sin(q3), c3 = cos(q3);
    const double omega = 7.292115e-5;
    double f[3] = {0.0, 0.0, -in[4]}, w[3] = {omega * cos(in[3]), 0.0, -omega * sin(in[3])}, t;
    rz(cA, sA, f); rz(cA, sA, w);             /* turntable: azimuth A */
    rx(ct, st, f); rx(ct, st, w);             /* tilt */
    rz(ci, si, f); rz(ci, si, w);             /* fixture: index */
    t = f[1]; f[1] = -f[2]; f[2] = t;         /* setting and its undoing: Rx(-pi/2) */
    t = w[1]; w[1] = -w[2]; w[2] = t;
    rz(c2, -s2, f); rz(c2, -s2, w);           /* plate angle error alpha2 */
    rx(c3, s3, f); rx(c3, s3, w);             /* back to the setting, with alpha3 */
    out[0] = f[0]; out[1] = f[1]; out[2] = f[2]; out[3] = w[0]; out[4] = w[1]; out[5] = w[2];
}
"""

#: The sin/cos floor: only the one sin/cos pair per distinct angle that any implementation needs (A,
#: tilt, index, lat, alpha2, alpha3), summed so that none is optimised away; not a valid result.
FLOOR = r"""
#include <math.h>
void impl_floor(const double in[7], double out[6]) {
    double sum = 0.0;
    int k;
    for (k = 0; k < 7; ++k) {
        if (k != 4) {
            sum += sin(in[k]) * cos(in[k]);
        }
    }
    for (k = 0; k < 6; ++k) {
        out[k] = sum;
    }
}
"""

#: The old baseline, kept labelled: a naive hand-written kernel (sin/cos of the constant 45 deg at run
#: time, every rotation as a matrix through loops; 11 sincos).
HANDWRITTEN = r"""
#include <math.h>
/* Naive: every rotation of the files' chains as a matrix, multiplied in order. */
static void rot(char axis, double q, double r[3][3]) {
    const double c = cos(q), s = sin(q);
    int i, j;
    for (i = 0; i < 3; ++i) for (j = 0; j < 3; ++j) r[i][j] = (i == j) ? 1.0 : 0.0;
    if (axis == 'x') { r[1][1] = c; r[1][2] = s; r[2][1] = -s; r[2][2] = c; }
    if (axis == 'y') { r[0][0] = c; r[0][2] = -s; r[2][0] = s; r[2][2] = c; }
    if (axis == 'z') { r[0][0] = c; r[0][1] = s; r[1][0] = -s; r[1][1] = c; }
}
static void matmul(double a[3][3], double b[3][3], double out[3][3]) {
    double t[3][3];
    int i, j, k;
    for (i = 0; i < 3; ++i) for (j = 0; j < 3; ++j) {
        t[i][j] = 0.0;
        for (k = 0; k < 3; ++k) t[i][j] += a[i][k] * b[k][j];
    }
    for (i = 0; i < 3; ++i) for (j = 0; j < 3; ++j) out[i][j] = t[i][j];
}
void impl_handwritten(const double in[7], double out[6]) {
    const double pi4 = 0.78539816339744831;
    double c[3][3], r[3][3];
    int i;
    rot('z', in[2], c);                       /* turntable: azimuth A */
    rot('x', in[0], r); matmul(r, c, c);      /* tilt */
    rot('z', in[1], r); matmul(r, c, c);      /* fixture: index */
    rot('x', -pi4, r); matmul(r, c, c);       /* 45 deg setting */
    rot('x', -pi4, r); matmul(r, c, c);       /* correction: undo the setting */
    rot('z', -in[5], r); matmul(r, c, c);     /* plate angle error alpha2 */
    rot('x', pi4, r); matmul(r, c, c);        /* back to the setting */
    rot('x', in[6], r); matmul(r, c, c);      /* setting angle error alpha3 */
    for (i = 0; i < 3; ++i) {
        out[i] = -in[4] * c[i][2];
        out[3 + i] = 7.292115e-5 * (c[i][0] * cos(in[3]) - c[i][2] * sin(in[3]));
    }
}
"""

HARNESS = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
typedef void (*impl_fn)(const double *, double *);
%(declarations)s
/* volatile: the loop loads the pointer on every call, for every implementation alike */
static impl_fn volatile impls[] = {%(names)s};
#define N_IMPL (sizeof impls / sizeof impls[0])
#define N_IN 1024
static double inputs[N_IN][7];
static unsigned long state;
static double uniform(void) {  /* PCG-style LCG, fixed seed: the same inputs for everyone */
    state = state * 6364136223846793005UL + 1442695040888963407UL;
    return (double)(state >> 11) / 9007199254740992.0;
}
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
/* CPU time of this process: on a shared machine, time spent descheduled is not the code's */
static double cpu(void) { struct timespec t; clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
static double run(unsigned i, long calls) {
    double out[6], sink = 0.0;
    for (long c = 0; c < calls; ++c) { impls[i](inputs[c & (N_IN - 1)], out); sink += out[c & 3]; }
    return sink;
}
int main(int argc, char **argv) {
    const double lo[7] = {-M_PI, -M_PI, -M_PI, -M_PI / 2, 9.78, -M_PI / 180, -M_PI / 180};
    const double hi[7] = {M_PI, M_PI, M_PI, M_PI / 2, 9.84, M_PI / 180, M_PI / 180};
    double sink = 0.0;
    state = 12345u;
    for (int n = 0; n < N_IN; ++n) for (int k = 0; k < 7; ++k) inputs[n][k] = lo[k] + uniform() * (hi[k] - lo[k]);
    if (argc == 3 && !strcmp(argv[1], "count")) {  /* one implementation over every input once */
        sink = run((unsigned)atoi(argv[2]), N_IN);
        fprintf(stderr, "%%g\n", sink);
        return 0;
    }
    if (argc == 2 && !strcmp(argv[1], "agree")) {  /* largest difference of each to the first */
        for (unsigned i = 0; i < N_IMPL; ++i) {
            double worst = 0.0;
            for (int n = 0; n < N_IN; ++n) {
                double a[6], b[6];
                impls[0](inputs[n], a); impls[i](inputs[n], b);
                for (int k = 0; k < 6; ++k) {
                    const double d = fabs(a[k] - b[k]);
                    if (!(d <= worst)) worst = d;  /* NaN counts as a mismatch */
                }
            }
            printf("%%u %%.3e\n", i, worst);
        }
        return 0;
    }
    const long calls = atol(argv[1]);
    const int repeats = atoi(argv[2]);
    unsigned order[N_IMPL];
    for (unsigned i = 0; i < N_IMPL; ++i) order[i] = i;
    for (unsigned i = 0; i < N_IMPL; ++i) sink += run(i, calls);  /* warm-up: caches, predictors, clock */
    state = (unsigned long)atol(argv[3]);
    for (int r = 0; r < repeats; ++r) {
        for (unsigned i = N_IMPL - 1; i > 0; --i) {  /* Fisher-Yates: a new order every repeat */
            const unsigned j = (unsigned)(uniform() * (i + 1)), t = order[i];
            order[i] = order[j]; order[j] = t;
        }
        for (unsigned k = 0; k < N_IMPL; ++k) {
            const double t0 = now(), c0 = cpu();
            sink += run(order[k], calls);
            printf("%%d %%u %%.3f %%.3f\n", r, order[k], (now() - t0) / calls * 1e9, (cpu() - c0) / calls * 1e9);
        }
    }
    fprintf(stderr, "%%g\n", sink);
    return 0;
}
"""

#: Runtime libm trig calls per implementation call: the objects linked with --wrap=sin,cos,sincos.
TRIG_COUNTER = r"""
#include <stdio.h>
#include <stdlib.h>
typedef void (*impl_fn)(const double *, double *);
%(declarations)s
static impl_fn volatile impls[] = {%(names)s};
static long n_sin, n_cos, n_sincos;
double __real_sin(double); double __real_cos(double); void __real_sincos(double, double *, double *);
double __wrap_sin(double x) { ++n_sin; return __real_sin(x); }
double __wrap_cos(double x) { ++n_cos; return __real_cos(x); }
void __wrap_sincos(double x, double *s, double *c) { ++n_sincos; __real_sincos(x, s, c); }
int main(void) {
    const double in[7] = {0.3, -1.2, 2.5, 0.8, 9.81, 0.004, -0.007};
    double out[6];
    for (unsigned i = 0; i < sizeof impls / sizeof impls[0]; ++i) {
        n_sin = n_cos = n_sincos = 0;
        impls[i](in, out);
        printf("%%u %%ld %%ld %%ld\n", i, n_sincos, n_sin, n_cos);
    }
    return 0;
}
"""



FLOOR_NAME = "sin/cos floor (the 6 sincos alone)"


def compile_object(source: Path, compiler: str, extra=()) -> Path:
    obj = source.with_suffix(".o")
    subprocess.run([compiler, *FLAGS, *extra, "-c", str(source), "-o", str(obj)], check=True)
    return obj


def trig_calls(obj: Path, function: str | None = None) -> str:
    """libm trig call sites in an object file, or in one of its functions."""
    listing = subprocess.run(["objdump", "-dr", str(obj)], capture_output=True, text=True, check=True).stdout
    if function is not None:
        listing = re.search(rf"<{function}>:\n(.*?)(?:\n\n|\Z)", listing, re.S).group(1)
    calls = re.findall(r"R_X86_64_PLT32\s+(sincos|sin|cos)\b", listing)
    return ", ".join(f"{calls.count(n)} {n}" for n in ("sincos", "sin", "cos") if calls.count(n)) or "0"


def generated_source(sd, build: Path) -> Path:
    files = render_station(sd)
    for name in ("special45.h", "special45.c"):
        (build / name).write_bytes(files[f"c/{name}"])
    source = build / "impl_generated.c"
    source.write_text('#include "special45.c"\nvoid impl_generated(const double in[7], double out[6]) {\n'
                      '    special45_reference(in[0], in[1], in[2], in[3], in[4], in + 5, out, out + 3);\n}\n')
    return source


def casadi_source(sd, build: Path) -> Path:
    import casadi as ca

    files = render_station(sd)
    namespace: dict = {}
    exec(files["casadi/special45_casadi.py"].decode(), namespace)
    ours = namespace["functions"]()["reference"]
    inputs = ours.sx_in()
    # Same expressions under another name, so that it links beside the generated C.
    function = ca.Function("casadi_reference", inputs, list(ours(*inputs)))
    generator = ca.CodeGenerator("casadi_reference.c", {"with_header": False})
    generator.add(function)
    generator.generate(str(build) + "/")
    sizes = (function.sz_arg(), function.sz_res(), function.sz_iw(), function.sz_w())
    source = build / "impl_casadi.c"
    source.write_text(
        '#include "casadi_reference.c"\n'
        "void impl_casadi(const double in[7], double out[6]) {\n"
        f"    const double *arg[{max(sizes[0], 6)}] = {{in, in + 1, in + 2, in + 3, in + 4, in + 5}};\n"
        f"    double *res[{max(sizes[1], 2)}] = {{out, out + 3}};\n"
        f"    casadi_int iw[{max(sizes[2], 1)}]; double w[{max(sizes[3], 1)}];\n"
        "    casadi_reference(arg, res, iw, w, 0);\n}\n")
    return source


def _chain_matrix(rx, ry, rz, tilt, index, azimuth, alpha2, alpha3, pi4):
    rotations = {"x": rx, "y": ry, "z": rz}
    chain = [("z", azimuth), ("x", tilt), ("z", index), ("x", -pi4), ("x", -pi4), ("z", -alpha2),
             ("x", pi4), ("x", alpha3)]
    matrix = None
    for axis, angle in chain:
        factor = rotations[axis](angle)
        matrix = factor if matrix is None else factor * matrix
    return matrix


def symforce_source(build: Path) -> Path:
    import symforce

    symforce.set_symbolic_api("sympy")
    symforce.set_log_level("error")
    import symforce.symbolic as sf
    from symforce.codegen import Codegen, CppConfig

    def rx(q):
        c, s = sf.cos(q), sf.sin(q)
        return sf.Matrix33(1, 0, 0, 0, c, s, 0, -s, c)

    def ry(q):
        c, s = sf.cos(q), sf.sin(q)
        return sf.Matrix33(c, 0, -s, 0, 1, 0, s, 0, c)

    def rz(q):
        c, s = sf.cos(q), sf.sin(q)
        return sf.Matrix33(c, s, 0, -s, c, 0, 0, 0, 1)

    def reference(tilt: sf.Scalar, index: sf.Scalar, A: sf.Scalar, lat: sf.Scalar, g: sf.Scalar,
                  alpha2: sf.Scalar, alpha3: sf.Scalar) -> sf.Matrix61:
        c = _chain_matrix(rx, ry, rz, tilt, index, A, alpha2, alpha3, sf.pi / 4)
        f = -g * c * sf.V3(0, 0, 1)
        w = sf.Rational(1458423, 20000000000) * c * sf.V3(sf.cos(lat), 0, -sf.sin(lat))
        return sf.Matrix61(f[0], f[1], f[2], w[0], w[1], w[2])

    # This module's annotations are strings (from __future__); SymForce needs the types themselves.
    reference.__annotations__ = {**{n: sf.Scalar for n in ("tilt", "index", "A", "lat", "g", "alpha2", "alpha3")},
                                 "return": sf.Matrix61}
    Codegen.function(func=reference, config=CppConfig()).generate_function(
        output_dir=str(build / "symforce"), skip_directory_nesting=True)
    source = build / "impl_symforce.cc"
    source.write_text('#include "symforce/reference.h"\nextern "C" void impl_symforce(const double *in, double *out) {\n'
                      "    const Eigen::Matrix<double, 6, 1> r = sym::Reference<double>(in[0], in[1], in[2], in[3], in[4], in[5], in[6]);\n"
                      "    for (int i = 0; i < 6; ++i) out[i] = r(i);\n}\n")
    return source


def sympy_source(sd, build: Path) -> tuple[Path, float]:
    """SymPy's C99 printer after simplify and CSE of the derivation's closed-form f_B and w_B."""
    from sympy.printing.c import C99CodePrinter

    start = time.perf_counter()
    values = [sp.simplify(e) for e in list(sd.f_B) + list(sd.w_B)]
    temporaries, reduced = sp.cse(values)
    seconds = time.perf_counter() - start
    printer = C99CodePrinter()
    names = ["tilt", "index", "A", "lat", "g", "alpha2", "alpha3"]
    lines = [f"    const double {n} = in[{i}];" for i, n in enumerate(names)]
    lines += [f"    const double {s} = {printer.doprint(e)};" for s, e in temporaries]
    lines += [f"    out[{i}] = {printer.doprint(e)};" for i, e in enumerate(reduced)]
    source = build / "impl_sympy.c"
    # SymPy prints M_PI_4 and friends, which glibc declares only outside strict C99.
    source.write_text("#define _DEFAULT_SOURCE\n#include <math.h>\nvoid impl_sympy(const double in[7], double out[6]) {\n"
                      + "\n".join(lines) + "\n}\n")
    return source, seconds


def numpy_benchmark(sd, repeats: int, size: int = 1_000_000, seed: int = 1):
    """ns per element of the generated numpy `reference` and of lambdify(cse=True) on the same
    arrays, interleaved in a random order per repeat."""
    import importlib.util
    import random

    files = render_station(sd)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "special45.py"
        path.write_bytes(files["python/special45.py"])
        spec = importlib.util.spec_from_file_location("special45_numpy", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    rng = np.random.default_rng(1)
    tilt, index, azimuth = (rng.uniform(-np.pi, np.pi, size) for _ in range(3))
    lat, g = rng.uniform(-np.pi / 2, np.pi / 2, size), rng.uniform(9.78, 9.84, size)
    deviations = rng.uniform(-np.pi / 180, np.pi / 180, (size, 2))
    symbols = [TILT, INDEX, AZIMUTH, LAT, G, *sd.deviation_symbols]
    lambdified = sp.lambdify(symbols, [*sd.f_B, *sd.w_B], "numpy", cse=True)

    site = (azimuth[0], lat[0], g[0], deviations[0])  # one site and fixture, as ReferenceModel passes them

    calls = {
        "generated numpy, all inputs vary": lambda: module.reference(tilt, index, azimuth, lat, g, deviations),
        # lambdify's caller has to split the deviations; its outputs stay a list of 6
        "lambdify (cse=True), all inputs vary": lambda: lambdified(tilt, index, azimuth, lat, g, deviations[:, 0],
                                                                   deviations[:, 1]),
        "generated numpy, tilt and index vary": lambda: module.reference(tilt, index, *site),
        "lambdify (cse=True), tilt and index vary": lambda: lambdified(tilt, index, *site[:3], *site[3]),
    }
    worst = 0.0
    for ours, theirs in (list(calls)[:2], list(calls)[2:]):
        f, w = calls[ours]()
        expected = np.stack(np.broadcast_arrays(*calls[theirs]()), axis=-1)
        worst = max(worst, float(np.max(np.abs(expected - np.concatenate([f, w], axis=-1)))))
    assert worst < 1e-12, worst
    times = {name: [] for name in calls}
    for call in calls.values():  # warm-up: page faults of the first allocations
        call()
    order = random.Random(seed)
    for _ in range(repeats):
        names = list(calls)
        order.shuffle(names)
        for name in names:
            start = time.perf_counter()
            calls[name]()
            times[name].append((time.perf_counter() - start) / size * 1e9)
    return times, worst


def summary(values: list[float]) -> tuple[float, float, float]:
    """median, min, interquartile range"""
    q1, _, q3 = statistics.quantiles(values, n=4, method="inclusive")
    return statistics.median(values), min(values), q3 - q1


def callgrind_instructions(exe: Path, symbol: str, index: int, folder: Path) -> float:
    """Instructions per call of one implementation (callees included), over the 1024 inputs."""
    out = folder / f"callgrind.{symbol}"
    subprocess.run(["valgrind", "--tool=callgrind", f"--toggle-collect={symbol}", f"--callgrind-out-file={out}",
                    str(exe), "count", str(index)], check=True, capture_output=True)
    totals = re.search(r"^(?:totals|summary):\s+(\d+)", out.read_text(), re.M)
    return int(totals.group(1)) / 1024


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=10_000_000)
    parser.add_argument("--repeats", type=int, default=11)
    parser.add_argument("--cpu", type=int, default=None,
                        help="core to pin the runs to (default: the last one this process may use)")
    parser.add_argument("--seed", type=int, default=20240501, help="seed of the per-repeat orders")
    parser.add_argument("--numpy-repeats", type=int, default=11)
    parser.add_argument("--no-callgrind", action="store_true")
    parser.add_argument("--keep", metavar="DIR", help="copy the build folder (sources, objects) to DIR")
    args = parser.parse_args()
    import casadi

    cpu = args.cpu if args.cpu is not None else max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})  # this process (numpy) and, inherited, every run below
    sd = derive_station(load_station(STATION))
    with tempfile.TemporaryDirectory() as folder:
        build = Path(folder)
        (build / "impl_handwritten.c").write_text(HANDWRITTEN)
        (build / "impl_fair.c").write_text(FAIR)
        (build / "impl_floor.c").write_text(FLOOR)
        sympy_c, sympy_seconds = sympy_source(sd, build)
        eigen = Path(casadi.__file__).parent / "include" / "eigen3"
        sources = [("generated (fixturegen)", "impl_generated", generated_source(sd, build), "gcc", ["-std=c99"]),
                   ("hand-written, fair (folded, unrolled, one sincos per angle)", "impl_fair", build / "impl_fair.c",
                    "gcc", ["-std=c99"]),
                   ("hand-written, naive (matrices in loops, sin/cos of 45 deg at run time)", "impl_handwritten",
                    build / "impl_handwritten.c", "gcc", ["-std=c99"]),
                   ("CasADi codegen", "impl_casadi", casadi_source(sd, build), "gcc", ["-std=c99"]),
                   ("SymForce C++", "impl_symforce", symforce_source(build), "g++",
                    ["-std=c++17", f"-I{eigen}", f"-I{build}"]),
                   ("SymPy simplify+CSE", "impl_sympy", sympy_c, "gcc", ["-std=c99"]),
                   (FLOOR_NAME, "impl_floor", build / "impl_floor.c", "gcc", ["-std=c99"])]
        objects = [compile_object(src, cc, extra) for _, _, src, cc, extra in sources]
        symbols = [symbol for _, symbol, *_ in sources]
        names = [name for name, *_ in sources]
        substitutions = {"declarations": "\n".join(f"void {s}(const double *, double *);" for s in symbols),
                         "names": ", ".join(symbols)}
        exe, counter = build / "bench", build / "trig_counter"
        (build / "harness.c").write_text(HARNESS % substitutions)
        (build / "trig_counter.c").write_text(TRIG_COUNTER % substitutions)
        # g++ links (SymForce's object needs libstdc++); the harness itself is C, -O2 like the rest.
        subprocess.run(["g++", *FLAGS, "-x", "c", "-std=gnu99", str(build / "harness.c"), "-x", "none",
                        *map(str, objects), "-o", str(exe), "-lm"], check=True)
        subprocess.run(["g++", *FLAGS, "-x", "c", "-std=gnu99", str(build / "trig_counter.c"), "-x", "none",
                        *map(str, objects), "-o", str(counter), "-lm",
                        "-Wl,--wrap=sin,--wrap=cos,--wrap=sincos"], check=True)
        if args.keep:
            subprocess.run(["cp", "-r", str(build), args.keep], check=True)
        agree = subprocess.run([str(exe), "agree"], capture_output=True, text=True, check=True).stdout.split()
        differences = [float(agree[2 * i + 1]) for i in range(len(sources) - 1)]  # the floor computes nothing valid
        if not all(d <= 1e-12 for d in differences):
            print("implementations disagree:", dict(zip(names, differences)))
            return 1
        runtime_trig = {}
        for line in subprocess.run([str(counter)], capture_output=True, text=True, check=True).stdout.splitlines():
            i, n_sincos, n_sin, n_cos = map(int, line.split())
            runtime_trig[i] = ", ".join(f"{n} {f}" for n, f in ((n_sincos, "sincos"), (n_sin, "sin"), (n_cos, "cos"))
                                        if n) or "0"
        instructions = {} if args.no_callgrind else {
            i: callgrind_instructions(exe, symbol, i, build) for i, symbol in enumerate(symbols)}
        run = subprocess.run([str(exe), str(args.calls), str(args.repeats), str(args.seed)],
                             capture_output=True, text=True)
        if run.returncode:
            print(run.stdout, run.stderr)
            return 1
        times: dict[int, list[float]] = {}
        wall: dict[int, list[float]] = {}
        for line in run.stdout.splitlines():
            _, index, wall_ns, cpu_ns = line.split()
            times.setdefault(int(index), []).append(float(cpu_ns))
            wall.setdefault(int(index), []).append(float(wall_ns))
        stats = [summary(times[i]) for i in range(len(sources))]
        base, base_instr = stats[1][0], instructions.get(1)  # the fair hand-written kernel
        floor, floor_instr = stats[-1][0], instructions.get(len(sources) - 1)
        with open("/proc/loadavg") as f:
            load = f.read().split()[0]
        print(f"special45 reference, gcc {' '.join(FLAGS)}, pinned to cpu {cpu}, {args.calls} calls per repeat, "
              f"{args.repeats} repeats in a random order each (seed {args.seed}), load average {load} "
              f"(SymPy simplify took {sympy_seconds:.1f} s); all agree with the generated C to "
              f"{max(differences):.1e}")
        print("| implementation | median CPU ns/call | min | IQR | median wall ns/call | ratio to fair hand-written | "
              "ratio to sin/cos floor | instructions/call | ratio to fair | ratio to floor | libm trig calls per call | "
              "trig call sites |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for i, (name, obj) in enumerate(zip(names, objects)):
            median, low, iqr = stats[i]
            only = "special45_reference" if i == 0 else None
            count = instructions.get(i)
            counted = f"{count:.0f} | {count / base_instr:.2f} | {count / floor_instr:.2f}" if count else "- | - | -"
            print(f"| {name} | {median:.1f} | {low:.1f} | {iqr:.1f} | {statistics.median(wall[i]):.1f} | "
                  f"{median / base:.2f} | {median / floor:.2f} | {counted} | "
                  f"{runtime_trig[i]} | {trig_calls(obj, only)} |")
    numpy_times, worst = numpy_benchmark(sd, args.numpy_repeats, seed=args.seed)
    print()
    print(f"numpy, 1e6 elements, {args.numpy_repeats} repeats interleaved, same arrays, pinned to cpu {cpu} "
          f"(agree to {worst:.1e})")
    print("| numpy, 1e6 elements | median ns/element | min | IQR | lambdify / this (median) |")
    print("|---|---|---|---|---|")
    for name, values in numpy_times.items():
        median, low, iqr = summary(values)
        scenario = name.split(", ", 1)[1]
        lam = summary(numpy_times[f"lambdify (cse=True), {scenario}"])[0]
        print(f"| {name} | {median:.1f} | {low:.1f} | {iqr:.1f} | {lam / median:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
