"""Shared test helpers: paths of the shipped files, a runner for the CLI, small plan and truth files
written into a temporary directory, and the code-generation session fixtures: each shipped station
derived and rendered once, its generated C compiled once per build (double and float) for ctypes."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest

from fixturegen.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
STATIONS = ROOT / "fixtures" / "stations"
PLANS = ROOT / "fixtures" / "plans"
TRUTHS = ROOT / "fixtures" / "truth"
FIXTURES = ROOT / "fixtures"
sys.path.insert(0, str(Path(__file__).parent))
# Rendered numpy functions (fixturegen/reference.py) are cached per test session, not in the user's cache.
os.environ.setdefault("FIXTUREGEN_CACHE_DIR", tempfile.mkdtemp(prefix="fixturegen-test-cache-"))


@pytest.fixture
def run_cli(capsys):
    """Run `fixturegen ARGS...` in-process; returns (exit status, stdout, stderr)."""

    def run(*args):
        status = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return status, out, err

    return run


def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text).lstrip("\n"))
    return path


SMALL_PLAN = f"""
kind: plan
name: small
station: {STATIONS / 'special45.yaml'}
sample_rate: 200 Hz
tests:
  - {{id: 1, type: static, tilt: 0 deg, index: 0 deg, duration: 2 s}}
  - {{id: 2, type: static, tilt: 90 deg, index: 90 deg, duration: 2 s}}
  - {{id: 3, type: rate, axis: index, rate: 90 deg/s, turns: 1, tilt: 45 deg}}
  - {{id: 4, type: rate, axis: tilt, rate: -90 deg/s, turns: 1, index: 90 deg}}
  - {{id: 5, type: rate, axis: tilt, rate: 30 deg/s, duration: 1.5 s, tilt: 10 deg, index: 0 deg}}
"""

NOISE_FREE_TRUTH = """
kind: truth
name: noise_free
imu:
  output: {output}
  accelerometer:
    bias: [350 ug, -220 ug, 510 ug]
    K:
      - [150 ppm, 40 arcsec, -25 arcsec]
      - [-30 arcsec, -120 ppm, 60 arcsec]
      - [20 arcsec, -45 arcsec, 210 ppm]
    K2: [15 ug/g^2, -10 ug/g^2, 8 ug/g^2]
  gyroscope:
    bias: [2.5 deg/h, -1.2 deg/h, 3.8 deg/h]
    K:
      - [180 ppm, 35 arcsec, -50 arcsec]
      - [-20 arcsec, -90 ppm, 70 arcsec]
      - [45 arcsec, -30 arcsec, 260 ppm]
    G:
      - [0.6 deg/h/g, 0.1 deg/h/g, -0.2 deg/h/g]
      - [-0.15 deg/h/g, 0.4 deg/h/g, 0.05 deg/h/g]
      - [0.2 deg/h/g, -0.1 deg/h/g, 0.8 deg/h/g]
station:
  azimuth: 12.5 deg + 20 arcsec
  deviations: {{alpha2: -0.25 deg, alpha3: -0.02 deg}}
table:
  encoders: {encoders}
"""


@pytest.fixture
def small_plan_path(tmp_path) -> Path:
    return write(tmp_path / "small.yaml", SMALL_PLAN)


@pytest.fixture
def noise_free_truth(tmp_path):
    def make(output="rates", encoders="true") -> Path:
        return write(tmp_path / f"truth_{output}_{encoders}.yaml", NOISE_FREE_TRUTH.format(output=output, encoders=encoders))
    return make


STRICT_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wconversion", "-Wshadow",
                "-Wdouble-promotion", "-Wfloat-conversion"]
CORTEX_M4 = ["-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-mthumb"]
STATION_NAMES = ("flat", "special45")
UPDATE_GOLDEN = os.environ.get("FIXTUREGEN_UPDATE_GOLDEN") == "1"


@pytest.fixture(scope="session")
def derivations():
    from fixturegen.derivation.derive import derive_station
    from fixturegen.model.documents import load_station

    return {name: derive_station(load_station(ROOT / "fixtures" / "stations" / f"{name}.yaml")) for name in STATION_NAMES}


@pytest.fixture(scope="session")
def rendered(derivations, tmp_path_factory):
    """Each station's files, rendered now (not read from generated/) and written to a temp folder."""
    from fixturegen.codegen import render_station, write_station

    out = tmp_path_factory.mktemp("generated")
    files = {}
    for name, sd in derivations.items():
        files[name] = render_station(sd)
        write_station(out, name, files[name])
    return out, files


def run(command, **kwargs):
    result = subprocess.run(command, capture_output=True, text=True, **kwargs)
    assert result.returncode == 0, f"{' '.join(map(str, command))}\n{result.stdout}\n{result.stderr}"
    return result


@pytest.fixture(scope="session")
def c_libraries(rendered, tmp_path_factory):
    """{station: path of a shared library} of the generated C (both precisions), compiled with the strict flags."""
    out, _ = rendered
    build = tmp_path_factory.mktemp("c-build")
    libraries = {}
    for name in STATION_NAMES:
        library = build / f"lib{name}.so"
        run(["gcc", *STRICT_FLAGS, "-O2", "-fPIC", "-shared", str(out / name / "c" / f"{name}.c"),
             "-o", str(library), "-lm"])
        libraries[name] = library
    return libraries


def require_tool(tool: str, package: str, header: str | None = None):
    """Skip, saying what to install, when `tool` is missing, or when it cannot compile a file that
    includes `header` (a cross compiler without its C library: gcc-arm-none-eabi without newlib)."""
    if shutil.which(tool) is None:
        pytest.skip(f"{tool} not installed (Debian package {package})")
    if header is not None:
        probe = subprocess.run([tool, "-x", "c", "-fsyntax-only", "-"], input=f"#include <{header}>\n",
                               capture_output=True, text=True)
        if probe.returncode != 0:
            pytest.skip(f"{tool} cannot include <{header}> (Debian package {package})")
