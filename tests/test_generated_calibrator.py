"""The generated calibrator (numpy and C) against `fixturegen calibrate`, and ReferenceModel on the
generated numpy functions against sympy's lambdify.

The recordings are short simulations of a small plan (conftest.SMALL_PLAN: 5 tests, ~2100 samples);
its calibrator is rendered into a temp folder exactly as `fixturegen generate` renders the shipped
plans' ones. Coefficients must agree to 1e-9 relative, element by element.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import calibrator_driver as driver
from conftest import CORTEX_M4, PLANS, ROOT, SMALL_PLAN, STRICT_FLAGS, TRUTHS, write
from fixturegen.calibration.estimator import TRIADS, CalibrationModel, calibrate
from fixturegen.codegen import render_station, write_station
from fixturegen.derivation.derive import derive_mounting
from fixturegen.model.plan import load_plan
from fixturegen.calibration.recording import read_recording, write_recording
from fixturegen.calibration.reference import ReferenceModel
from fixturegen.calibration.segments import reference_models, segments
from fixturegen.calibration.simulate import load_truth, simulate

RTOL = 1e-9
MODELS = [CalibrationModel(), CalibrationModel(accelerometer_K2=True, gyroscope_G=True),
          CalibrationModel(accelerometer_K="lower", gyroscope_K="lower", gyroscope_G=True)]


def load_module(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small plan, its generated files (station + calibrator), the C library, two recordings."""
    tmp = tmp_path_factory.mktemp("generated-calibrator")
    plan = load_plan(write(tmp / "small.yaml", SMALL_PLAN))
    sd = derive_mounting(plan)
    write_station(tmp / "generated", sd.station.name, render_station(sd, [plan]))
    station_dir = tmp / "generated" / sd.station.name
    module = load_module(station_dir / "calibrator" / "small" / "small_calibrator.py", "small_calibrator")
    library = driver.build(station_dir, "small", tmp)
    recordings = {}
    text = (TRUTHS / "paper_special45.yaml").read_text()
    for name, edit in (("rates_encoders", text),
                       ("increments_commanded", text.replace("output: rates", "output: increments")
                        .replace("encoders: true", "encoders: false"))):
        truth = load_truth(write(tmp / f"truth_{name}.yaml", edit))
        path = tmp / f"{name}.npz"
        write_recording(path, simulate(plan, truth, 7))
        recordings[name] = path
    return {"plan": plan, "module": module, "library": library, "recordings": recordings, "dir": station_dir,
            "tmp": tmp}


def assert_same(got, want, what):
    """Elementwise relative agreement on the estimated entries (unestimated ones are zero in both)."""
    got, want = np.asarray(got), np.asarray(want)
    assert np.array_equal(got == 0, want == 0), what
    estimated = want != 0
    relative = np.abs(got[estimated] - want[estimated]) / np.abs(want[estimated])
    assert relative.max() <= RTOL, f"{what}: max relative difference {relative.max():.2e}"


