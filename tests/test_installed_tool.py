"""fixturegen as a user meets it: the wheel installed (not editable) into a fresh venv, run in an empty
folder outside the checkout (issue 8's CI check). Slow: it builds the wheel and the sdist and installs
the dependencies (from pip's cache where it has them)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile
import zipfile

import numpy as np
import pytest

from conftest import ROOT

pytestmark = pytest.mark.slow

#: Site gravity of the shipped special45 station (fixtures/stations/special45.yaml: "g: 9.79573 m/s^2"),
#: typed here, not read from the code under test.
SPECIAL45_G = 9.79573
MICRO_G = 9.80665e-6


def _run(command, cwd, env=None, expect=0):
    result = subprocess.run([str(c) for c in command], cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=900)
    assert result.returncode == expect, f"{' '.join(map(str, command))} -> {result.returncode}\n" \
                                        f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(fixturegen executable, its python, the wheel, the sdist) from a fresh venv."""
    work = tmp_path_factory.mktemp("installed")
    dist = work / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", dist, ROOT], cwd=work)
    _run([sys.executable, "-m", "build", "--sdist", "--outdir", dist, ROOT], cwd=work)
    wheel, = dist.glob("fixturegen-*.whl")
    sdist, = dist.glob("fixturegen-*.tar.gz")
    venv = work / "venv"
    _run([sys.executable, "-m", "venv", venv], cwd=work)
    _run([venv / "bin" / "python", "-m", "pip", "install", "--quiet", wheel], cwd=work)
    return venv / "bin" / "fixturegen", venv / "bin" / "python", wheel, sdist


def test_the_wheel_carries_templates_schemas_and_examples_and_the_sdist_no_tests(installed, tmp_path):
    _, _, wheel, sdist = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    for member in ("fixturegen/templates/c/header.h.j2", "fixturegen/templates/shared/macros.j2",
                   "fixturegen/model/schema/station.json", "fixturegen/model/schema/calibration.json",
                   "fixturegen/examples/stations/special45.yaml", "fixturegen/examples/plans/standard_flat.yaml",
                   "fixturegen/examples/truth/paper_special45.yaml"):
        assert member in names
    with tarfile.open(sdist) as archive:
        members = archive.getnames()
    top = members[0].split("/")[0]
    assert not [m for m in members if m.startswith(f"{top}/tests/")], "the sdist holds tests it cannot run"
    assert f"{top}/templates/c/header.h.j2" in members and f"{top}/fixtures/stations/flat.yaml" in members
    # A wheel built from the sdist (as pip does for a source install) has everything too.
    _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", tmp_path, sdist], cwd=tmp_path)
    rebuilt, = tmp_path.glob("fixturegen-*.whl")
    assert {n for n in zipfile.ZipFile(rebuilt).namelist() if "dist-info" not in n} == \
           {n for n in names if "dist-info" not in n}


def test_a_new_workspace_from_the_installed_wheel_runs_every_job(installed, tmp_path):
    fixturegen, python, _, _ = installed
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env["FIXTUREGEN_CACHE_DIR"] = str(tmp_path / "cache")
    empty = tmp_path / "empty"
    empty.mkdir()
    _run([fixturegen, "init", "ws", "--example", "special45"], cwd=empty, env=env)
    ws = empty / "ws"
    # Nothing below it reads the checkout: the examples come from the installed package.
    assert (ws / "fixturegen.toml").is_file() and (ws / "fixtures" / "stations" / "special45.yaml").is_file()
    for command in (["verify"], ["generate"], ["check"],
                    ["simulate", "fixtures/plans/standard_special45.yaml", "--truth",
                     "fixtures/truth/paper_special45.yaml", "--out", "sim", "--seed", "4"],
                    ["calibrate", "fixtures/plans/standard_special45.yaml", "sim/recording.npz", "--out", "cal",
                     "--device-id", "SN-0042"],
                    ["apply", "cal/calibration.json", "sim/recording.npz", "--out", "applied.npz"],
                    ["paper", "--quick", "--out", "paper"]):
        _run([fixturegen, *command], cwd=ws, env=env)
    assert (ws / "generated" / "special45" / "c" / "special45.h").is_file()
    calibration = json.loads((ws / "cal" / "calibration.json").read_text())
    assert calibration["device_id"] == "SN-0042" and calibration["station"] == "special45"
    assert calibration["plan"] == "standard_special45"
    # The applied static tests (ids 1-12 of the plan) sense gravity alone: |f| is the site's g, within the
    # noise of a 60 s mean (VRW 0.03 m/s/sqrt(h): ~6.6 micro-g) for each, within a few micro-g on average.
    applied = np.load(ws / "applied.npz")
    errors = []
    for test in range(1, 13):
        rows = applied["test_id"] == test
        errors.append(np.linalg.norm([applied[f"acc_{a}"][rows].mean() for a in "xyz"]) - SPECIAL45_G)
    assert max(abs(e) for e in errors) < 30 * MICRO_G, errors
    assert abs(np.mean(errors)) < 5 * MICRO_G, errors
    assert (ws / "paper" / "report.md").is_file()
    # The run time reads no generated code: with generated/ gone, calibrate still works.
    _run(["rm", "-rf", ws / "generated"], cwd=ws)
    _run([fixturegen, "calibrate", "fixtures/plans/standard_special45.yaml", "sim/recording.npz", "--out", "cal2"],
         cwd=ws, env=env)
    # And the Python API from the installed package.
    script = ("import fixturegen as fg; r = fg.read_recording('sim/recording.npz');"
              "c = fg.apply('cal/calibration.json', r); print(c.n)")
    assert _run([python, "-c", script], cwd=ws, env=env).stdout.split() == ["230400"]
