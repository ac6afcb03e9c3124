"""The generated C: strict compilation (gcc and arm-none-eabi-gcc), both precisions by name in one
library (`<station>_<fn>` double, `<station>_<fn>_f` float), accuracy against an independent evaluation
through ctypes and against `fixturegen eval`, sanitizers, cppcheck/MISRA, build fragments."""

from __future__ import annotations

import ctypes
import json
import re
import subprocess
import sys

import numpy as np
import pytest

from codegen_reference import Reference, random_inputs
from conftest import CORTEX_M4, STATION_NAMES, STATIONS, STRICT_FLAGS, require_tool, run
from fixturegen.codegen.spec import station_functions

POINTS = 1000
TOLERANCE = {"double": 1e-12, "float": 2e-6}
CTYPE = {"double": ctypes.c_double, "float": ctypes.c_float}
DTYPE = {"double": np.float64, "float": np.float32}
SUFFIX = {"double": "", "float": "_f"}


class CFunctions:
    """Calls each generated function of a compiled station, point by point, as firmware would."""

    def __init__(self, library_path, specs, precision):
        self.library = ctypes.CDLL(str(library_path))
        self.specs = {spec.name: spec for spec in specs}
        self.ctype, self.dtype, self.suffix = CTYPE[precision], DTYPE[precision], SUFFIX[precision]

    def __call__(self, name: str, station: str, point: np.ndarray) -> list[np.ndarray]:
        """Outputs for an (N, 5 + n_dev) array of inputs, each (N, size)."""
        spec = self.specs[name]
        function = getattr(self.library, f"{station}_{name}{self.suffix}")
        function.restype = None
        columns = {"tilt": 0, "index": 1, "A": 2, "lat": 3, "g": 4}
        results = [np.zeros((len(point), a.size), dtype=self.dtype) for a in spec.outputs]
        for n, row in enumerate(point.astype(self.dtype)):
            args = []
            for a in spec.inputs:
                if a.name == "deviations":
                    args.append((self.ctype * a.size)(*row[5:]))
                else:
                    args.append(self.ctype(row[columns[a.name]]))
            outputs = [(self.ctype * a.size)() for a in spec.outputs]
            function(*args, *outputs)
            for result, output in zip(results, outputs):
                result[n] = np.frombuffer(output, dtype=self.dtype)
        return results


def expected(reference: Reference, name: str, point: np.ndarray) -> list[np.ndarray]:
    values = getattr(reference, name)(point)
    values = values if isinstance(values, tuple) else (values,)
    return [v.reshape(len(point), -1) for v in values]


@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("station", STATION_NAMES)
def test_c_matches_independent_evaluation(derivations, c_libraries, station, precision):
    sd = derivations[station]
    specs = station_functions(sd)
    functions = CFunctions(c_libraries[station], specs, precision)
    # Inputs as the build sees them: the float build is compared at the float-rounded inputs.
    point = random_inputs(sd, POINTS).astype(DTYPE[precision]).astype(np.float64)
    reference = Reference(sd)
    for spec in specs:
        got = functions(spec.name, station, point)
        want = expected(reference, spec.name, point)
        for argument, g, w in zip(spec.outputs, got, want):
            error = np.max(np.abs(g.astype(np.float64) - w))
            assert error <= TOLERANCE[precision], f"{station}_{spec.name}.{argument.name} ({precision}): {error:.3g}"