@pytest.mark.parametrize("recording", ["rates_encoders", "increments_commanded"])
@pytest.mark.parametrize("compensated", [True, False], ids=["compensated", "uncompensated"])
def test_python_and_c_calibrators_reproduce_the_estimator(small, recording, compensated):
    plan, path = small["plan"], small["recordings"][recording]
    rec = read_recording(path, plan)
    tests = segments(plan, rec, reference_models(plan, "measured" if compensated else "zero"))
    test_index = np.array([plan.test_ids.index(t) for t in rec.test_id])
    options = (0 if compensated else driver.NO_COMPENSATION) | (driver.INCREMENTS if rec.from_increments else 0)
    for model in MODELS:
        want = calibrate(tests, model, weighting="pooled")  # the generated calibrators' weights
        # The generated calibrator takes G as a bool (it has no diagonal form).
        solve_options = {**model.to_dict(), "gyroscope_G": model.gyroscope_G == "full"}
        python = small["module"].calibrate_npz(path, compensated=compensated, **solve_options)
        status, theta, sigma, density = driver.run(small["library"], test_index, rec.acc, rec.gyr, rec.tilt, rec.index,
                                                   options, rec.dt, driver.model_bits(model))
        assert status == 0
        for t, triad in enumerate(TRIADS):
            solution = want.solutions[triad]
            assert_same(python[triad]["theta"], solution.theta, f"python {triad} {model}")
            assert_same(theta[t], solution.theta, f"C {triad} {model}")
            # Noise and sigma: the same estimate (fixturegen weighs by each test's measured rate).
            np.testing.assert_allclose(density[t], solution.noise_density, rtol=1e-6)
            np.testing.assert_allclose(python[triad]["noise_density"], solution.noise_density, rtol=1e-6)
            sigma_want = np.zeros((3, 7))
            for (i, j), s in zip(solution.entries, solution.sigma):
                sigma_want[i, j] = s
            np.testing.assert_allclose(sigma[t], sigma_want, rtol=1e-6)


#: The float calibrator's agreement with fixturegen's estimate, in units of the estimate's sigma.
FLOAT_SIGMA_TOLERANCE = 0.05


@pytest.mark.parametrize("recording", ["rates_encoders", "increments_commanded"])
def test_float_c_calibrator_agrees_with_the_estimator_within_a_twentieth_sigma(small, recording):
    """The float variant (float samples and angles, compensated float sums, solve in double) against
    `fixturegen calibrate` on the double recording: every coefficient within 0.05 sigma."""
    plan, path = small["plan"], small["recordings"][recording]
    rec = read_recording(path, plan)
    tests = segments(plan, rec, reference_models(plan, "measured"))
    test_index = np.array([plan.test_ids.index(t) for t in rec.test_id])
    options = driver.INCREMENTS if rec.from_increments else 0
    angles = (rec.tilt, rec.index) if rec.tilt is not None else (None, None)
    for model in MODELS:
        want = calibrate(tests, model, weighting="pooled")  # the generated calibrators' weights
        status, theta, _, density = driver.run(small["library"], test_index, rec.acc, rec.gyr, *angles, options, rec.dt,
                                               driver.model_bits(model), precision="float")
        assert status == 0
        for t, triad in enumerate(TRIADS):
            solution = want.solutions[triad]
            for (i, j), sigma in zip(solution.entries, solution.sigma):
                off = abs(theta[t][i, j] - solution.theta[i, j]) / sigma
                assert off <= FLOAT_SIGMA_TOLERANCE, f"{triad} {model} theta[{i}, {j}]: {off:.3f} sigma"
            np.testing.assert_allclose(density[t], solution.noise_density, rtol=1e-3)


def test_c_calibrator_at_commanded_angles_matches_python_calibrator(small):
    """The C's own commanded angles (add_sample_commanded) equal the numpy module's."""
    plan, path = small["plan"], small["recordings"]["rates_encoders"]
    rec = read_recording(path, plan)
    test_index = np.array([plan.test_ids.index(t) for t in rec.test_id])
    python = small["module"].calibrate(rec.test_id, rec.acc, rec.gyr, time=rec.time)
    status, theta, _, _ = driver.run(small["library"], test_index, rec.acc, rec.gyr, sample_period=rec.dt)
    assert status == 0
    for t, triad in enumerate(TRIADS):
        assert_same(theta[t], python[triad]["theta"], triad)


