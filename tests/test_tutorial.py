"""docs/tutorial.md, run as written: its YAML files, commands and Python, on a rig log made here by an
independent simulation (this file's own rotation matrices, WGS-84 earth rate and INS error model, no
fixturegen code), and the calibration it ends with checked against the simulated INS."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest

from rotations import rx, ry, rz
from conftest import ROOT
from fixturegen.cli.main import main

TUTORIAL = ROOT / "docs" / "tutorial.md"
OMEGA_IE = 7.292115e-5  # rad/s, WGS-84
G0 = 9.80665
ARCSEC = np.pi / 180 / 3600
DEG_H = np.pi / 180 / 3600
# What the tutorial's files say (typed here from the text of docs/tutorial.md).
LATITUDE, AZIMUTH, GRAVITY, RATE_HZ = np.radians(48.15), np.radians(30.0), 9.80732, 100.0
BETA, GAMMA = 25 * ARCSEC, -40 * ARCSEC
# The INS on the rig (the truth the calibration must find).
ACC_BIAS = np.array([300e-6, -150e-6, 220e-6]) * G0
ACC_K = np.array([[200e-6, 30 * ARCSEC, -20 * ARCSEC], [-15 * ARCSEC, -110e-6, 45 * ARCSEC],
                  [25 * ARCSEC, -35 * ARCSEC, 160e-6]])
GYR_BIAS = np.array([2.0, -1.0, 0.5]) * DEG_H
GYR_K = np.array([[150e-6, 20 * ARCSEC, -30 * ARCSEC], [-25 * ARCSEC, -80e-6, 40 * ARCSEC],
                  [35 * ARCSEC, -20 * ARCSEC, 240e-6]])
VRW, ARW = 0.03 / 60, np.radians(0.05) / 60  # per sqrt(s)


def ideal(tilt, index, tilt_rate, index_rate):
    """Specific force and angular rate in the INS frame X (passive rotations, docs/conventions.md)."""
    plate = rx(GAMMA) @ ry(np.pi / 2 + BETA)          # from the index-rotated frame to X
    c_n_x = plate @ rz(index) @ rx(tilt) @ rz(AZIMUTH)
    f = -c_n_x @ np.array([0.0, 0.0, GRAVITY])
    w = c_n_x @ (OMEGA_IE * np.array([np.cos(LATITUDE), 0.0, -np.sin(LATITUDE)]))
    w = w + tilt_rate * (plate @ rz(index) @ np.array([1.0, 0, 0])) + index_rate * (plate @ np.array([0, 0, 1.0]))
    return f, w


def rig_log(rng) -> str:
    """The rig's CSV: t, step, accelerometers in g, gyros in deg/s, encoders in deg."""
    statics = [(0, 0), (0, 90), (0, 180), (0, 270), (180, 0), (180, 90), (90, 0), (90, 90), (90, 180), (90, 270),
               (270, 0), (270, 90)]
    rates = [("index", 30, 0), ("index", -30, 0), ("tilt", 30, 0), ("tilt", -30, 0), ("tilt", 30, 90),
             ("tilt", -30, 90)]
    rows, t, dt = [], 0.0, 1 / RATE_HZ
    tests = [(k + 1, "static", tilt, index, 0.0, 0.0, 2000) for k, (tilt, index) in enumerate(statics)]
    for k, (axis, rate, index) in enumerate(rates):
        n = int(round(360 / abs(rate) * RATE_HZ))
        tests.append((13 + k, axis, 0.0, index, rate if axis == "tilt" else 0.0, rate if axis == "index" else 0.0, n))
    for test_id, _, tilt0, index0, tilt_rate, index_rate, n in tests:
        for k in range(n):
            tilt = np.radians(tilt0 + tilt_rate * k * dt)
            index = np.radians(index0 + index_rate * k * dt)
            f, w = ideal(tilt, index, np.radians(tilt_rate), np.radians(index_rate))
            acc = ACC_BIAS + (np.eye(3) + ACC_K) @ f + rng.normal(0, VRW / np.sqrt(dt), 3)
            gyr = GYR_BIAS + (np.eye(3) + GYR_K) @ w + rng.normal(0, ARW / np.sqrt(dt), 3)
            rows.append([f"{t:.4f}", str(test_id), *(f"{v / G0:.12g}" for v in acc),
                         *(f"{np.degrees(v):.12g}" for v in gyr), f"{np.degrees(tilt):.9f}", f"{np.degrees(index):.9f}"])
            t += dt
        t += 5.0  # the table moves to the next position
    header = "t,step,ax_g,ay_g,az_g,gx_dps,gy_dps,gz_dps,enc_outer_deg,enc_inner_deg"
    return header + "\n" + "\n".join(",".join(r) for r in rows) + "\n"


def blocks(text: str):
    """(language, body) of every fenced block, in order."""
    return re.findall(r"^```(\w+)\n(.*?)^```", text, flags=re.MULTILINE | re.DOTALL)


@pytest.mark.slow
def test_the_tutorial_runs_as_written_and_finds_the_simulated_ins(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    log_written = False
    for language, body in blocks(TUTORIAL.read_text()):
        if language == "yaml":
            target = re.match(r"# file: (\S+)\n", body).group(1)
            (Path.cwd() / target).write_text(body)
        elif language == "sh":
            for line in body.splitlines():
                words = shlex.split(line.split("  #")[0])
                if not words or words[0] == "pip":
                    continue
                if words[0] == "cd":
                    monkeypatch.chdir(words[1])
                    continue
                assert words[0] == "fixturegen", line
                assert main(words[1:]) == 0, (line, capsys.readouterr())
        elif language == "python":
            if not log_written:
                (Path.cwd() / "rig_log.csv").write_text(rig_log(np.random.default_rng(11)))
                log_written = True
            exec(compile(body, str(TUTORIAL), "exec"), namespace)
    calibration = json.loads((Path.cwd() / "cal" / "calibration.json").read_text())
    assert calibration["device_id"] == "IMU-0123" and calibration["station"] == "my_station"
    for triad, bias, k in (("accelerometer", ACC_BIAS, ACC_K), ("gyroscope", GYR_BIAS, GYR_K)):
        got, sigma = calibration[triad], calibration[triad]["sigma"]
        for name, truth in (("bias", bias), ("K", k)):
            error = (np.array(got[name]) - truth) / np.array(sigma[name])
            assert np.all(np.abs(error) < 5), (triad, name, error)
    # Calibrated, the static tests (1-12) sense the site's g: each to the noise of a 20 s mean
    # (VRW / sqrt(20 s) = 1.1e-4 m/s^2), their average to a third of that.
    calibrated = namespace["calibrated"]
    errors = [np.linalg.norm(calibrated.acc[calibrated.rows_of(test)].mean(axis=0)) - GRAVITY for test in range(1, 13)]
    one_test = VRW / np.sqrt(20.0)
    assert max(np.abs(errors)) < 5 * one_test and abs(np.mean(errors)) < 5 * one_test / np.sqrt(12), errors