@pytest.mark.parametrize("libm", ["glibc", "newlib"])
@pytest.mark.parametrize("station", STATION_NAMES)
def test_float_reference_error_within_the_bound_that_grows_with_the_chain(rendered, derivations, c_libraries,
                                                                         tmp_path, station, libm):
    """f_B, w_B of `reference_f` at 1000 random float inputs against the independent evaluation at the same
    inputs: within accuracy.reference_float_bound (rotation steps of the canonical chain), with glibc's libm
    (host) and with newlib-nano's (Cortex-M4F build under qemu-arm)."""
    import cortex_m4
    from fixturegen.codegen.accuracy import reference_float_bound

    sd = derivations[station]
    point = random_inputs(sd, POINTS).astype(np.float32).astype(np.float64)
    if libm == "glibc":
        f, w = CFunctions(c_libraries[station], station_functions(sd), "float")("reference", station, point)
    else:
        if not (cortex_m4.have_toolchain() and cortex_m4.have_qemu()):
            pytest.skip("needs arm-none-eabi-gcc + libnewlib-arm-none-eabi and qemu-user")
        f, w = cortex_m4.reference_f_with_newlib(rendered[0] / station / "c", station, point, tmp_path)
    want_f, want_w = Reference(sd).reference(point)
    bound = reference_float_bound(sd)
    f_error = np.max(np.abs(f - want_f) / point[:, 4:5])
    w_error = np.max(np.abs(w - want_w))
    assert f_error <= bound.f_per_g, f"{station} {libm}: f_B error {f_error:.3g} g > {bound.f_per_g:.3g} g"
    assert w_error <= bound.w, f"{station} {libm}: w_B error {w_error:.3g} > {bound.w:.3g}"


LONG_CHAIN_FIXTURE = """
kind: fixture
name: long_chain
description: A test fixture with a long correction chain, deviations about alternating axes.
chain:
  - z: index
  - x: -30 deg
correction:
{rotations}
deviations:
{deviations}
"""


@pytest.mark.slow
def test_float_bound_grows_with_the_chain_and_holds_for_a_long_one(derivations, tmp_path):
    """A station whose canonical chain has 11 rotations (the table's 3, a constant setting, 7 deviations):
    the bound grows with it, and reference_f stays within it with glibc and with newlib."""
    import cortex_m4
    from fixturegen.codegen import render_station, write_station
    from fixturegen.codegen.accuracy import reference_float_bound
    from fixturegen.derivation.derive import derive_station
    from fixturegen.model.documents import load_station

    axes = "yxzyxzy"
    (tmp_path / "long_chain_fixture.yaml").write_text(LONG_CHAIN_FIXTURE.format(
        rotations="\n".join(f"  - {axis}: d{k + 1}" for k, axis in enumerate(axes)),
        deviations="\n".join(f"  - {{name: d{k + 1}, value: {0.1 * (k - 3):.1f} deg, sigma: 0.01 deg, "
                             "range: [-1 deg, 1 deg], sign_convention: right-handed about its axis, "
                             "description: a test deviation}" for k in range(len(axes)))))
    station = (STATIONS / "special45.yaml").read_text().split("\ninvariants:")[0]
    turntable = STATIONS.parent / "turntables" / "two_axis.yaml"
    station = station.replace("name: special45", "name: long_chain").replace(
        "turntable: ../turntables/two_axis.yaml", f"turntable: {turntable}").replace(
        "fixture: ../fixtures/special45.yaml", "fixture: long_chain_fixture.yaml")
    (tmp_path / "long_chain.yaml").write_text(station)
    sd = derive_station(load_station(tmp_path / "long_chain.yaml"))
    bound = reference_float_bound(sd)
    assert bound.steps == 11 and bound.f_per_g > reference_float_bound(derivations["special45"]).f_per_g
    write_station(tmp_path / "out", "long_chain", render_station(sd))
    folder = tmp_path / "out" / "long_chain" / "c"
    library = tmp_path / "liblong_chain.so"
    run(["gcc", *STRICT_FLAGS, "-O2", "-fPIC", "-shared", str(folder / "long_chain.c"), "-o", str(library), "-lm"])
    point = random_inputs(sd, POINTS).astype(np.float32).astype(np.float64)
    want_f, want_w = Reference(sd).reference(point)
    results = {"glibc": CFunctions(library, station_functions(sd), "float")("reference", "long_chain", point)}
    if cortex_m4.have_toolchain() and cortex_m4.have_qemu():
        results["newlib"] = cortex_m4.reference_f_with_newlib(folder, "long_chain", point, tmp_path)
    for libm, (f, w) in results.items():
        assert np.max(np.abs(f - want_f) / point[:, 4:5]) <= bound.f_per_g, libm
        assert np.max(np.abs(w - want_w)) <= bound.w, libm