def test_cli_calibrate_gives_the_same_coefficients(small, run_cli):
    """`fixturegen calibrate`'s calibration.json against the generated numpy calibrator."""
    path, out = small["recordings"]["rates_encoders"], small["tmp"] / "cli"
    status, _, err = run_cli("calibrate", small["plan"].path, path, "--out", out, "--G", "--weights", "pooled")
    assert status == 0, err
    written = json.loads((out / "calibration.json").read_text())
    python = small["module"].calibrate_npz(path, gyroscope_G=True)
    acc, gyr = python["accelerometer"]["theta"], python["gyroscope"]["theta"]
    assert_same(acc[:, 0], written["accelerometer"]["bias"], "accelerometer bias")
    assert_same(acc[:, 1:4], written["accelerometer"]["K"], "accelerometer K")
    assert_same(gyr[:, 0], written["gyroscope"]["bias"], "gyro bias")
    assert_same(gyr[:, 1:4], written["gyroscope"]["K"], "gyro K")
    assert_same(gyr[:, 4:7], written["gyroscope"]["G"], "gyro G")


def test_c_calibrator_reports_errors(small):
    plan, rec = small["plan"], read_recording(small["recordings"]["rates_encoders"], small["plan"])
    rows = rec.test_id == plan.test_ids[0]  # one static test: nothing but the biases is observable
    status, *_ = driver.run(small["library"], np.zeros(rows.sum()), rec.acc[rows], rec.gyr[rows])
    assert status == -3  # SMALL_CALIBRATOR_ERROR_NOT_OBSERVABLE
    status, *_ = driver.run(small["library"], np.full(3, 99), rec.acc[:3], rec.gyr[:3])
    assert status == -1  # SMALL_CALIBRATOR_ERROR_TEST_INDEX
    acc = rec.acc.copy()
    acc[5] = np.nan  # skipped, but keeps its position: the same as fixturegen's exclusion of the row
    test_index = np.array([plan.test_ids.index(t) for t in rec.test_id])
    status, theta, _, _ = driver.run(small["library"], test_index, acc, rec.gyr, rec.tilt, rec.index, 0, rec.dt)
    python = small["module"].calibrate(rec.test_id, acc, rec.gyr, rec.tilt, rec.index, rec.time)
    assert status == 0
    assert_same(theta[0], python["accelerometer"]["theta"], "with a NaN row")


def test_generated_c_compiles_with_strict_flags_and_runs_under_ubsan(small, tmp_path):
    folder = ROOT / "generated"
    sources = sorted(folder.glob("*/calibrator/*/*_calibrator.c"))
    from fixturegen.codegen.calibrator import unsupported

    # Every shipped plan a calibrator can be generated for (plans with mountings get none).
    assert {p.parent.name for p in sources} == {p.stem for p in PLANS.glob("*.yaml") if unsupported(load_plan(p)) is None}
    for source in sources:
        station = source.parents[2]
        include = ["-I", str(source.parent), "-I", str(station / "c")]
        for compiler, extra in (("gcc", []), ("arm-none-eabi-gcc", CORTEX_M4)):
            if shutil.which(compiler) is None:
                pytest.skip(f"{compiler} not installed")
            subprocess.run([compiler, *STRICT_FLAGS, "-Wdeclaration-after-statement", "-O2", *extra, *include, "-c",
                            str(source), "-o", str(tmp_path / "calibrator.o")], check=True, capture_output=True)
    library = driver.build(small["dir"], "small", tmp_path, flags=("-O1", "-g", "-fsanitize=undefined",
                                                                   "-fno-sanitize-recover=all"))
    plan, rec = small["plan"], read_recording(small["recordings"]["increments_commanded"], small["plan"])
    test_index = np.array([plan.test_ids.index(t) for t in rec.test_id])
    status, *_ = driver.run(library, test_index, rec.acc, rec.gyr, options=driver.INCREMENTS, sample_period=rec.dt)
    assert status == 0


def test_generated_python_calibrator_needs_neither_sympy_nor_fixturegen():
    module = ROOT / "generated" / "special45" / "calibrator" / "standard_special45" / "standard_special45_calibrator.py"
    code = f"""
import sys, importlib.util
sys.modules["sympy"] = None
sys.modules["fixturegen"] = None
spec = importlib.util.spec_from_file_location("cal", {str(module)!r})
cal = importlib.util.module_from_spec(spec)
spec.loader.exec_module(cal)
c = cal.Calibrator()
f, w = cal.reference(0.1, 0.2, cal.AZIMUTH_RAD, cal.LATITUDE_RAD, cal.GRAVITY_M_S2, cal.MEASURED_DEVIATIONS_RAD)
print(len(cal.TESTS), c.add(1, [f, f + 1e-3], [w, w]), "numpy" in sys.modules)
"""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["18", "2", "True"]


