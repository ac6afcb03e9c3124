"""Shared test helpers: paths of the shipped files, a runner for the CLI, and small plan and truth
files written into a temporary directory."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from fixturegen.cli import main

ROOT = Path(__file__).resolve().parents[1]
STATIONS = ROOT / "fixtures" / "stations"
PLANS = ROOT / "fixtures" / "plans"
TRUTHS = ROOT / "fixtures" / "truth"
FIXTURES = ROOT / "fixtures"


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