@pytest.mark.parametrize("station", STATION_NAMES)
def test_c_fails_on_a_wrong_value(derivations, c_libraries, station):
    """The comparison can fail: a deviation off by 1e-9 rad shows in f_B above the tolerance."""
    sd = derivations[station]
    specs = station_functions(sd)
    functions = CFunctions(c_libraries[station], specs, "double")
    point = random_inputs(sd, 50)
    shifted = point.copy()
    shifted[:, 5] += 1e-9
    got = functions("reference", station, shifted)[0]
    want = expected(Reference(sd), "reference", point)[0]
    assert np.max(np.abs(got - want)) > TOLERANCE["double"]


def _compile_strict(compiler, extra, source, output, defines=()):
    run([compiler, *STRICT_FLAGS, "-O2", *extra, *defines, "-ffunction-sections", "-c", str(source), "-o", str(output)])


def _function_bodies(listing: str, name: str) -> str:
    return re.search(rf"<{name}>:\n(.*?)(?:\n\n|\Z)", listing, re.S).group(1)


@pytest.mark.parametrize("station", STATION_NAMES)
def test_float_functions_call_only_float_math(rendered, derivations, tmp_path, station):
    """No silent promotion to double: every `_f` function calls sinf/cosf only and converts nothing to
    double; every double function calls the double sincos only."""
    out, _ = rendered
    obj = tmp_path / "f.o"
    # declarations first in every block (C90 style, as MISRA reviews expect): (void) casts come after
    _compile_strict("gcc", ["-Wdeclaration-after-statement"], out / station / "c" / f"{station}.c", obj)
    listing = run(["objdump", "-dr", str(obj)]).stdout
    for spec in station_functions(derivations[station]):
        body = _function_bodies(listing, f"{station}_{spec.name}_f")
        calls = set(re.findall(r"R_X86_64_PLT32\s+(\w+)", body))
        assert calls and calls <= {"sinf", "cosf", "sincosf"}, (spec.name, calls)  # gcc fuses pairs into sincosf
        assert "cvtss2sd" not in body and "cvtsd2ss" not in body, f"{spec.name}_f converts to double"
        assert set(re.findall(r"R_X86_64_PLT32\s+(\w+)", _function_bodies(listing, f"{station}_{spec.name}"))) \
            <= {"sincos"}


@pytest.mark.parametrize("station", STATION_NAMES)
def test_one_sincos_per_distinct_angle(rendered, derivations, tmp_path, station):
    """gcc fuses each hoisted sin/cos pair into one sincos call: the floor is one per distinct angle."""
    from fixturegen.codegen.printer import lower

    out, _ = rendered
    obj = tmp_path / "d.o"
    _compile_strict("gcc", [], out / station / "c" / f"{station}.c", obj)
    listing = run(["objdump", "-dr", str(obj)]).stdout
    for spec in station_functions(derivations[station]):
        model = lower(spec)
        body = _function_bodies(listing, f"{station}_{spec.name}")
        calls = re.findall(r"R_X86_64_PLT32\s+(\w+)", body)
        assert calls.count("sincos") == model.trig_pairs == model.distinct_angles, (spec.name, calls)
        assert set(calls) <= {"sincos"}, calls