# --- ReferenceModel on the generated functions --------------------------------------------------

@pytest.mark.parametrize("station", ["flat", "special45"])
def test_reference_model_generated_equals_lambdify(derivations, station):
    sd = derivations[station]
    rng = np.random.default_rng(3)
    tilt, index = rng.uniform(-np.pi, 2 * np.pi, (2, 500))
    for deviations in (None, {}, {d.name: 0.3 for d in sd.deviation_symbols}):
        rotation = np.diag([-1.0, -1.0, 1.0]) if deviations == {} else None
        generated = ReferenceModel(sd, deviations, 0.4, rotation)
        lambdified = ReferenceModel(sd, deviations, 0.4, rotation, functions="lambdify")
        assert generated.functions == "generated" and lambdified.functions == "lambdify"
        for got, want in ((generated.static(tilt, index), lambdified.static(tilt, index)),
                          (generated.motion(tilt, index, 0.2, -0.1), lambdified.motion(tilt, index, 0.2, -0.1)),
                          ((generated.dcm(tilt, index),), (lambdified.dcm(tilt, index),)),
                          ((generated.rates(tilt, index, 0.3, 0.0),), (lambdified.rates(tilt, index, 0.3, 0.0),)),
                          (generated.static(np.full(7, 0.5), 1.0), lambdified.static(np.full(7, 0.5), 1.0))):
            for g, w in zip(got, want):
                assert g.shape == w.shape
                np.testing.assert_allclose(g, w, rtol=0, atol=1e-13)


def test_reference_model_needs_no_generated_folder_and_caches_by_freshness_hash(derivations, rendered, tmp_path,
                                                                               monkeypatch):
    """simulate and calibrate evaluate the numpy functions rendered in memory (no generated/ read); the
    rendered module is cached, keyed by the hash of sources, templates and version, and is the very file
    `generate` writes."""
    from fixturegen.calibration import reference
    from fixturegen.codegen import freshness_hash

    sd = derivations["flat"]
    monkeypatch.setenv("FIXTUREGEN_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(reference, "_MODULES", {})
    monkeypatch.chdir(tmp_path)  # no generated/ below the working folder either
    want = ReferenceModel(sd, functions="lambdify").static([0.1, 1.2], [0.3, -2.0])
    got = ReferenceModel(sd).static([0.1, 1.2], [0.3, -2.0])
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=0, atol=1e-13)
    cached = list((tmp_path / "cache" / "numpy").glob("flat-*.py"))
    assert [p.name for p in cached] == [f"flat-{freshness_hash(sd)[:20]}.py"]
    assert cached[0].read_bytes() == rendered[1]["flat"]["python/flat.py"]
    # A second process reads the cache: it must be what is executed (a marker added to it shows).
    cached[0].write_text(cached[0].read_text() + "\nCACHE_MARKER = 1\n")
    monkeypatch.setattr(reference, "_MODULES", {})
    assert getattr(reference.generated_module(sd), "CACHE_MARKER", None) == 1
    # An unwritable cache folder costs time only.
    (tmp_path / "blocked").write_text("a file, not a folder")
    monkeypatch.setenv("FIXTUREGEN_CACHE_DIR", str(tmp_path / "blocked"))
    monkeypatch.setattr(reference, "_MODULES", {})
    np.testing.assert_allclose(ReferenceModel(sd).static(0.1, 0.3)[0], want[0][:1], rtol=0, atol=1e-13)


# --- Cortex-M4F: cross-built through both fragments, run under qemu-arm --------------------------

