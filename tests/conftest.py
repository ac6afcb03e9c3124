"""Session fixtures of the code-generation tests: derive and render each shipped station once, and
compile the generated C once per build (double and float) for ctypes."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).parent))

STRICT_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wconversion", "-Wshadow",
                "-Wdouble-promotion", "-Wfloat-conversion"]
CORTEX_M4 = ["-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-mthumb"]
STATIONS = ("flat", "special45")
UPDATE_GOLDEN = os.environ.get("FIXTUREGEN_UPDATE_GOLDEN") == "1"


@pytest.fixture(scope="session")
def derivations():
    from fixturegen.derive import derive_station
    from fixturegen.model import load_station

    return {name: derive_station(load_station(ROOT / "fixtures" / "stations" / f"{name}.yaml")) for name in STATIONS}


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
    """{(station, precision): path of a shared library} of the generated C, compiled with the strict flags."""
    out, _ = rendered
    build = tmp_path_factory.mktemp("c-build")
    libraries = {}
    for name in STATIONS:
        for precision, defines in (("double", []), ("float", ["-DFIXTUREGEN_FLOAT"])):
            library = build / f"lib{name}_{precision}.so"
            run(["gcc", *STRICT_FLAGS, "-O2", "-fPIC", "-shared", *defines, str(out / name / "c" / f"{name}.c"),
                 "-o", str(library), "-lm"])
            libraries[name, precision] = library
    return libraries


def require_tool(tool: str, package: str):
    if shutil.which(tool) is None:
        pytest.skip(f"{tool} not installed (Debian package {package})")