@pytest.mark.parametrize("station", STATION_NAMES)
def test_cortex_m4_builds_and_text_sizes(rendered, derivations, tmp_path, station):
    require_tool("arm-none-eabi-gcc", "gcc-arm-none-eabi and libnewlib-arm-none-eabi", header="math.h")
    out, _ = rendered
    source = out / station / "c" / f"{station}.c"
    obj = tmp_path / "m4.o"
    _compile_strict("arm-none-eabi-gcc", CORTEX_M4, source, obj)
    sizes = {m.group(2): int(m.group(1), 16) for m in
             re.finditer(r"^\w+ (\w+) T (\w+)$", run(["arm-none-eabi-nm", "-S", str(obj)]).stdout, re.M)}
    for spec in station_functions(derivations[station]):
        for suffix in SUFFIX.values():
            assert 0 < sizes[f"{station}_{spec.name}{suffix}"] < 4096, sizes
    run(["arm-none-eabi-gcc", *STRICT_FLAGS, "-O2", *CORTEX_M4, "-c",
         str(out / station / "c" / "example_main.c"), "-o", str(tmp_path / "main.o")])


SANITIZER_DRIVER = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "{station}.h"
static double next(unsigned long *state) {{
    *state = *state * 6364136223846793005UL + 1442695040888963407UL;
    return ((double)(*state >> 11) / 9007199254740992.0) * 20.0 - 10.0;
}}
int main(void) {{
    unsigned long state = 1u;
    const double special[] = {{NAN, INFINITY, -INFINITY, 0.0, -0.0, 1e308, -1e-310}};
    double sink = 0.0;
    for (int n = 0; n < 20000; ++n) {{
        double in[5 + {n_dev}];
        for (int k = 0; k < 5 + {n_dev}; ++k) {{
            in[k] = (n % 3 == 0) ? special[(unsigned)(n + k) % 7u] : next(&state);
        }}
        float in_f[5 + {n_dev}];
        for (int k = 0; k < 5 + {n_dev}; ++k) in_f[k] = (float)in[k];
        double out[4][64];
        float out_f[4][64];
{calls}
        for (int i = 0; i < 4; ++i) for (int j = 0; j < 64; ++j) {{
            sink += out[i][j] == out[i][j] ? 0.0 : 1.0;
            sink += out_f[i][j] == out_f[i][j] ? 0.0 : 1.0;
        }}
    }}
    printf("%g\n", sink);
    return 0;
}}
"""


@pytest.mark.parametrize("station", STATION_NAMES)
def test_sanitizers_with_random_nan_and_infinite_inputs(rendered, derivations, tmp_path, station):
    out, _ = rendered
    sd = derivations[station]
    names = {"tilt": "in[0]", "index": "in[1]", "A": "in[2]", "lat": "in[3]", "g": "in[4]", "deviations": "in + 5"}
    calls = []
    for spec in station_functions(sd):
        for suffix, array in (("", "in"), ("_f", "in_f")):
            args = [names[a.name].replace("in", array) for a in spec.inputs] + \
                [f"out{suffix}[{i}]" for i in range(len(spec.outputs))]
            calls.append(f"        {station}_{spec.name}{suffix}({', '.join(args)});")
    driver = tmp_path / "driver.c"
    driver.write_text(SANITIZER_DRIVER.format(station=station, n_dev=len(sd.deviation_symbols), calls="\n".join(calls)))
    exe = tmp_path / "driver"
    run(["gcc", "-std=c99", "-g", "-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
         "-I", str(out / station / "c"), str(driver), str(out / station / "c" / f"{station}.c"), "-o", str(exe), "-lm"])
    result = run([str(exe)], env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1", "UBSAN_OPTIONS": "halt_on_error=1"})
    assert "runtime error" not in result.stderr and "Sanitizer" not in result.stderr, result.stderr
    assert float(result.stdout) > 0, "NaN inputs should give NaN outputs somewhere"


#: MISRA C 2012 findings that remain by design (all advisory); docs/codegen.md gives the reasons.
MISRA_ACCEPTED = {"2.5"}
#: ...and in the example program, which prints (a host example, not part of the library).
MISRA_ACCEPTED_EXAMPLE = MISRA_ACCEPTED | {"21.6"}


def misra_findings(*sources, defines=()) -> set[str]:
    result = subprocess.run(["cppcheck", "-q", "--addon=misra", "--std=c99", "--suppress=missingIncludeSystem",
                             *defines, *map(str, sources)], capture_output=True, text=True)
    return set(re.findall(r"misra-c2012-([\d.]+)", result.stderr)), result.stderr


@pytest.mark.slow
@pytest.mark.parametrize("station", STATION_NAMES)
def test_cppcheck_clean_and_misra_findings_are_the_documented_ones(rendered, station):
    require_tool("cppcheck", "cppcheck")
    out, _ = rendered
    folder = out / station / "c"
    sources = [str(folder / f"{station}.c"), str(folder / "example_main.c")]
    # unusedFunction: a library's API is called by its users, not by itself.
    run(["cppcheck", "-q", "--enable=all", "--std=c99", "--error-exitcode=1", "--suppress=missingIncludeSystem",
         "--suppress=unusedFunction", *sources])
    found, text = misra_findings(*sources)
    assert found <= MISRA_ACCEPTED_EXAMPLE, f"new MISRA findings: {sorted(found - MISRA_ACCEPTED_EXAMPLE)}\n{text}"
    found, text = misra_findings(sources[0])
    assert found <= MISRA_ACCEPTED, f"new MISRA findings in the library: {sorted(found - MISRA_ACCEPTED)}\n{text}"


def eval_reference(station: str, tilt_deg: float, index_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """f_B, w_B from `fixturegen eval` (sympy, the derivation's own expressions) at the station's values."""
    result = run([sys.executable, "-m", "fixturegen.cli", "eval", str(STATIONS / f"{station}.yaml"), "--json",
                  "--set", f"tilt={tilt_deg}deg", "--set", f"index={index_deg}deg"])
    values = json.loads(result.stdout)
    return np.array(values["f_B"]), np.array(values["w_B"])


def example_output(text: str) -> dict[str, np.ndarray]:
    """The example's f_B and w_B in double and in float."""
    rows = re.findall(r"f_B\[\d\] = (\S+) m/s\^2   w_B\[\d\] = (\S+) rad/s   \(float: (\S+), (\S+)\)", text)
    assert len(rows) == 3, text
    columns = np.array(rows, dtype=float).T
    return {"f_B": columns[0], "w_B": columns[1], "f_B_f": columns[2], "w_B_f": columns[3]}


def check_example(text: str, station: str, version_and_hash: tuple[str, str]):
    """Example output at tilt 30 deg, index 45 deg against `fixturegen eval`, and its provenance line."""
    got = example_output(text)
    f, w = eval_reference(station, 30.0, 45.0)
    np.testing.assert_allclose(got["f_B"], f, rtol=0, atol=1e-8)  # printed with 9 decimals
    np.testing.assert_allclose(got["w_B"], w, rtol=1e-8, atol=1e-20)
    np.testing.assert_allclose(got["f_B_f"], f, rtol=0, atol=4e-6)
    np.testing.assert_allclose(got["w_B_f"], w, rtol=0, atol=1e-10)
    assert f"fixturegen {version_and_hash[0]}, sources {version_and_hash[1]}" in text


@pytest.mark.parametrize("station", STATION_NAMES)
def test_makefile_include_and_cmake_fragment_build_the_example(rendered, derivations, tmp_path, station):
    from fixturegen import __version__

    out, _ = rendered
    folder = out / station / "c"
    prefix = station.upper()
    provenance = (__version__, derivations[station].station.source_hash())
    makefile = tmp_path / "Makefile"
    makefile.write_text(f"include {folder}/{station}.mk\n"
                        f"CFLAGS := {' '.join(STRICT_FLAGS)} -O2\n"
                        f"example: {folder}/example_main.c $({prefix}_SRCS)\n"
                        f"\t$(CC) $(CFLAGS) $({prefix}_CPPFLAGS) $^ -o $@ $({prefix}_LDLIBS)\n")
    run(["make", "-s", "-C", str(tmp_path), "example"])
    check_example(run([str(tmp_path / "example")]).stdout, station, provenance)
    require_tool("cmake", "cmake")
    project = tmp_path / "cmake"
    project.mkdir()
    (project / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(example C)\n"
        f"include({folder}/{station}.cmake)\nadd_executable(example {folder}/example_main.c)\n"
        f"target_link_libraries(example PRIVATE fixturegen_{station})\n")
    run(["cmake", "-S", str(project), "-B", str(project / "build"), f"-DCMAKE_C_FLAGS={' '.join(STRICT_FLAGS)}"])
    run(["cmake", "--build", str(project / "build")])
    check_example(run([str(project / "build" / "example")]).stdout, station, provenance)
    # libm by name through the driver, never as a path (a path pins one multilib: hard-float breaks).
    cache = (project / "build" / "CMakeCache.txt").read_text()
    assert "FIXTUREGEN_LIBM" not in cache


MIXED_PRECISION_APP = r"""
#include <stdio.h>
#include "flat.h"
#include "special45.h"
static const double flat_in[{n}][6] = {{ {flat_points} }};
static const float special45_in[{n}][7] = {{ {special45_points} }};
int main(void) {{
    int n, k;
    for (n = 0; n < {n}; ++n) {{
        double f[3], w[3];
        float f_f[3], w_f[3];
        flat_reference(flat_in[n][0], flat_in[n][1], flat_in[n][2], flat_in[n][3], flat_in[n][4], &flat_in[n][5], f, w);
        special45_reference_f(special45_in[n][0], special45_in[n][1], special45_in[n][2], special45_in[n][3],
                              special45_in[n][4], &special45_in[n][5], f_f, w_f);
        for (k = 0; k < 3; ++k) printf("%.17g %.17g ", f[k], w[k]);
        for (k = 0; k < 3; ++k) printf("%.9g %.9g ", (double)f_f[k], (double)w_f[k]);
        printf("\n");
    }}
    return 0;
}}
"""


def test_two_stations_in_two_precisions_link_into_one_program(rendered, derivations, tmp_path):
    """flat in double and special45 in float, one program, both through their CMake fragments: each
    result against the independent evaluation (the old shared fg_real gave f_B = -0 -5.8e10 0.57 here)."""
    require_tool("cmake", "cmake")
    out, _ = rendered
    points = {name: random_inputs(derivations[name], 200, seed=11) for name in STATION_NAMES}
    points["special45"] = points["special45"].astype(np.float32).astype(np.float64)
    text = {name: ", ".join("{" + ", ".join(repr(float(v)) + ("F" if name == "special45" else "") for v in row) + "}"
                            for row in points[name]) for name in STATION_NAMES}
    project = tmp_path / "mixed"
    project.mkdir()
    (project / "app.c").write_text(MIXED_PRECISION_APP.format(n=200, flat_points=text["flat"],
                                                              special45_points=text["special45"]))
    (project / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(mixed C)\n"
        f"include({out}/flat/c/flat.cmake)\ninclude({out}/special45/c/special45.cmake)\n"
        "add_executable(app app.c)\ntarget_link_libraries(app PRIVATE fixturegen_flat fixturegen_special45)\n")
    run(["cmake", "-S", str(project), "-B", str(project / "build"), f"-DCMAKE_C_FLAGS={' '.join(STRICT_FLAGS)}"])
    run(["cmake", "--build", str(project / "build")])
    values = np.array([line.split() for line in run([str(project / "build" / "app")]).stdout.splitlines()], dtype=float)
    got = {"flat": values[:, :6], "special45": values[:, 6:]}
    for name, tolerance in (("flat", TOLERANCE["double"]), ("special45", TOLERANCE["float"])):
        f, w = Reference(derivations[name]).reference(points[name])
        want = np.stack([f, w], axis=-1).reshape(len(f), 6)  # interleaved as printed: f0 w0 f1 w1 f2 w2
        error = np.max(np.abs(got[name] - want))
        assert error <= tolerance, f"{name}: {error:.3g}"