FIRMWARE_MAIN = r"""
#include <math.h>
#include "special45.h"
#include "{plan}_calibrator.h"
#include "recording.h"
void app_print(const char *text);
void app_print_hex(unsigned long long bits, int digits);
int driver_run(long n, const int *test_index, const double *tilt, const double *index, const double *acc,
               const double *gyr, unsigned int options, double sample_period, unsigned int model,
               double theta[42], double sigma[42], double density[6]);
static void print_bits(double value)
{{
    union {{ double d; unsigned long long u; }} bits;
    bits.d = value;
    app_print_hex(bits.u, 16);
}}
int main(void)
{{
    static double theta[42], sigma[42], density[6];
    float f[3], w[3];
    const float deviations[2] = {{ 0.001F, -0.002F }};
    int status, k;
    app_print(special45_fixturegen_version);
    app_print(" ");
    app_print(special45_source_sha256);
    app_print(" ");
    app_print({plan}_calibrator_plan_sha256);
    app_print("\n");
    special45_reference_f(0.5F, 1.0F, 0.25F, 0.75F, 9.81F, deviations, f, w);
    for (k = 0; k < 3; ++k) {{
        print_bits((double)f[k]);
        print_bits((double)w[k]);
    }}
    app_print("\n");
    status = driver_run(N_SAMPLES, test_index, tilt, index, acc, gyr, OPTIONS, SAMPLE_PERIOD, 0u, theta, sigma,
                        density);
    for (k = 0; k < 42; ++k) {{
        print_bits(theta[k]);
    }}
    app_print("\n");
    return status;
}}
"""


def _recording_header(test_index, tilt, index, acc, gyr, options, sample_period) -> str:
    def array(kind, name, values):
        return f"static const {kind} {name}[] = {{ " + ", ".join(repr(float(v)) if kind == "double" else str(int(v))
                                                              for v in np.ravel(values)) + " };\n"
    return (f"#define N_SAMPLES {len(test_index)}L\n#define OPTIONS {options}u\n"
            f"#define SAMPLE_PERIOD {sample_period!r}\n"
            + array("int", "test_index", test_index) + array("double", "tilt", tilt) + array("double", "index", index)
            + array("double", "acc", acc) + array("double", "gyr", gyr))


def _decode_bits(line: str) -> np.ndarray:
    return np.array([np.uint64(int(word, 16)).view(np.float64) for word in line.split()])


