"""The generated C: strict compilation (gcc and arm-none-eabi-gcc, double and float), accuracy
against an independent evaluation through ctypes, sanitizers, cppcheck/MISRA, build fragments."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess

import numpy as np
import pytest

from codegen_reference import Reference, random_inputs
from conftest import CORTEX_M4, STATION_NAMES, STRICT_FLAGS, require_tool, run
from fixturegen.codegen.spec import station_functions

POINTS = 1000
TOLERANCE = {"double": 1e-12, "float": 2e-6}
CTYPE = {"double": ctypes.c_double, "float": ctypes.c_float}
DTYPE = {"double": np.float64, "float": np.float32}


class CFunctions:
    """Calls each generated function of a compiled station, point by point, as firmware would."""

    def __init__(self, library_path, specs, precision):
        self.library = ctypes.CDLL(str(library_path))
        self.specs = {spec.name: spec for spec in specs}
        self.ctype, self.dtype = CTYPE[precision], DTYPE[precision]

    def __call__(self, name: str, station: str, point: np.ndarray) -> list[np.ndarray]:
        """Outputs for an (N, 5 + n_dev) array of inputs, each (N, size)."""
        spec = self.specs[name]
        function = getattr(self.library, f"{station}_{name}")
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
    functions = CFunctions(c_libraries[station, precision], specs, precision)
    # Inputs as the build sees them: the float build is compared at the float-rounded inputs.
    point = random_inputs(sd, POINTS).astype(DTYPE[precision]).astype(np.float64)
    reference = Reference(sd)
    for spec in specs:
        got = functions(spec.name, station, point)
        want = expected(reference, spec.name, point)
        for argument, g, w in zip(spec.outputs, got, want):
            error = np.max(np.abs(g.astype(np.float64) - w))
            assert error <= TOLERANCE[precision], f"{station}_{spec.name}.{argument.name} ({precision}): {error:.3g}"


@pytest.mark.parametrize("station", STATION_NAMES)
def test_c_fails_on_a_wrong_value(derivations, c_libraries, station):
    """The comparison can fail: a deviation off by 1e-9 rad shows in f_B above the tolerance."""
    sd = derivations[station]
    specs = station_functions(sd)
    functions = CFunctions(c_libraries[station, "double"], specs, "double")
    point = random_inputs(sd, 50)
    shifted = point.copy()
    shifted[:, 5] += 1e-9
    got = functions("reference", station, shifted)[0]
    want = expected(Reference(sd), "reference", point)[0]
    assert np.max(np.abs(got - want)) > TOLERANCE["double"]


def _compile_strict(compiler, extra, source, output, defines=()):
    run([compiler, *STRICT_FLAGS, "-O2", *extra, *defines, "-ffunction-sections", "-c", str(source), "-o", str(output)])


@pytest.mark.parametrize("station", STATION_NAMES)
def test_float_build_calls_only_float_functions(rendered, tmp_path, station):
    """No silent promotion to double: the float object references sinf/cosf and no double math."""
    out, _ = rendered
    obj = tmp_path / "f.o"
    _compile_strict("gcc", [], out / station / "c" / f"{station}.c", obj, ["-DFIXTUREGEN_FLOAT"])
    symbols = run(["nm", "-u", str(obj)]).stdout.split()
    called = set(symbols) - {"U"}
    assert called and called <= {"sinf", "cosf", "sincosf"}, called  # gcc fuses pairs into sincosf
    assembly = run(["gcc", "-std=c99", "-O2", "-S", "-DFIXTUREGEN_FLOAT", "-o", "-",
                    str(out / station / "c" / f"{station}.c")]).stdout
    assert "cvtss2sd" not in assembly and "cvtsd2ss" not in assembly, "float build converts to double"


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
        body = re.search(rf"<{station}_{spec.name}>:\n(.*?)(?:\n\n|\Z)", listing, re.S).group(1)
        calls = re.findall(r"R_X86_64_PLT32\s+(\w+)", body)
        assert calls.count("sincos") == model.trig_pairs == model.distinct_angles, (spec.name, calls)
        assert set(calls) <= {"sincos"}, calls


@pytest.mark.parametrize("station", STATION_NAMES)
def test_cortex_m4_builds_and_text_sizes(rendered, derivations, tmp_path, station):
    require_tool("arm-none-eabi-gcc", "gcc-arm-none-eabi and libnewlib-arm-none-eabi", header="math.h")
    out, _ = rendered
    source = out / station / "c" / f"{station}.c"
    for defines in ([], ["-DFIXTUREGEN_FLOAT"]):
        obj = tmp_path / "m4.o"
        _compile_strict("arm-none-eabi-gcc", CORTEX_M4, source, obj, defines)
        sizes = {m.group(2): int(m.group(1), 16) for m in
                 re.finditer(r"^\w+ (\w+) T (\w+)$", run(["arm-none-eabi-nm", "-S", str(obj)]).stdout, re.M)}
        for spec in station_functions(derivations[station]):
            assert 0 < sizes[f"{station}_{spec.name}"] < 4096, sizes
        run(["arm-none-eabi-gcc", *STRICT_FLAGS, "-O2", *CORTEX_M4, *defines, "-c",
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
        double out[4][64];
{calls}
        for (int i = 0; i < 4; ++i) for (int j = 0; j < 64; ++j) sink += out[i][j] == out[i][j] ? 0.0 : 1.0;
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
        args = [names[a.name] for a in spec.inputs] + [f"out[{i}]" for i in range(len(spec.outputs))]
        calls.append(f"        {station}_{spec.name}({', '.join(args)});")
    driver = tmp_path / "driver.c"
    driver.write_text(SANITIZER_DRIVER.format(station=station, n_dev=len(sd.deviation_symbols), calls="\n".join(calls)))
    exe = tmp_path / "driver"
    run(["gcc", "-std=c99", "-g", "-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
         "-I", str(out / station / "c"), str(driver), str(out / station / "c" / f"{station}.c"), "-o", str(exe), "-lm"])
    result = run([str(exe)], env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1", "UBSAN_OPTIONS": "halt_on_error=1"})
    assert "runtime error" not in result.stderr and "Sanitizer" not in result.stderr, result.stderr
    assert float(result.stdout) > 0, "NaN inputs should give NaN outputs somewhere"


#: MISRA C 2012 findings that remain by design; docs/codegen.md gives the reasons.
MISRA_ACCEPTED = {"2.5", "20.10", "21.6"}


@pytest.mark.slow
@pytest.mark.parametrize("station", STATION_NAMES)
def test_cppcheck_clean_and_misra_findings_are_the_documented_ones(rendered, station):
    require_tool("cppcheck", "cppcheck")
    out, _ = rendered
    folder = out / station / "c"
    sources = [str(folder / f"{station}.c"), str(folder / "example_main.c")]
    for defines in ([], ["-DFIXTUREGEN_FLOAT"]):
        # unusedFunction: a library's API is called by its users, not by itself.
        run(["cppcheck", "-q", "--enable=all", "--std=c99", "--error-exitcode=1", "--suppress=missingIncludeSystem",
             "--suppress=unusedFunction", *defines, *sources])
        misra = subprocess.run(["cppcheck", "-q", "--addon=misra", "--std=c99", "--suppress=missingIncludeSystem",
                                *defines, *sources], capture_output=True, text=True)
        found = set(re.findall(r"misra-c2012-([\d.]+)", misra.stderr))
        assert found <= MISRA_ACCEPTED, f"new MISRA findings: {sorted(found - MISRA_ACCEPTED)}\n{misra.stderr}"
        library_only = subprocess.run(["cppcheck", "-q", "--addon=misra", "--std=c99", "--suppress=missingIncludeSystem",
                                       *defines, sources[0]], capture_output=True, text=True)
        assert set(re.findall(r"misra-c2012-([\d.]+)", library_only.stderr)) <= {"2.5", "20.10"}


@pytest.mark.parametrize("station", STATION_NAMES)
def test_makefile_include_and_cmake_fragment_build_the_example(rendered, derivations, tmp_path, station):
    out, _ = rendered
    folder = out / station / "c"
    prefix = station.upper()
    makefile = tmp_path / "Makefile"
    makefile.write_text(f"include {folder}/{station}.mk\n"
                        f"CFLAGS := {' '.join(STRICT_FLAGS)} -O2\n"
                        f"example: {folder}/example_main.c $({prefix}_SRCS)\n"
                        f"\t$(CC) $(CFLAGS) $({prefix}_CPPFLAGS) $^ -o $@ $({prefix}_LDLIBS)\n")
    run(["make", "-s", "-C", str(tmp_path), "example"])
    text = run([str(tmp_path / "example")]).stdout
    f = [float(v) for v in re.findall(r"f_B\[\d\] = (\S+)", text)]
    sd = derivations[station]
    assert abs(np.linalg.norm(f) - float(sd.nominal_values()[sd.inputs[4]])) < 1e-6, text
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed (Debian package cmake): makefile include checked only")
    project = tmp_path / "cmake"
    project.mkdir()
    (project / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(example C)\n"
        f"include({folder}/{station}.cmake)\nadd_executable(example {folder}/example_main.c)\n"
        f"target_link_libraries(example PRIVATE fixturegen_{station})\n")
    run(["cmake", "-S", str(project), "-B", str(project / "build"), f"-DFIXTUREGEN_{prefix}_FLOAT=ON",
         f"-DCMAKE_C_FLAGS={' '.join(STRICT_FLAGS)}"])
    run(["cmake", "--build", str(project / "build")])
    assert "f_B[0]" in run([str(project / "build" / "example")]).stdout