def test_cortex_m4_firmware_builds_through_both_fragments_and_matches_the_host(small, derivations, tmp_path):
    """An application with the station library and the calibrator, cross-built for Cortex-M4F (hard float,
    newlib-nano) with an ordinary toolchain file via the CMake fragment and via the make include; under
    qemu-arm it logs the provenance strings, and its float reference and double calibration of a simulated
    recording match the host's (independent evaluation; host-built calibrator, 1e-9 relative)."""
    import cortex_m4
    from codegen_reference import Reference

    if not cortex_m4.have_toolchain():
        pytest.skip("arm-none-eabi-gcc not installed (Debian gcc-arm-none-eabi, libnewlib-arm-none-eabi)")
    plan, station_dir = small["plan"], small["dir"]
    rec = read_recording(small["recordings"]["rates_encoders"], plan)
    test_index = np.array([plan.test_ids.index(t) for t in rec.test_id])
    app = tmp_path / "app"
    app.mkdir()
    (app / "recording.h").write_text(_recording_header(test_index, rec.tilt, rec.index, rec.acc, rec.gyr, 0, rec.dt))
    (app / "main.c").write_text(FIRMWARE_MAIN.format(plan="small"))
    (app / "startup.c").write_text(cortex_m4.STARTUP)
    (app / "driver.c").write_text(driver.driver_source("small"))
    sources = [app / "main.c", app / "startup.c", app / "driver.c"]
    fragment = station_dir / "calibrator" / "small" / "small_calibrator"
    flags = f"{' '.join(STRICT_FLAGS)} -I{app}"
    elves = {"make": cortex_m4.make_build(app, Path(f"{fragment}.mk"), "SMALL_CALIBRATOR", sources, flags)}
    if shutil.which("cmake"):
        cmake = tmp_path / "cmake"
        cmake.mkdir()
        elves["cmake"] = cortex_m4.cmake_build(cmake, [Path(f"{fragment}.cmake")], ["fixturegen_small_calibrator"],
                                                sources, flags)
    for how, elf in elves.items():
        assert cortex_m4.hard_float_abi(elf), how
    if not cortex_m4.have_qemu():
        pytest.skip("qemu-arm not installed (Debian qemu-user): cross-built only")
    _, want_theta, _, _ = driver.run(small["library"], test_index, rec.acc, rec.gyr, rec.tilt, rec.index, 0, rec.dt)
    point = np.array([[0.5, 1.0, 0.25, 0.75, 9.81, 0.001, -0.002]], dtype=np.float32).astype(np.float64)
    f, w = Reference(derivations["special45"]).reference(point)
    from fixturegen import __version__
    from fixturegen.hashing import file_hash

    for how, elf in elves.items():
        status, text = cortex_m4.qemu_run(elf)
        assert status == 0, (how, status, text)
        provenance, reference, theta = text.splitlines()
        assert provenance.split() == [__version__, derive_mounting(plan).station.source_hash(), file_hash(plan.path)]
        values = _decode_bits(reference)
        np.testing.assert_allclose(values[0::2], f[0], rtol=0, atol=2e-6)
        np.testing.assert_allclose(values[1::2], w[0], rtol=0, atol=1e-10)
        assert_same(_decode_bits(theta).reshape(2, 3, 7), want_theta, f"Cortex-M4F calibrator via {how}")


#: MISRA C:2012 findings in the generated calibrators, all advisory; docs/codegen.md gives the reason for each.
CALIBRATOR_MISRA_ACCEPTED = {"2.5", "8.7", "8.9", "15.5"}


def test_shipped_calibrators_are_cppcheck_clean_with_only_documented_advisory_misra_findings():
    from test_codegen_c import misra_findings

    if shutil.which("cppcheck") is None:
        pytest.skip("cppcheck not installed (Debian package cppcheck)")
    sources = sorted((ROOT / "generated").glob("*/calibrator/*/*_calibrator.c"))
    assert sources
    for source in sources:
        station = source.parents[2]
        include = ["-I", str(source.parent), "-I", str(station / "c")]
        clean = subprocess.run(["cppcheck", "-q", "--enable=all", "--std=c99", "--error-exitcode=1",
                                "--suppress=missingIncludeSystem", "--suppress=unusedFunction", *include, str(source),
                                str(station / "c" / f"{station.name}.c")], capture_output=True, text=True)
        assert clean.returncode == 0, clean.stderr
        found, text = misra_findings(source, defines=include)
        assert found <= CALIBRATOR_MISRA_ACCEPTED, f"{source.name}: {sorted(found - CALIBRATOR_MISRA_ACCEPTED)}\n{text}"


def test_float_calibrator_fits_a_cortex_m4f_budget(small, tmp_path):
    """Instructions per static sample <= 300 and stack <= 1 KiB for add_sample_f and solve_f, on a Cortex-M4F
    (counted under qemu-arm); the double calibrator, soft-float there, costs tens of thousands."""
    import cortex_m4

    if not (cortex_m4.have_toolchain() and cortex_m4.have_qemu()):
        pytest.skip("needs arm-none-eabi-gcc + libnewlib-arm-none-eabi and qemu-user")
    costs = cortex_m4.calibrator_costs(small["dir"], small["plan"], tmp_path)
    instructions, stack = costs["instructions"], costs["stack"]
    assert instructions["float static sample"] <= 300, instructions
    assert instructions["float rate sample"] * 10 < instructions["double rate sample"], instructions
    assert stack["add_sample_f"] <= 1024 and stack["solve_f"] <= 1024, stack
